"""Modules and losses of the method (issue: the method)."""


import pytest
import torch
import torch.nn.functional as F
from torchrl.collectors import Collector

from wldm.data import ActionKMeans
from wldm.envs import make_env
from wldm.modules import TRUNKS, focal_loss, make_policy
from wldm.objectives import Delayed, Linear, VideoBCLoss, ViPLoss, WLDMLoss, as_schedule, gaussian_kl

SMALL = dict(hidden=32, layers=2, heads=2, video_frames=16, window=8, future_max=12, skill_horizon=5)


def synthetic_batch(B=6, W=8, L=16, F_=13, M=5, obs_dim=20, act_dim=4, K=8, seed=0):
    from tensordict import TensorDict

    g = torch.Generator().manual_seed(seed)
    mask = torch.ones(B, W, dtype=torch.bool)
    mask[0, :3] = False
    target_mask = torch.ones(B, M, dtype=torch.bool)
    target_mask[1, 2:] = False
    targets = torch.randint(K, (B, M), generator=g).masked_fill(~target_mask, -100)
    return TensorDict(
        {
            "observation": torch.randn(B, W, obs_dim, generator=g),
            "action": torch.rand(B, W, act_dim, generator=g) * 2 - 1,
            "mask": mask,
            "demo": {"video": torch.randn(B, L, obs_dim, generator=g), "mask": torch.ones(B, L, dtype=torch.bool)},
            "future": {"video": torch.randn(B, F_, obs_dim, generator=g), "mask": torch.ones(B, F_, dtype=torch.bool)},
            "skill": {"target": targets, "target_mask": target_mask},
            "meta": {"episode": torch.arange(B)},
        },
        batch_size=[B],
    )


@pytest.fixture
def kmeans():
    torch.manual_seed(0)
    return ActionKMeans(torch.rand(8, 4) * 2 - 1)


def wldm_loss(parts, **kw):
    kw = {"alpha1": 1.0, "alpha2": 1.0} | kw
    return WLDMLoss(parts.encoder, parts.action_head, parts.prior, parts.prior_action_head, parts.skill_head, **kw)


def test_default_keys_and_set_keys_renames(kmeans):
    parts = make_policy("gpt", kmeans=kmeans, **SMALL)
    loss = wldm_loss(parts)
    assert loss.tensor_keys.video == ("demo", "video") and loss.tensor_keys.future_video == ("future", "video")
    batch = synthetic_batch()
    torch.manual_seed(0)
    ref = loss(batch)
    renamed = batch.clone()
    renamed.rename_key_("observation", "obs_window")
    renamed.rename_key_(("demo", "video"), "conditioning")
    renamed.rename_key_(("skill", "target"), "upcoming_clusters")
    loss.set_keys(observation="obs_window", video="conditioning", skill_target="upcoming_clusters")
    assert "obs_window" in loss.in_keys and "conditioning" in loss.in_keys
    torch.manual_seed(0)
    out = loss(renamed)
    for key in ("loss_bc", "loss_mi_minus", "loss_mi_plus", "loss_prior_bc"):
        assert torch.allclose(out[key], ref[key])
    with pytest.raises(ValueError, match="not an accepted tensordict key"):
        loss.set_keys(not_a_key="x")


def test_one_remap_moves_training_and_execution_together(kmeans):
    """The same ``set_keys`` remap on the loss (a batch with renamed keys) and on the executed policy
    (an env whose outputs and action carry them) gives the same losses and the same actions."""
    from torchrl.envs import RenameTransform

    remap = dict(observation="obs", action="act", video=("ctx", "frames"), video_mask=("ctx", "valid"))
    parts = make_policy("gpt", kmeans=kmeans, **SMALL)
    loss = wldm_loss(parts)
    batch = synthetic_batch()
    torch.manual_seed(0)
    ref = loss(batch)
    renamed = batch.clone()
    for old, new in (("observation", "obs"), ("action", "act"), (("demo", "video"), ("ctx", "frames")),
                     (("demo", "mask"), ("ctx", "valid"))):
        renamed.rename_key_(old, new)
    loss.set_keys(**remap)
    torch.manual_seed(0)
    out = loss(renamed)
    for key in ("loss_bc", "loss_mi_minus", "loss_mi_plus", "loss_prior_bc"):
        assert torch.equal(out[key], ref[key]), key
    with pytest.raises(KeyError, match=r"WLDMLoss reads \['obs', 'act', \('ctx', 'frames'\), \('ctx', 'valid'\)\]"):
        loss(batch)  # the old names are no longer read

    demo = (torch.randn(40, 20), torch.tensor([1, 0, 3, 2]))

    def rollout(policy, rename: bool):
        env = make_env(tasks="ODWB", seed=0, demos=[demo], demo_frames=SMALL["video_frames"], max_episode_steps=12)
        if rename:
            env = env.append_transform(RenameTransform(
                in_keys=["observation", ("demo", "video"), ("demo", "mask")], out_keys=["obs", ("ctx", "frames"),
                                                                                    ("ctx", "valid")],
                in_keys_inv=["action"], out_keys_inv=["act"]))
        torch.manual_seed(0)
        return env.rollout(12, policy)

    plain = rollout(parts.policy(), rename=False)
    moved = rollout(parts.policy().set_keys(**remap), rename=True)
    assert "act" in moved.keys() and "action" not in moved.keys() and ("ctx", "frames") in moved.keys(True)
    assert moved["act"].abs().sum() > 0 and torch.equal(moved["act"], plain["action"])
    assert torch.equal(moved["next", "obs"], plain["next", "observation"])  # the env stepped the same actions
    with pytest.raises(ValueError, match=r"\['vidoe'\] are not keys of the policy"):
        parts.policy().set_keys(vidoe="x")


