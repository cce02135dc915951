"""Heads: the Gaussian representation head, the BeT action head, the skill head."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from wldm.data.kmeans import ActionKMeans


class GaussianHead(nn.Module):
    """Features ``[*B, H]`` -> diagonal Gaussian over ``h_v``: ``loc, scale`` ``[*B, D]``.

    With ``deterministic=True`` (baselines) the scale is zero and ``h_v`` is ``loc``.
    ``loc`` and ``scale`` have the dtype of the head's weights, so float32 under
    ``torch.autocast`` (the KL and the noise of ``h_v`` need the precision).
    """

    def __init__(self, hidden: int, repr_dim: int, deterministic: bool = False, min_scale: float = 1e-4) -> None:
        super().__init__()
        self.deterministic, self.min_scale = deterministic, min_scale
        self.loc = nn.Linear(hidden, repr_dim)
        self.scale = None if deterministic else nn.Linear(hidden, repr_dim)

    def mean(self, features: torch.Tensor) -> torch.Tensor:
        """``loc`` alone (what a policy executes)."""
        return self.loc(features)

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        dtype = self.loc.weight.dtype  # float32 under autocast; a model cast as a whole keeps its dtype
        loc = self.loc(features).to(dtype)
        if self.scale is None:
            return loc, torch.zeros_like(loc)
        return loc, F.softplus(self.scale(features).to(dtype)) + self.min_scale


def focal_loss(logits: torch.Tensor, target: torch.Tensor, gamma: float = 2.0) -> torch.Tensor:
    """Per-element focal loss ``-(1 - p_t)^gamma log p_t`` (``gamma=0``: cross-entropy).

    ``logits`` ``[*B, K]``, ``target`` ``[*B]`` long; returns ``[*B]``.
    """
    logp = F.log_softmax(logits, dim=-1).gather(-1, target.unsqueeze(-1)).squeeze(-1)
    if gamma == 0:
        return -logp
    return -((1 - logp.exp()) ** gamma) * logp


class BeTHead(nn.Module):
    """Behaviour-Transformer action decoder over the dataset's k-means bins.

    ``h`` ``[*B, D]`` -> bin logits ``[*B, K]`` and per-bin offsets ``[*B, K, A]``;
    an action is ``centers[bin] + offset[bin]``.  The centres are a frozen buffer.

    ``state_dim > 0``: the decoder also reads the state, ``f_theta(a | s_t, h_v)`` (the paper's
    Eq. 1), as ``state`` ``[*B, state_dim]`` (the encoder's token of ``s_t``) beside ``h``, so that
    what it knows of the state does not pass through the noise of a stochastic ``h_v``.
    """

    def __init__(self, repr_dim: int, kmeans: ActionKMeans, hidden: int | None = None, state_dim: int = 0) -> None:
        super().__init__()
        self.kmeans = ActionKMeans(kmeans.centers)  # own copy: a frozen buffer, moved with the head
        K, A = kmeans.centers.shape
        hidden = hidden or max(repr_dim, 64)
        self.n_bins, self.act_dim, self.state_dim = K, A, int(state_dim)
        self.mlp = nn.Sequential(nn.Linear(repr_dim + self.state_dim, hidden), nn.GELU(), nn.Linear(hidden, K * (1 + A)))

    def forward(self, h: torch.Tensor, state: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        out = self.mlp(decoder_input(h, state, self.state_dim))
        logits, offsets = out.split([self.n_bins, self.n_bins * self.act_dim], dim=-1)
        return logits, offsets.reshape(*h.shape[:-1], self.n_bins, self.act_dim)

    def loss(
        self,
        logits: torch.Tensor,
        offsets: torch.Tensor,
        action: torch.Tensor,
        gamma: float = 2.0,
        offset_loss_scale: float = 1000.0,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-step ``(loss [*B], true bin [*B])``, C-BeT's BeT loss (``jeffacce/play-to-policy``,
        ``MinGPT._calc_loss``): ``focal(gamma) + offset_loss_scale * mean over action dims of
        (offset[true bin] - (action - centers[true bin]))^2``, so that its mean over steps equals
        C-BeT's ``FocalLoss + offset_loss_scale * F.mse_loss``."""
        focal, offset_error, bins = self.loss_terms(logits, offsets, action, gamma)
        return focal + offset_loss_scale * offset_error, bins

    def loss_terms(self, logits: torch.Tensor, offsets: torch.Tensor, action: torch.Tensor,
                   gamma: float = 2.0) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The parts of :meth:`loss`: ``(focal loss [*B], true bin's offset squared error averaged over
        action dimensions [*B], true bin [*B])``."""
        bins, target_offset = self.kmeans(action)
        pred_offset = offsets.gather(-2, bins[..., None, None].expand(*bins.shape, 1, self.act_dim)).squeeze(-2)
        offset_error = F.mse_loss(pred_offset, target_offset, reduction="none").mean(-1)
        return focal_loss(logits, bins, gamma), offset_error, bins

    def reconstruct(self, bins: torch.Tensor, offsets: torch.Tensor) -> torch.Tensor:
        """``centers[bins] + offsets[bins]``: ``bins`` ``[*B]``, ``offsets`` ``[*B, K, A]`` -> ``[*B, A]``."""
        chosen = offsets.gather(-2, bins[..., None, None].expand(*bins.shape, 1, self.act_dim)).squeeze(-2)
        return self.kmeans.centers[bins] + chosen

    def act(self, h: torch.Tensor, sample: bool = False, temperature: float = 1.0,
            uniform: torch.Tensor | None = None, state: torch.Tensor | None = None) -> torch.Tensor:
        """An action ``[*B, A]``: the argmax bin, or with ``sample=True`` a bin drawn from
        ``softmax(logits / temperature)`` (C-BeT's ``Categorical(logits=logits).sample()``), plus its offset.

        ``uniform`` ``[*B]`` in ``[0, 1)``: the draw's randomness (inverse CDF), for samples that
        depend on the caller's seeds only, not on the batch they sit in; ``None``: torch's generator.
        ``state``: the state token, for a head built with ``state_dim > 0``.
        """
        logits, offsets = self(h, state)
        if not sample:
            return self.reconstruct(logits.argmax(-1), offsets)
        probs = F.softmax(logits.float() / temperature, dim=-1)  # [*B, K]
        if uniform is None:
            bins = torch.multinomial(probs.reshape(-1, self.n_bins), 1).reshape(logits.shape[:-1])
        else:
            cdf = probs.cumsum(-1)
            bins = (cdf < uniform[..., None] * cdf[..., -1:]).sum(-1).clamp_max(self.n_bins - 1)
        return self.reconstruct(bins, offsets)


class SkillHead(nn.Module):
    """``h_v`` ``[*B, D]`` -> logits ``[*B, M, K]`` of the cluster ids of the next ``M`` actions.

    ``state_dim > 0``: it also reads the state token ``[*B, state_dim]``, ``f_psi(x_t | s_t, h_v)`` (Eq. 6).
    """

    def __init__(self, repr_dim: int, n_clusters: int, horizon: int, state_dim: int = 0) -> None:
        super().__init__()
        self.horizon, self.n_clusters, self.state_dim = horizon, n_clusters, int(state_dim)
        self.net = nn.Sequential(nn.Linear(repr_dim + self.state_dim, repr_dim), nn.GELU(),
                                 nn.Linear(repr_dim, horizon * n_clusters))

    def forward(self, h: torch.Tensor, state: torch.Tensor | None = None) -> torch.Tensor:
        return self.net(decoder_input(h, state, self.state_dim)).reshape(*h.shape[:-1], self.horizon, self.n_clusters)


def decoder_input(h: torch.Tensor, state: torch.Tensor | None, state_dim: int) -> torch.Tensor:
    """``h`` ``[*B, D]``, with the state token ``[*B, state_dim]`` after it for a decoder that reads the state."""
    if not state_dim:
        if state is not None:
            raise ValueError("this decoder reads h_v alone (built with state_dim=0); got a state")
        return h
    if state is None or state.shape[-1] != state_dim or state.shape[:-1] != h.shape[:-1]:
        raise ValueError(f"this decoder reads the state token beside h_v: expected a state [{', '.join(map(str, h.shape[:-1]))}, "
                         f"{state_dim}], got {None if state is None else list(state.shape)}")
    return torch.cat([h, state.to(h.dtype)], dim=-1)


def decoder_state(encoder, head: nn.Module, observation: torch.Tensor) -> torch.Tensor | None:
    """What ``head`` reads beside ``h_v``: the state tokens ``[*B, hidden]`` of ``observation`` ``[*B, obs_dim]``
    from ``encoder`` (its :meth:`~wldm.modules.VideoStateEncoder.state_tokens`) for a head built with
    ``state_dim > 0``; ``None`` for one that reads ``h_v`` alone."""
    return encoder.state_tokens(observation) if head.state_dim else None
