"""Frame tokenizers: state vectors or pixel frames -> ``hidden``-wide tokens."""

from __future__ import annotations

import torch
from torch import nn


class StateTokenizer(nn.Module):
    """``[*B, in_dim]`` float -> ``[*B, hidden]`` with a two-layer MLP."""

    def __init__(self, in_dim: int, hidden: int) -> None:
        super().__init__()
        self.in_dim = in_dim
        self.net = nn.Sequential(nn.Linear(in_dim, hidden), nn.GELU(), nn.Linear(hidden, hidden))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.shape[-1] != self.in_dim:
            raise ValueError(f"StateTokenizer expects [..., {self.in_dim}] frames, got {tuple(x.shape)}")
        return self.net(x.to(self.net[0].weight.dtype))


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


def make_frame_tokenizer(frames: str, frame_dim: int | None, hidden: int, image_size: int = 64) -> nn.Module:
    """The video-frame tokenizer for ``frames="state"`` (needs ``frame_dim``) or ``"pixels"``."""
    if frames == "state":
        if frame_dim is None:
            raise ValueError("state frames need frame_dim")
        return StateTokenizer(frame_dim, hidden)
    if frames == "pixels":
        return PixelTokenizer(hidden, image_size)
    raise ValueError(f"frames must be 'state' or 'pixels', got {frames!r}")