def test_reduction_none_shapes(kmeans):
    parts = make_policy("gpt", kmeans=kmeans, **SMALL)
    out = wldm_loss(parts, reduction="none")(synthetic_batch())
    assert out["loss_bc"].shape == (6, 8) and out["loss_mi_minus"].shape == (6, 8)
    assert out["loss_mi_plus"].shape == (6, 5) and out["loss_prior_bc"].shape == (6, 8)
    assert (out["loss_bc"][0, :3] == 0).all(), "padded steps must not carry loss"
    assert out["kl_per_dim"].shape == (32,)


def test_state_dict_round_trip(kmeans):
    parts = make_policy("gpt", kmeans=kmeans, **SMALL)
    loss = wldm_loss(parts)
    loss.set_epoch(3)
    other = wldm_loss(make_policy("gpt", kmeans=kmeans, **SMALL))
    other.load_state_dict(loss.state_dict())
    assert float(other.epoch) == 3
    batch = synthetic_batch()
    torch.manual_seed(1)
    a = loss(batch)
    torch.manual_seed(1)
    b = other(batch)
    assert torch.equal(a["loss_bc"], b["loss_bc"]) and torch.equal(a["loss_mi_minus"], b["loss_mi_minus"])


def _grads(loss_module, batch, term):
    loss_module.zero_grad(set_to_none=True)
    torch.manual_seed(0)
    loss_module(batch)[term].backward()
    got = {}
    for name, p in loss_module.named_parameters():
        got[name] = p.grad is not None and p.grad.abs().sum().item() > 0
    return got


def _reaches(got, prefix):
    return any(v for k, v in got.items() if k.startswith(prefix))


def test_gradient_routing_per_term(kmeans):
    parts = make_policy("gpt", kmeans=kmeans, **SMALL)
    loss = wldm_loss(parts)
    batch = synthetic_batch()
    plus = _grads(loss, batch, "loss_mi_plus")
    assert _reaches(plus, "encoder.") and _reaches(plus, "skill_head.")
    assert not _reaches(plus, "prior.") and not _reaches(plus, "prior_action_head.") and not _reaches(plus, "action_head.")
    prior_bc = _grads(loss, batch, "loss_prior_bc")
    assert _reaches(prior_bc, "prior.") and _reaches(prior_bc, "prior_action_head.")
    assert not _reaches(prior_bc, "encoder.") and not _reaches(prior_bc, "skill_head.") and not _reaches(prior_bc, "action_head.")
    minus = _grads(loss, batch, "loss_mi_minus")
    assert _reaches(minus, "encoder.") and _reaches(minus, "prior.")
    assert not _reaches(minus, "action_head.") and not _reaches(minus, "skill_head.") and not _reaches(minus, "prior_action_head.")
    bc = _grads(loss, batch, "loss_bc")
    assert _reaches(bc, "encoder.") and _reaches(bc, "action_head.") and not _reaches(bc, "prior.")
    # the k-means centres are frozen buffers, never parameters
    names = [n for n, _ in loss.named_parameters()]
    assert not any("centers" in n for n in names)
    assert all(not b.requires_grad for n, b in loss.named_buffers() if n.endswith("centers"))


def test_kl_is_zero_for_identical_posterior_and_prior(kmeans):
    loc, scale = torch.randn(3, 5), torch.rand(3, 5) + 0.1
    assert torch.allclose(gaussian_kl(loc, scale, loc, scale), torch.zeros(3, 5), atol=1e-6)
    assert (gaussian_kl(loc, scale, loc + 1, scale).sum(-1) > 0).all()
    # In the loss: a prior with the encoder's weights, fed the same video, gives KL 0.
    cfg = SMALL | {"future_max": SMALL["video_frames"] - 1}
    parts = make_policy("gpt", kmeans=kmeans, **cfg)
    parts.prior.module.load_state_dict(parts.encoder.module.state_dict())
    loss = wldm_loss(parts)
    loss.set_keys(future_video=("demo", "video"), future_mask=("demo", "mask"))
    out = loss(synthetic_batch())
    assert out["kl"].abs() < 1e-5 and out["loss_mi_minus"].abs() < 1e-5
    loss.set_keys(future_video=("future", "video"), future_mask=("future", "mask"))
    assert loss(synthetic_batch())["kl"] > 1e-3


def test_focal_loss_with_gamma_zero_is_cross_entropy():
    logits, target = torch.randn(7, 5), torch.randint(5, (7,))
    assert torch.allclose(focal_loss(logits, target, 0.0), F.cross_entropy(logits, target, reduction="none"))
    assert (focal_loss(logits, target, 2.0) <= focal_loss(logits, target, 0.0) + 1e-7).all()


def test_bet_head_reconstructs_actions_from_bin_and_offset(kmeans):
    parts = make_policy("gpt", kmeans=kmeans, **SMALL)
    head = parts.action_head
    actions = torch.rand(10, 4) * 2 - 1
    bins, offsets = head.kmeans(actions)
    per_bin = torch.zeros(10, head.n_bins, 4)
    per_bin[torch.arange(10), bins] = offsets
    assert torch.allclose(head.reconstruct(bins, per_bin), actions, atol=1e-6)


