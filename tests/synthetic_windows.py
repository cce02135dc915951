"""Synthetic training windows, a small model's settings and gradient probes, shared by the module and loss tests."""

import torch

from wldm.objectives import WLDMLoss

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


def wldm_loss(parts, **kw):
    kw = {"alpha1": 1.0, "alpha2": 1.0} | kw
    return WLDMLoss(parts.encoder, parts.action_head, parts.prior, parts.prior_action_head, parts.skill_head, **kw)


def reaches_any(got, prefix):
    return any(v for k, v in got.items() if k.startswith(prefix))


def parameter_grads(loss_module, batch, term):
    loss_module.zero_grad(set_to_none=True)
    torch.manual_seed(0)
    loss_module(batch)[term].backward()
    got = {}
    for name, p in loss_module.named_parameters():
        got[name] = p.grad is not None and p.grad.abs().sum().item() > 0
    return got
