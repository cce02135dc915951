"""Frame tokenizers: state vectors, task one-hots or pixel frames -> ``hidden``-wide tokens."""

from __future__ import annotations

import torch
from torch import nn


STD_FLOOR = 1e-3  # a dimension that barely moves in the data is scaled by at most 1 / STD_FLOOR


class StateTokenizer(nn.Module):
    """``[*B, in_dim]`` float -> ``[*B, hidden]`` with a two-layer MLP.

    With ``standardise=True`` the input is first standardised, ``(x - mean) / std``, by the buffers
    ``mean`` and ``std`` ``[in_dim]`` (set with :meth:`set_statistics`; saved with the weights)."""

    def __init__(self, in_dim: int, hidden: int, standardise: bool = False) -> None:
        super().__init__()
        self.in_dim, self.standardise = in_dim, standardise
        if standardise:
            self.register_buffer("mean", torch.zeros(in_dim))
            self.register_buffer("std", torch.ones(in_dim))
        self.net = nn.Sequential(nn.Linear(in_dim, hidden), nn.GELU(), nn.Linear(hidden, hidden))

    def set_statistics(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        """Standardise inputs by ``mean`` and ``std`` ``[in_dim]`` (``std`` floored at :data:`STD_FLOOR`)."""
        if not self.standardise:
            raise ValueError("this tokenizer was built with standardise=False")
        if mean.shape != (self.in_dim,) or std.shape != (self.in_dim,):
            raise ValueError(f"statistics must be [{self.in_dim}], got mean {list(mean.shape)}, std {list(std.shape)}")
        self.mean.copy_(mean)
        self.std.copy_(std.clamp_min(STD_FLOOR))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.shape[-1] != self.in_dim:
            raise ValueError(f"StateTokenizer expects [..., {self.in_dim}] frames, got {tuple(x.shape)}")
        x = x.to(self.net[0].weight.dtype)
        if self.standardise:
            x = (x - self.mean) / self.std
        return self.net(x)


class PixelTokenizer(nn.Module):
    """``[*B, 3, H, W]`` uint8 frames -> ``[*B, hidden]`` with a small CNN trained from scratch."""

    def __init__(self, hidden: int, image_size: int = 64, channels: tuple[int, ...] = (32, 64, 64)) -> None:
        super().__init__()
        layers, c_in = [], 3
        for c in channels:
            layers += [nn.Conv2d(c_in, c, kernel_size=4, stride=2, padding=1), nn.GELU()]
            c_in = c
        self.conv = nn.Sequential(*layers)
        side = image_size // 2 ** len(channels)
        self.proj = nn.Linear(c_in * side * side, hidden)
        self.image_size = image_size

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.shape[-3:] != (3, self.image_size, self.image_size):
            raise ValueError(
                f"PixelTokenizer expects [..., 3, {self.image_size}, {self.image_size}] frames, got {tuple(x.shape)}"
            )
        batch = x.shape[:-3]
        x = x.reshape(-1, *x.shape[-3:]).to(self.proj.weight.dtype) / 255.0
        y = self.conv(x).flatten(1)
        return self.proj(y).reshape(*batch, -1)


def make_frame_tokenizer(frames: str, frame_dim: int | None, hidden: int, image_size: int = 64,
                         standardise: bool = False) -> nn.Module:
    """The video-frame tokenizer for ``frames="state"`` (needs ``frame_dim``; ``standardise``: see
    :class:`StateTokenizer`), ``"task"`` (one-hots of ``frame_dim`` tasks, never standardised) or ``"pixels"``."""
    if frames in ("state", "task"):
        if frame_dim is None:
            raise ValueError(f"{frames} frames need frame_dim")
        return StateTokenizer(frame_dim, hidden, standardise and frames == "state")
    if frames == "pixels":
        return PixelTokenizer(hidden, image_size)
    raise ValueError(f"frames must be 'state', 'task' or 'pixels', got {frames!r}")