def test_schedules():
    d = Delayed(1e-3, start=10)
    assert d(0) == 0 and d(9.9) == 0 and d(10) == 1e-3
    lin = Linear(0.0, 1e-4, epochs=10)
    assert lin(0) == 0 and abs(lin(5) - 5e-5) < 1e-12 and lin(20) == 1e-4
    assert as_schedule(0.5)(100) == 0.5
    assert as_schedule({"kind": "delayed", "value": 2.0, "start": 1})(1) == 2.0
    with pytest.raises(ValueError, match="unknown schedule"):
        as_schedule({"kind": "cosine"})


def test_alpha_schedule_follows_the_epoch(kmeans):
    parts = make_policy("gpt", kmeans=kmeans, **SMALL)
    loss = wldm_loss(parts, alpha1=Delayed(1e-3, 10), alpha2=10.0)
    out = loss(synthetic_batch())
    assert out["alpha1"] == 0 and out["loss_mi_minus"] == 0 and out["alpha2"] == 10
    loss.set_epoch(10)
    out = loss(synthetic_batch())
    assert abs(out["alpha1"].item() - 1e-3) < 1e-9 and out["loss_mi_minus"] > 0


def test_ablations_are_options(kmeans):
    parts = make_policy("gpt", kmeans=kmeans, **SMALL)
    no_plus = wldm_loss(parts, mi_plus=False)(synthetic_batch())
    assert no_plus["loss_mi_plus"] == 0 and "skill_ce" not in no_plus.keys()
    no_minus = wldm_loss(parts, mi_minus=False)
    out = no_minus(synthetic_batch())
    assert out["loss_mi_minus"] == 0 and out["loss_prior_bc"] == 0 and no_minus.prior is None
    state_prior = make_policy("gpt", kmeans=kmeans, prior="state_only", **SMALL)
    loss = wldm_loss(state_prior)
    assert ("future", "video") not in loss.in_keys and not state_prior.prior.module.sees_video
    batch = synthetic_batch().exclude("future")
    assert loss(batch)["kl"] > 0
    vbet = make_policy("gpt", kmeans=kmeans, prior=None, skill_head=False, deterministic=True, **SMALL)
    assert set(VideoBCLoss(vbet.encoder, vbet.action_head)(synthetic_batch()).keys()) == {"loss_bc", "bin_accuracy", "offset_mse"}
    with pytest.raises(ValueError, match="stochastic"):
        wldm_loss(vbet, mi_minus=False, mi_plus=False)


def test_ib_terms_compose_with_dt_and_vima(kmeans):
    for backbone in ("dt", "vima"):
        parts = make_policy(backbone, kmeans=kmeans, **SMALL)
        out = wldm_loss(parts)(synthetic_batch())
        total = sum(v for k, v in out.items() if k.startswith("loss_"))
        total.backward()
        assert torch.isfinite(total)


def test_vip_loss_adds_a_contrastive_term(kmeans):
    parts = make_policy("vip", kmeans=kmeans, prior=None, skill_head=False, deterministic=True, **SMALL)
    loss = ViPLoss(parts.encoder, parts.action_head)
    out = loss(synthetic_batch())
    assert out["loss_contrastive"] > 0
    out["loss_contrastive"].backward()
    assert parts.encoder.module.trunk.video_blocks[0].attn.q.weight.grad.abs().sum() > 0


@pytest.mark.parametrize("backbone", sorted(TRUNKS))
def test_every_backbone_trains_and_acts_in_a_collector(backbone, kmeans):
    """Forward, backward, and a policy step in a Collector on the Meta-World env; only the name changes."""
    parts = make_policy(backbone, kmeans=kmeans, **SMALL)
    out = wldm_loss(parts)(synthetic_batch()) if backbone != "vip" else ViPLoss(parts.encoder, parts.action_head)(synthetic_batch())
    total = sum(v for k, v in out.items() if k.startswith("loss_"))
    total.backward()
    grads = [p.grad for p in parts.encoder.parameters() if p.grad is not None]
    assert grads and all(torch.isfinite(g).all() for g in grads)
    demo = (torch.randn(40, 20), torch.tensor([1, 0, 3, 2]))
    env = make_env(tasks="ODWB", seed=0, demos=[demo], demo_frames=SMALL["video_frames"], max_episode_steps=35)
    policy = parts.policy()
    collector = Collector(env, policy, frames_per_batch=40, total_frames=40)
    batch = next(iter(collector))
    collector.shutdown()
    assert batch["action"].shape == (40, 4) and batch["action"].abs().max() <= 1
    assert batch["next", "done"].any(), "the 35-step budget must have reset the env once"
    # after the reset at step 35 the policy window restarted: 5 steps since
    assert policy._mask.sum().item() == 5


def test_policy_window_resets_on_is_init(kmeans):
    from tensordict import TensorDict

    parts = make_policy("dt", kmeans=kmeans, **SMALL)
    policy = parts.policy()
    td = TensorDict(
        {
            "observation": torch.randn(3, 20),
            "demo": {"video": torch.randn(3, 16, 20), "mask": torch.ones(3, 16, dtype=torch.bool)},
            "is_init": torch.tensor([True, True, True]),
        },
        [3],
    )
    for _ in range(4):
        policy(td)
        td["is_init"] = torch.tensor([False, False, False])
    assert policy._mask.sum(-1).tolist() == [4, 4, 4]
    td["is_init"] = torch.tensor([False, True, False])
    policy(td)
    assert policy._mask.sum(-1).tolist() == [5, 1, 5]
    assert policy._act[:, -1].abs().sum() > 0, "dt keeps the actions it took"


