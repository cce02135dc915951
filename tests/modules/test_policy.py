"""The policy's modules on synthetic data: every backbone in a collector, the video cache, histories, attention, sampled bins, observation statistics."""

import pytest
import torch
import torch.nn.functional as F
from torchrl.collectors import Collector

from synthetic_windows import SMALL, parameter_grads, reaches_any, synthetic_batch, wldm_loss
from wldm.envs import make_env
from wldm.modules import TRUNKS, make_policy
from wldm.objectives import ViPLoss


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


def test_a_policy_cast_to_bfloat16_as_a_whole_runs_in_bfloat16(kmeans):
    parts = make_policy("gpt", kmeans=kmeans, **SMALL)
    loss = wldm_loss(parts).to(torch.bfloat16)
    batch = synthetic_batch().apply(lambda t: t.bfloat16() if t.is_floating_point() else t)
    out = loss(batch)
    assert torch.isfinite(out["loss_bc"].float()) and torch.isfinite(out["kl"].float())


def test_bucketed_packing_gives_the_same_prefix_keys_and_gradients():
    """Rounding the packed future tokens up to a bucket (bf16 on CPU: kernels reused across batch sizes) is exact."""
    from wldm.modules.attention import PACK_BUCKET, Block, Packing, pack_bucket
    from wldm.modules.prefix_cache import prefix_kv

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
    prior_bc = parameter_grads(loss, batch, "loss_prior_bc")
    assert reaches_any(prior_bc, "prior.module.obs_tokenizer.") and not reaches_any(prior_bc, "encoder.")
    bc = parameter_grads(loss, batch, "loss_bc")
    assert reaches_any(bc, "encoder.module.obs_tokenizer.") and reaches_any(bc, "action_head.")
    plus = parameter_grads(loss, batch, "loss_mi_plus")
    assert reaches_any(plus, "skill_head.") and reaches_any(plus, "encoder.module.obs_tokenizer.")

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
