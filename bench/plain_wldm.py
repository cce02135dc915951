"""A straightforward eager WL-DM in plain PyTorch: no TensorDict, no TorchRL, no tricks.

The reference that ``bench/train_speed.py`` measures the framework against: the same
networks (parameter names match ``PolicyParts.modules()`` without the
``TensorDictModule`` ``.module`` level, so one state dict loads into both), the same
forward and the same loss terms as :class:`wldm.objectives.WLDMLoss` with its
defaults (BC on every window step, prior BC and KL at the last window step, skill CE
from ``h_v`` at the anchor step, mean reduction, focal gamma 2 plus 1000 x the offset MSE
averaged over action dimensions, as C-BeT), written the way a
researcher would write it in one file: every encoder runs its whole token sequence
through every block, with ``F.scaled_dot_product_attention``.

It draws its reparameterisation noise in the same order as ``WLDMLoss`` (posterior,
then prior), so under the same seed both give the same loss.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class MLP2(nn.Module):
    """``Linear -> GELU -> Linear`` (the tokenizers' and heads' MLP), under ``.net``."""

    def __init__(self, d_in: int, d_hidden: int, d_out: int) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Linear(d_in, d_hidden), nn.GELU(), nn.Linear(d_hidden, d_out))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class SelfAttention(nn.Module):
    def __init__(self, hidden: int, heads: int) -> None:
        super().__init__()
        self.heads = heads
        self.q, self.kv, self.out = nn.Linear(hidden, hidden), nn.Linear(hidden, 2 * hidden), nn.Linear(hidden, hidden)

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        B, S, H = x.shape
        q = self.q(x).view(B, S, self.heads, -1).transpose(1, 2)  # [B, h, S, d]
        k, v = self.kv(x).view(B, S, 2, self.heads, -1).permute(2, 0, 3, 1, 4)  # 2 x [B, h, S, d]
        y = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)
        return self.out(y.transpose(1, 2).reshape(B, S, H))


class Block(nn.Module):
    def __init__(self, hidden: int, heads: int) -> None:
        super().__init__()
        self.norm1, self.norm2 = nn.LayerNorm(hidden), nn.LayerNorm(hidden)
        self.attn = SelfAttention(hidden, heads)
        self.mlp = nn.Sequential(nn.Linear(hidden, 4 * hidden), nn.GELU(), nn.Linear(4 * hidden, hidden))

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        x = x + self.attn(self.norm1(x), mask)
        return x + self.mlp(self.norm2(x))


class Trunk(nn.Module):
    """Causal GPT over ``[video tokens, observation tokens]``; features at the observations."""

    def __init__(self, hidden: int, layers: int, heads: int, max_video: int, window: int) -> None:
        super().__init__()
        self.video_pos = nn.Parameter(torch.zeros(max_video, hidden))
        self.window_pos = nn.Parameter(torch.zeros(window, hidden))
        self.types = nn.Parameter(torch.zeros(3, hidden))
        self.norm = nn.LayerNorm(hidden)
        self.blocks = nn.ModuleList(Block(hidden, heads) for _ in range(layers))

    def forward(self, video, video_mask, obs, obs_mask):
        Lv, W = video.shape[1], obs.shape[1]
        x = torch.cat([video + self.video_pos[:Lv] + self.types[0], obs + self.window_pos[:W] + self.types[1]], 1)
        valid = torch.cat([video_mask, obs_mask], 1)  # [B, S]
        S = Lv + W
        tril = torch.ones(S, S, dtype=torch.bool).tril()
        mask = (tril & valid[:, None, :]) | torch.eye(S, dtype=torch.bool)  # [B, S, S]
        mask = mask[:, None]
        for block in self.blocks:
            x = block(x, mask)
        return self.norm(x[:, Lv:])  # [B, W, H]


class Encoder(nn.Module):
    """``(observation window, video) -> (loc, scale)`` of ``h_v`` per window step."""

    def __init__(self, obs_dim: int, hidden: int, layers: int, heads: int, max_video: int, window: int) -> None:
        super().__init__()
        self.trunk = Trunk(hidden, layers, heads, max_video, window)
        self.obs_tokenizer = MLP2(obs_dim, hidden, hidden)
        self.frame_tokenizer = MLP2(obs_dim, hidden, hidden)
        self.head = nn.Module()
        self.head.loc, self.head.scale = nn.Linear(hidden, hidden), nn.Linear(hidden, hidden)

    def forward(self, obs, obs_mask, video, video_mask):
        f = self.trunk(self.frame_tokenizer(video), video_mask, self.obs_tokenizer(obs), obs_mask)
        return self.head.loc(f), F.softplus(self.head.scale(f)) + 1e-4


class BeT(nn.Module):
    """Bin logits and per-bin offsets over frozen k-means centres."""

    def __init__(self, hidden: int, centers: torch.Tensor) -> None:
        super().__init__()
        self.kmeans = nn.Module()
        self.kmeans.register_buffer("centers", centers.clone())
        K, A = centers.shape
        self.mlp = nn.Sequential(nn.Linear(hidden, max(hidden, 64)), nn.GELU(), nn.Linear(max(hidden, 64), K * (1 + A)))

    def loss(self, h, action):  # per step [B, W]
        centers = self.kmeans.centers
        K, A = centers.shape
        out = self.mlp(h)
        logits, offsets = out[..., :K], out[..., K:].reshape(*h.shape[:-1], K, A)
        bins = torch.cdist(action.reshape(-1, A), centers).argmin(-1).reshape(action.shape[:-1])
        target_offset = action - centers[bins]
        pred = offsets.gather(-2, bins[..., None, None].expand(*bins.shape, 1, A)).squeeze(-2)
        logp = F.log_softmax(logits, -1).gather(-1, bins[..., None]).squeeze(-1)
        focal = -((1 - logp.exp()) ** 2) * logp
        return focal + 1000.0 * ((pred - target_offset) ** 2).mean(-1)


class PlainWLDM(nn.Module):
    """Encoder, prior, two BeT heads and the skill head; :meth:`forward` is the WL-DM loss."""

    def __init__(self, centers: torch.Tensor, obs_dim: int = 20, hidden: int = 120, layers: int = 6, heads: int = 6,
                 window: int = 20, video_frames: int = 64, future_max: int = 40, skill_horizon: int = 10) -> None:
        super().__init__()
        self.encoder = Encoder(obs_dim, hidden, layers, heads, video_frames, window)
        self.prior = Encoder(obs_dim, hidden, layers, heads, future_max + 1, window)
        self.action_head, self.prior_action_head = BeT(hidden, centers), BeT(hidden, centers)
        self.skill_head = MLP2(hidden, hidden, skill_horizon * centers.shape[0])
        self.horizon, self.n_clusters = skill_horizon, centers.shape[0]

    def load_from_parts(self, state: dict) -> None:
        """Load ``PolicyParts.modules().state_dict()``."""
        self.load_state_dict({k.replace(".module.", "."): v for k, v in state.items()})

    def forward(self, obs, action, mask, video, video_mask, future, future_mask, targets, target_mask,
                alpha1: float, alpha2: float) -> dict[str, torch.Tensor]:
        m = mask.float()
        n = m.sum().clamp_min(1)
        last = torch.zeros_like(m)
        last[:, -1] = m[:, -1]  # the step whose future segment the prior sees
        n_last = last.sum().clamp_min(1)
        loc, scale = self.encoder(obs, mask, video, video_mask)
        h = loc + scale * torch.randn_like(loc)
        loss_bc = (self.action_head.loss(h, action) * m).sum() / n
        p_loc, p_scale = self.prior(obs, mask, future, future_mask)
        h_prior = p_loc + p_scale * torch.randn_like(p_loc)
        loss_prior_bc = (self.prior_action_head.loss(h_prior, action) * last).sum() / n_last
        kl = (torch.log(p_scale / scale) + (scale**2 + (loc - p_loc) ** 2) / (2 * p_scale**2) - 0.5).sum(-1)
        loss_mi_minus = alpha1 * (kl * last).sum() / n_last
        logits = self.skill_head(h[:, -1]).reshape(h.shape[0], self.horizon, self.n_clusters)
        M = min(self.horizon, targets.shape[1])
        t_mask = (target_mask & (targets != -100))[:, :M]
        ce = F.cross_entropy(logits[:, :M].transpose(1, 2), targets[:, :M].clamp_min(0), reduction="none")
        loss_mi_plus = alpha2 * (ce * t_mask).sum() / t_mask.sum().clamp_min(1)
        return {"loss_bc": loss_bc, "loss_prior_bc": loss_prior_bc, "loss_mi_minus": loss_mi_minus,
                "loss_mi_plus": loss_mi_plus}


def plain_inputs(td) -> tuple[torch.Tensor, ...]:
    """The plain tensors of a training batch (a TensorDict of windows), in :meth:`PlainWLDM.forward` order."""
    return (td["observation"], td["action"], td["mask"], td["demo", "video"], td["demo", "mask"],
            td["future", "video"], td["future", "mask"], td["skill", "target"], td["skill", "target_mask"])


class ModulesPlainLoss(torch.nn.Module):
    """The *library's* networks (``PolicyParts``) driven with plain tensors: no TensorDict, no LossModule.

    The same loss as :class:`PlainWLDM`; timing it against ``WLDMLoss`` on the same
    modules isolates the framework's own cost (TensorDict batches, key routing,
    LossModule dispatch) from the modules' computation.
    """

    def __init__(self, parts) -> None:
        super().__init__()
        self.encoder, self.prior = parts.encoder.module, parts.prior.module
        self.action_head, self.prior_action_head = parts.action_head, parts.prior_action_head
        self.skill_head = parts.skill_head

    @staticmethod
    def _bc(head, h, action, m, n):
        logits, offsets = head(h)
        per_step, _ = head.loss(logits, offsets, action)
        return (per_step * m).sum() / n

    def forward(self, obs, action, mask, video, video_mask, future, future_mask, targets, target_mask,
                alpha1: float, alpha2: float) -> dict[str, torch.Tensor]:
        m = mask.float()
        n = m.sum().clamp_min(1)
        last = torch.zeros_like(m)
        last[:, -1] = m[:, -1]  # the step whose future segment the prior sees
        n_last = last.sum().clamp_min(1)
        loc, scale = self.encoder(obs, mask, video, video_mask)
        h = loc + scale * torch.randn_like(loc)
        p_loc, p_scale = self.prior(obs, mask, future, future_mask)
        h_prior = p_loc + p_scale * torch.randn_like(p_loc)
        kl = (torch.log(p_scale / scale) + (scale**2 + (loc - p_loc) ** 2) / (2 * p_scale**2) - 0.5).sum(-1)
        logits = self.skill_head(h[:, -1])
        M = min(logits.shape[1], targets.shape[1])
        t_mask = (target_mask & (targets != -100))[:, :M]
        ce = F.cross_entropy(logits[:, :M].transpose(1, 2), targets[:, :M].clamp_min(0), reduction="none")
        return {"loss_bc": self._bc(self.action_head, h, action, m, n),
                "loss_prior_bc": self._bc(self.prior_action_head, h_prior, action, last, n_last),
                "loss_mi_minus": alpha1 * (kl * last).sum() / n_last,
                "loss_mi_plus": alpha2 * (ce * t_mask).sum() / t_mask.sum().clamp_min(1)}
