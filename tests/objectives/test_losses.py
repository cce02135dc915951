"""The losses on synthetic windows: keys, reductions, gradient routing, the KL, C-BeT's decoder loss, schedules, ablations, precision."""

import pytest
import torch
import torch.nn.functional as F

from synthetic_windows import SMALL, parameter_grads, reaches_any, synthetic_batch, wldm_loss
from wldm.envs import make_env
from wldm.modules import focal_loss, make_policy
from wldm.objectives import Delayed, Linear, VideoBCLoss, ViPLoss, as_schedule, gaussian_kl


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


def test_gradient_routing_per_term(kmeans):
    parts = make_policy("gpt", kmeans=kmeans, **SMALL)
    loss = wldm_loss(parts)
    batch = synthetic_batch()
    plus = parameter_grads(loss, batch, "loss_mi_plus")
    assert reaches_any(plus, "encoder.") and reaches_any(plus, "skill_head.")
    assert not reaches_any(plus, "prior.") and not reaches_any(plus, "prior_action_head.") and not reaches_any(plus, "action_head.")
    prior_bc = parameter_grads(loss, batch, "loss_prior_bc")
    assert reaches_any(prior_bc, "prior.") and reaches_any(prior_bc, "prior_action_head.")
    assert not reaches_any(prior_bc, "encoder.") and not reaches_any(prior_bc, "skill_head.") and not reaches_any(prior_bc, "action_head.")
    minus = parameter_grads(loss, batch, "loss_mi_minus")
    assert reaches_any(minus, "encoder.") and reaches_any(minus, "prior.")
    assert not reaches_any(minus, "action_head.") and not reaches_any(minus, "skill_head.") and not reaches_any(minus, "prior_action_head.")
    bc = parameter_grads(loss, batch, "loss_bc")
    assert reaches_any(bc, "encoder.") and reaches_any(bc, "action_head.") and not reaches_any(bc, "prior.")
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
    assert reaches_any({n: p.grad.abs().sum().item() > 0 for n, p in loss.named_parameters()}, "prior.")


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