# every registered trunk, and VIMA with actions in its trajectory (the paper's Appendix A)
TRUNK_VARIANTS = [(name, {}) for name in sorted(TRUNKS)] + [("vima", {"actions": True})]
TRUNK_IDS = [name + ("-actions" if kwargs else "") for name, kwargs in TRUNK_VARIANTS]


@pytest.mark.parametrize("backbone, trunk_kwargs", TRUNK_VARIANTS, ids=TRUNK_IDS)
def test_newest_step_from_the_video_cache_equals_the_full_forward(backbone, trunk_kwargs, kmeans):
    """``encode_video`` once + ``step`` = the full forward at the last window position (padded windows and videos)."""
    parts = make_policy(backbone, kmeans=kmeans, trunk_kwargs=trunk_kwargs, **SMALL)
    enc = parts.encoder.module.eval()
    batch = synthetic_batch(B=4)
    obs, mask, act = batch["observation"], batch["mask"].clone(), batch["action"]
    mask[1, :7] = False  # a first step: one valid observation
    video, video_mask = batch["demo", "video"], batch["demo", "mask"].clone()
    video_mask[2, 10:] = False
    with torch.no_grad():
        full_loc, full_scale = enc(obs, mask, video, video_mask, act)
        obs_tokens, act_tokens = enc.tokenize(obs, act)
        loc, scale = enc.step(enc.encode_video(video, video_mask, 4), obs_tokens, mask, act_tokens)
        # with room reserved for the window's keys/values, reused by consecutive steps
        cache = enc.encode_video(video, video_mask, 4, window=obs.shape[1])
        for _ in range(2):
            loc2, _ = enc.step(cache, obs_tokens, mask, act_tokens)
            torch.testing.assert_close(loc2, full_loc[:, -1], rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(loc, full_loc[:, -1], rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(scale, full_scale[:, -1], rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("backbone, trunk_kwargs", TRUNK_VARIANTS, ids=TRUNK_IDS)
def test_cached_policy_acts_like_the_full_forward_across_resets(backbone, trunk_kwargs, kmeans):
    """The per-episode video cache follows ``is_init`` row by row, as the windows do."""
    from tensordict import TensorDict

    parts = make_policy(backbone, kmeans=kmeans, trunk_kwargs=trunk_kwargs, **SMALL)
    cached, full = parts.policy(), parts.policy(cache_video=False)
    g = torch.Generator().manual_seed(0)
    videos = torch.randn(3, 16, 20, generator=g)
    for t in range(12):
        is_init = torch.tensor([t == 0, t in (0, 5), t in (0, 9)])
        if t == 5:
            videos[1] = torch.randn(16, 20, generator=g)  # a new episode brings a new video
        td = TensorDict({"observation": torch.randn(3, 20, generator=g), "is_init": is_init[:, None],
                         "demo": {"video": videos.clone(), "mask": torch.ones(3, 16, dtype=torch.bool)}}, [3])
        a, b = cached(td.clone())["action"], full(td.clone())["action"]
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-5)
    assert torch.equal(cached._mask, full._mask)


@pytest.mark.parametrize("backbone, trunk_kwargs", TRUNK_VARIANTS, ids=TRUNK_IDS)
def test_a_shorter_history_acts_as_the_trunk_at_that_window_position(backbone, trunk_kwargs, kmeans):
    """``policy(history=3)`` after 10 steps: the full forward over only the last 3 observations, read at
    their last position (as training reads position 2 of a window); the training window's policy acts otherwise."""
    from tensordict import TensorDict

    parts = make_policy(backbone, kmeans=kmeans, trunk_kwargs=trunk_kwargs, **SMALL)
    short, whole, uncached = parts.policy(history=3), parts.policy(), parts.policy(history=3, cache_video=False)
    g = torch.Generator().manual_seed(1)
    video, video_mask = torch.randn(2, 16, 20, generator=g), torch.ones(2, 16, dtype=torch.bool)
    obs = torch.randn(10, 2, 20, generator=g)  # [T, N, obs_dim]
    for t in range(10):
        taken = None if uncached._act is None else uncached._act.clone()  # [N, 3, act_dim]: up to step t - 1
        td = TensorDict({"observation": obs[t], "is_init": torch.full((2, 1), t == 0),
                         "demo": {"video": video, "mask": video_mask}}, [2])
        a, b = short(td.clone())["action"], whole(td.clone())["action"]
        uncached(td.clone())
    assert short._mask.shape == (2, 3) and bool(short._mask.all())
    actions = torch.cat([taken[:, 1:], torch.zeros_like(taken[:, :1])], 1)  # a_7, a_8 and the unseen a_9
    with torch.no_grad():
        loc, _ = parts.encoder.module.eval()(obs[7:].transpose(0, 1), torch.ones(2, 3, dtype=torch.bool),
                                             video, video_mask, actions)
    torch.testing.assert_close(a, parts.action_head.act(loc[:, -1]).clamp(-1, 1), rtol=1e-5, atol=1e-5)
    assert (a - b).abs().max() > 1e-4, "3 observations must act otherwise than the training window's 8"
    for bad in (0, 9, 2.5, True):
        with pytest.raises(ValueError, match="history must be a number of observations from 1 to the training window 8"):
            parts.policy(history=bad)


def test_overfits_a_handful_of_windows(kmeans):
    """On 16 fixed windows, loss_bc falls by a large factor within a few hundred CPU steps."""
    torch.manual_seed(0)
    parts = make_policy("gpt", kmeans=kmeans, **SMALL)
    loss = wldm_loss(parts, alpha1=1e-3, alpha2=0.1)
    batch = synthetic_batch(B=16, seed=3)
    opt = torch.optim.AdamW(loss.parameters(), lr=3e-3)
    first = None
    for step in range(300):
        out = loss(batch)
        total = sum(v for k, v in out.items() if k.startswith("loss_"))
        opt.zero_grad()
        total.backward()
        opt.step()
        first = first if first is not None else out["loss_bc"].item()
    assert out["loss_bc"].item() < first / 10, (first, out["loss_bc"].item())


def test_matmul_attention_equals_sdpa_and_runs_low_precision():
    from wldm.modules.attention import attention_bias, causal_mask, matmul_attention

    g = torch.Generator().manual_seed(0)
    q, k, v = (torch.randn(3, 2, 7, 8, generator=g) for _ in range(3))
    valid = torch.ones(3, 7, dtype=torch.bool)
    valid[0, :2] = False
    mask = causal_mask(valid)  # [3, 1, 7, 7]
    want = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)
    torch.testing.assert_close(matmul_attention(q, k, v, mask), want)
    torch.testing.assert_close(matmul_attention(q, k, v, attention_bias(mask)), want)
    low = matmul_attention(q.bfloat16(), k.bfloat16(), v.bfloat16(), attention_bias(mask))
    assert low.dtype == torch.bfloat16
    torch.testing.assert_close(low.float(), want, rtol=0.05, atol=0.05)


def test_wldm_loss_under_bf16_autocast_matches_float32_and_trains_every_part(kmeans):
    torch.manual_seed(0)
    parts = make_policy("gpt", kmeans=kmeans, **SMALL)
    loss = wldm_loss(parts)
    batch = synthetic_batch()
    torch.manual_seed(1)
    want = loss(batch)
    torch.manual_seed(1)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        got = loss(batch)
    for key in ("loss_bc", "loss_prior_bc", "loss_mi_minus", "loss_mi_plus", "kl"):
        assert got[key].dtype == torch.float32, key  # KL and heads' losses in float32
        torch.testing.assert_close(got[key], want[key], rtol=0.05, atol=0.02, msg=key)
    sum(v for k, v in got.items() if k.startswith("loss_")).backward()
    for name, p in loss.named_parameters():
        assert p.dtype == torch.float32 and p.grad is not None and p.grad.dtype == torch.float32, name
    assert _reaches({n: p.grad.abs().sum().item() > 0 for n, p in loss.named_parameters()}, "prior.")


def test_a_policy_cast_to_bfloat16_as_a_whole_runs_in_bfloat16(kmeans):
    parts = make_policy("gpt", kmeans=kmeans, **SMALL)
    loss = wldm_loss(parts).to(torch.bfloat16)
    batch = synthetic_batch().apply(lambda t: t.bfloat16() if t.is_floating_point() else t)
    out = loss(batch)
    assert torch.isfinite(out["loss_bc"].float()) and torch.isfinite(out["kl"].float())


def test_bucketed_packing_gives_the_same_prefix_keys_and_gradients():
    """Rounding the packed future tokens up to a bucket (bf16 on CPU: kernels reused across batch sizes) is exact."""
    from wldm.modules.attention import PACK_BUCKET, Block, Packing, pack_bucket
    from wldm.modules.trunks import prefix_kv

    torch.manual_seed(0)
    blocks = torch.nn.ModuleList(Block(16, 2) for _ in range(2))
    prefix = torch.randn(3, 9, 16)
    valid = torch.arange(9)[None] <= torch.tensor([[3], [8], [5]])  # 4 + 9 + 6 = 19 valid tokens
    packing = Packing(valid, bucket=8)
    assert packing.pack(prefix).shape == (24, 16)  # 19 rounded up to 3 x 8
    torch.testing.assert_close(packing.unpack(packing.pack(prefix)), prefix * valid[..., None])
    grads = []
    for bucket in (1, 8):
        for p in blocks.parameters():
            p.grad = None
        kvs = prefix_kv(blocks, prefix, valid, bucket=bucket)
        torch.stack(kvs).pow(2).sum().backward()
        grads.append((torch.stack(kvs).detach(), [p.grad for p in blocks.parameters() if p.grad is not None]))
    (kv1, g1), (kv8, g8) = grads
    torch.testing.assert_close(kv8, kv1, rtol=1e-6, atol=1e-6)
    assert len(g8) == len(g1) > 0
    for a, b in zip(g8, g1):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
    assert pack_bucket(prefix) == 1
    assert pack_bucket(prefix.bfloat16()) == PACK_BUCKET
    with torch.autocast("cpu", dtype=torch.bfloat16):
        assert pack_bucket(prefix) == PACK_BUCKET
    with pytest.raises(ValueError, match="bucket must be a positive number of rows, got 0"):
        Packing(valid, bucket=0)


def test_bet_loss_is_cbets_focal_loss_plus_scaled_offset_mse(kmeans):
    from wldm.modules import BeTHead

    head = BeTHead(16, kmeans)
    g = torch.Generator().manual_seed(1)
    h, action = torch.randn(5, 7, 16, generator=g), torch.rand(5, 7, 4, generator=g) * 2 - 1
    logits, offsets = head(h)
    per_step, bins = head.loss(logits, offsets, action, gamma=2.0, offset_loss_scale=1000.0)
    # C-BeT (MinGPT._calc_loss) by hand: the nearest centre's bin, FocalLoss(gamma=2) averaged over the
    # N x T steps, plus offset_loss_scale x F.mse_loss (averaged over N, T and the action dimensions)
    nearest = ((action[..., None, :] - kmeans.centers) ** 2).sum(-1).argmin(-1)
    assert torch.equal(bins, nearest)
    logp = torch.stack([F.log_softmax(logits[n, t], -1)[nearest[n, t]] for n in range(5) for t in range(7)])
    focal = (-((1 - logp.exp()) ** 2) * logp).mean()
    selected = torch.stack([torch.stack([offsets[n, t, nearest[n, t]] for t in range(7)]) for n in range(5)])
    cbet = focal + 1000.0 * F.mse_loss(selected, action - kmeans.centers[nearest])
    assert torch.allclose(per_step.mean(), cbet, rtol=1e-6)
    # the losses pass their scale on: the BC loss grows by exactly scale x the offset MSE
    parts = make_policy("gpt", kmeans=kmeans, obs_dim=20, act_dim=4, prior=None, skill_head=False,
                        deterministic=True, **SMALL)
    batch = synthetic_batch()
    with torch.no_grad():
        h = parts.encoder.module(batch["observation"], batch["mask"], batch["demo", "video"], batch["demo", "mask"])[0]
        logits, offsets = parts.action_head(h)
        bins, target = parts.action_head.kmeans(batch["action"])
        chosen = offsets.gather(-2, bins[..., None, None].expand(*bins.shape, 1, 4)).squeeze(-2)
        mse = ((chosen - target) ** 2).mean(-1)[batch["mask"]].mean()
        plain = VideoBCLoss(parts.encoder, parts.action_head, offset_loss_scale=0.0)(batch)["loss_bc"]
        scaled = VideoBCLoss(parts.encoder, parts.action_head)(batch)["loss_bc"]  # default: C-BeT's 1000
    assert torch.allclose(scaled - plain, 1000.0 * mse, rtol=1e-4)
    assert torch.allclose(VideoBCLoss(parts.encoder, parts.action_head)(batch)["offset_mse"], mse)  # logged as is


def test_sampled_bins_follow_the_softmax_of_the_logits(kmeans):
    from wldm.modules import BeTHead

    head = BeTHead(16, kmeans)
    with torch.no_grad():
        head.mlp[-1].weight.mul_(8)  # uneven bin probabilities
    h = torch.randn(1, 16, generator=torch.Generator().manual_seed(3))
    n = 4000
    uniform = (torch.arange(n, dtype=torch.float64) + 0.5) / n  # an even grid: counts are the probabilities
    with torch.no_grad():
        logits, offsets = head(h)
        actions = head.act(h.expand(n, 16), sample=True, uniform=uniform)  # [n, A]
        every_bin = head.reconstruct(torch.arange(8), offsets.expand(8, 8, 4))  # [K, A]
    bins = (actions[:, None] - every_bin[None]).abs().sum(-1).argmin(-1)
    probs = F.softmax(logits[0], -1)
    assert probs.max() < 0.9 and (probs > 0.05).sum() >= 2  # a distribution where sampling is not argmax
    assert (torch.bincount(bins, minlength=8) / n - probs).abs().max() < 2 / n
    argmax = head.act(h, sample=False)
    assert not torch.allclose(actions, argmax.expand(n, 4))


def test_sampled_bins_depend_on_the_episode_seed_and_step_not_on_the_batch(kmeans):
    from tensordict import TensorDict

    parts = make_policy("gpt", kmeans=kmeans, obs_dim=20, act_dim=4, prior=None, skill_head=False, **SMALL)

    def episode(seed, steps):  # an episode's observations and video, fixed by its seed
        g = torch.Generator().manual_seed(seed)
        return torch.randn(steps, 20, generator=g), torch.randn(16, 20, generator=g)

    def run(seeds, sample=True, steps=12):
        policy = parts.policy(sample=sample)
        eps = [episode(s, steps) for s in seeds]
        out = []
        for k in range(steps):
            td = TensorDict({"observation": torch.stack([o[k] for o, _ in eps]),
                             "demo": {"video": torch.stack([v for _, v in eps]),
                                      "mask": torch.ones(len(seeds), 16, dtype=torch.bool)},
                             "is_init": torch.full((len(seeds), 1), k == 0),
                             "episode_seed": torch.tensor(seeds)}, batch_size=[len(seeds)])
            out.append(policy(td)["action"])
        return torch.stack(out)  # [steps, N, A]

    a, b = run([11, 22, 33]), run([33, 11, 44, 55])
    # one episode's actions wherever it sits in the batch and whoever its neighbours are
    assert torch.allclose(a[:, 0], b[:, 1], atol=1e-5) and torch.allclose(a[:, 2], b[:, 0], atol=1e-5)
    assert torch.equal(run([11, 22, 33]), a)  # and again, exactly
    # the draws differ between episodes: the same observations under another episode seed act otherwise
    policy = parts.policy(sample=True)
    obs, video = episode(11, 1)
    td = lambda s: TensorDict({"observation": obs.expand(64, 20), "demo": {"video": video.expand(64, 16, 20), "mask": torch.ones(64, 16, dtype=torch.bool)},  # noqa: E731
                               "is_init": torch.ones(64, 1, dtype=torch.bool), "episode_seed": s}, batch_size=[64])
    varied = policy(td(torch.arange(64)))["action"]
    assert len({tuple(x) for x in varied.round(decimals=4).tolist()}) > 1
    # sampled, not the argmax bin (an untrained head's logits are nearly flat)
    assert not torch.allclose(a, run([11, 22, 33], sample=False), atol=1e-3)


def test_ib_terms_sit_at_the_window_step_of_their_future_segment(kmeans):
    parts = make_policy("gpt", kmeans=kmeans, obs_dim=20, act_dim=4, **SMALL)
    batch = synthetic_batch()
    last = wldm_loss(parts, reduction="none")(batch)  # default: ib_positions="last"
    for key in ("loss_prior_bc", "loss_mi_minus"):
        assert last[key].shape == (6, 8)
        assert (last[key][:, :-1] == 0).all() and (last[key][:, -1] != 0).all(), key
    spread = wldm_loss(parts, reduction="none", ib_positions="all")(batch)
    assert (spread["loss_prior_bc"][1:, :-1] != 0).all()  # every valid step


def test_bc_at_the_last_k_window_steps_is_the_mean_over_those_steps_alone(kmeans):
    parts = make_policy("gpt", kmeans=kmeans, obs_dim=20, act_dim=4, prior=None, skill_head=False,
                        deterministic=True, **SMALL)
    batch = synthetic_batch()  # W = 8; row 0's first 3 steps are padding
    with torch.no_grad():
        per_step = VideoBCLoss(parts.encoder, parts.action_head, reduction="none")(batch)["loss_bc"]  # [B, W]
        for k, expected in [(8, per_step[batch["mask"]].mean()), (1, per_step[:, -1].mean()),
                            (6, per_step[:, 2:][batch["mask"][:, 2:]].mean()), (3, per_step[:, -3:].mean())]:
            got = VideoBCLoss(parts.encoder, parts.action_head, positions=k)(batch)["loss_bc"]
            assert torch.allclose(got, expected, rtol=1e-6), k
        last = VideoBCLoss(parts.encoder, parts.action_head, positions="last")(batch)["loss_bc"]
        assert torch.equal(last, VideoBCLoss(parts.encoder, parts.action_head, positions=1)(batch)["loss_bc"])
        assert not torch.allclose(per_step[:, -3:].mean(), per_step[batch["mask"]].mean())  # the steps differ
    for bad in (0, -2, 2.5, True, "first"):
        with pytest.raises(ValueError, match="positions must be 'all', 'last' or a number of last window steps"):
            VideoBCLoss(parts.encoder, parts.action_head, positions=bad)


def test_kl_averaged_over_dimensions_weighs_the_kl_one_over_d_as_much(kmeans):
    parts = make_policy("gpt", kmeans=kmeans, obs_dim=20, act_dim=4, **SMALL)
    batch = synthetic_batch()
    D = SMALL["hidden"]

    def mi_minus(**kw):
        parts.encoder.zero_grad(), parts.prior.zero_grad()
        torch.manual_seed(0)
        out = wldm_loss(parts, **kw)(batch)
        out["loss_mi_minus"].backward()
        grads = [p.grad.clone() for p in [*parts.encoder.parameters(), *parts.prior.parameters()] if p.grad is not None]
        return out, torch.cat([g.flatten() for g in grads])

    total, g_total = mi_minus(alpha1=1.0)
    mean, g_mean = mi_minus(alpha1=1.0, kl_reduction="mean")
    _, g_rescaled = mi_minus(alpha1=1.0 / D)
    assert total["kl"] > 1e-2 and torch.equal(mean["kl"], total["kl"])  # the logged KL is the sum either way
    torch.testing.assert_close(mean["loss_mi_minus"], total["loss_mi_minus"] / D)
    torch.testing.assert_close(g_mean, g_rescaled)
    torch.testing.assert_close(g_total, g_mean * D, rtol=1e-4, atol=1e-6)
    with pytest.raises(ValueError, match="kl_reduction must be 'sum' or 'mean', got 'max'"):
        wldm_loss(parts, kl_reduction="max")


def test_episode_uniform_is_splitmix64_of_seed_step_and_policy_seed():
    from wldm.modules.policy import episode_uniform

    mask = (1 << 64) - 1

    def reference(e, k, s):  # in Python's unbounded integers, reduced modulo 2^64
        z = (e * 0x9E3779B97F4A7C15 + k * 0xBF58476D1CE4E5B9 + s * 0x94D049BB133111EB) & mask
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & mask
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & mask
        return ((z ^ (z >> 31)) >> 11) / float(1 << 53)

    g = torch.Generator().manual_seed(0)
    seeds, steps = torch.randint(-2**62, 2**62, (300,), generator=g), torch.randint(0, 1000, (300,), generator=g)
    for s in (0, 7):
        got = episode_uniform(seeds, steps, s)
        assert got.tolist() == [reference(e, k, s) for e, k in zip(seeds.tolist(), steps.tolist())]
    u = episode_uniform(torch.arange(20000), torch.zeros(20000, dtype=torch.long))
    assert 0 <= u.min() and u.max() < 1 and abs(u.mean() - 0.5) < 0.01 and abs(u.std() - 12 ** -0.5) < 0.01


def test_standardised_observations_make_the_encoder_blind_to_the_observations_units(kmeans):
    """With ``standardise_obs`` an affine change of units, applied to the data and its statistics alike,
    leaves every feature unchanged; without it, it does not (so the test can fail)."""
    batch = synthetic_batch()
    g = torch.Generator().manual_seed(3)
    scale, shift = torch.rand(20, generator=g) * 50 + 0.01, torch.randn(20, generator=g) * 10
    mean, std = torch.randn(20, generator=g), torch.rand(20, generator=g) + 0.5

    def features(standardise: bool, units: bool) -> torch.Tensor:
        torch.manual_seed(0)
        enc = make_policy("gpt", kmeans=kmeans, standardise_obs=standardise, **SMALL).encoder.module.eval()
        obs, video = batch["observation"], batch["demo", "video"]
        if standardise:
            enc.set_observation_statistics(mean * scale + shift if units else mean, std * scale if units else std)
        if units:
            obs, video = obs * scale + shift, video * scale + shift
        return enc.features(obs, batch["mask"], video, batch["demo", "mask"])

    torch.testing.assert_close(features(True, True), features(True, False), atol=1e-4, rtol=1e-4)
    assert (features(False, True) - features(False, False)).abs().max() > 1e-1
    with pytest.raises(ValueError, match="statistics must be \\[20\\]"):
        make_policy("gpt", kmeans=kmeans, standardise_obs=True, **SMALL).encoder.module.set_observation_statistics(
            mean[:4], std[:4])
    with pytest.raises(ValueError, match="built with standardise=False"):
        make_policy("gpt", kmeans=kmeans, **SMALL).encoder.module.set_observation_statistics(mean, std)


def test_observation_statistics_are_buffers_only_when_asked_for(kmeans):
    plain = make_policy("gpt", kmeans=kmeans, **SMALL).modules().state_dict()
    assert not any(k.endswith(("tokenizer.mean", "tokenizer.std")) for k in plain)  # old checkpoints load as before
    std = make_policy("gpt", kmeans=kmeans, standardise_obs=True, **SMALL).modules().state_dict()
    extra = sorted(set(std) - set(plain))
    assert extra == sorted(f"{p}.module.{t}_tokenizer.{s}" for p in ("encoder", "prior") for t in ("obs", "frame")
                           for s in ("mean", "std"))


def test_a_decoder_that_reads_the_state_gets_the_encoders_state_token_beside_h_v(kmeans):
    """``decoder_state=True`` (the paper's ``f_theta(a | s_t, h_v)``): every decoder reads the state token; with
    ``h_v`` held fixed the action still follows the state, which a decoder of ``h_v`` alone cannot; the loss
    routes the prior BC's gradient into the prior's own tokenizer, and a policy acts with the token of its state."""
    from tensordict import TensorDict

    parts = make_policy("gpt", kmeans=kmeans, decoder_state=True, **SMALL)
    assert parts.action_head.state_dim == parts.prior_action_head.state_dim == parts.skill_head.state_dim == 32
    enc = parts.encoder.module.eval()
    h = torch.randn(5, 32)
    states = enc.state_tokens(torch.randn(2, 5, 20))  # [2, 5, hidden]
    a, b = (parts.action_head.act(h, state=s) for s in states)
    assert (a - b).abs().max() > 1e-3
    with pytest.raises(ValueError, match=r"reads the state token beside h_v: expected a state \[5, 32\], got None"):
        parts.action_head.act(h)
    plain = make_policy("gpt", kmeans=kmeans, **SMALL).action_head
    with pytest.raises(ValueError, match="reads h_v alone"):
        plain.act(h, state=states[0])

    loss = wldm_loss(parts)
    batch = synthetic_batch()
    prior_bc = _grads(loss, batch, "loss_prior_bc")
    assert _reaches(prior_bc, "prior.module.obs_tokenizer.") and not _reaches(prior_bc, "encoder.")
    bc = _grads(loss, batch, "loss_bc")
    assert _reaches(bc, "encoder.module.obs_tokenizer.") and _reaches(bc, "action_head.")
    plus = _grads(loss, batch, "loss_mi_plus")
    assert _reaches(plus, "skill_head.") and _reaches(plus, "encoder.module.obs_tokenizer.")

    g = torch.Generator().manual_seed(0)
    video, video_mask = torch.randn(2, 16, 20, generator=g), torch.ones(2, 16, dtype=torch.bool)
    obs = torch.randn(2, 20, generator=g)
    for cache_video in (True, False):
        td = TensorDict({"observation": obs, "is_init": torch.ones(2, 1, dtype=torch.bool),
                         "demo": {"video": video, "mask": video_mask}}, [2])
        acted = parts.policy(cache_video=cache_video)(td)["action"]
        window, valid = torch.zeros(2, 8, 20), torch.zeros(2, 8, dtype=torch.bool)  # the first step: newest at the end
        window[:, -1], valid[:, -1] = obs, True
        with torch.no_grad():
            loc, _ = enc(window, valid, video, video_mask, torch.zeros(2, 8, 4))
            expected = parts.action_head.act(loc[:, -1], state=enc.state_tokens(obs)).clamp(-1, 1)
        torch.testing.assert_close(acted, expected, rtol=1e-5, atol=1e-5)
