"""Masked loss reduction, and the data-parallel view of it that every wldm loss uses.

Under DDP each process holds rows ``offset .. offset + B`` of a global batch of ``total``
(:class:`BatchShard`). A ``"mean"`` loss is then the mean over the *global* batch's valid steps (their count
all-reduced over the default process group), so that DDP's gradient average equals the gradient of the
global batch; and reparameterisation noise is drawn for the global batch and sliced, so that N processes
train exactly as one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
import torch.distributed as dist

Reduction = Literal["mean", "sum", "none"]


def reduce_masked(x: torch.Tensor, mask: torch.Tensor, reduction: Reduction) -> torch.Tensor:
    """``x`` ``[...]`` over the steps of ``mask`` (same shape): their mean, their sum, or ``x`` with the
    others zeroed (``"none"``). A mean over no step is 0."""
    x = x * mask.to(x.dtype)
    if reduction == "none":
        return x
    if reduction == "sum":
        return x.sum()
    return x.sum() / mask.sum().clamp_min(1)


@dataclass(frozen=True)
class BatchShard:
    """This process's rows ``offset .. offset + B`` of a global batch of ``total`` rows."""

    offset: int
    total: int

    def rows(self, n: int) -> slice:
        return slice(self.offset, self.offset + n)


def reduce_loss(x: torch.Tensor, mask: torch.Tensor, reduction: Reduction, shard: BatchShard | None) -> torch.Tensor:
    """:func:`reduce_masked`; with a ``shard``, a ``"mean"`` is over the global batch's valid steps."""
    if shard is None or reduction != "mean":
        return reduce_masked(x, mask, reduction)
    count = mask.sum().to(x.dtype).detach()
    world = 1
    if dist.is_available() and dist.is_initialized():
        dist.all_reduce(count)
        world = dist.get_world_size()
    return (x * mask.to(x.dtype)).sum() / (count.clamp_min(1) / world)


def rsample(loc: torch.Tensor, scale: torch.Tensor, shard: BatchShard | None) -> torch.Tensor:
    """``loc + scale * eps`` ``[B, ...]``; with a ``shard``, ``eps`` is its rows of the global batch's noise."""
    if shard is None:
        return loc + scale * torch.randn_like(loc)
    eps = torch.randn((shard.total, *loc.shape[1:]), dtype=loc.dtype, device=loc.device)
    return loc + scale * eps[shard.rows(loc.shape[0])]
