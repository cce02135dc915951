"""Learning-rate schedules over a run's optimizer steps, shared by ``wldm train`` and ``wldm floor``.

``constant`` is C-BeT's (``jeffacce/play-to-policy`` trains its prior at one learning rate);
``cosine`` anneals from the base rate to zero over the run's planned steps (SGDR without
restarts, as ``torch.optim.lr_scheduler.CosineAnnealingLR``), which fits a fixed sample budget
more precisely at its end. The factor is a function of the step alone, so a resumed run
continues the same curve without a scheduler state in its checkpoint.
"""

from __future__ import annotations

import math

import torch

LR_SCHEDULES = ("constant", "cosine")


def check_lr_schedule(name: str) -> str:
    """``name`` if it is one of :data:`LR_SCHEDULES`, else a ``ValueError`` naming them."""
    if name not in LR_SCHEDULES:
        raise ValueError(f"lr_schedule must be one of {list(LR_SCHEDULES)}, got {name!r}")
    return name


def lr_factor(schedule: str, step: int, total_steps: int) -> float:
    """The multiple of the base learning rate for optimizer step ``step`` (0-based) of a ``total_steps`` run."""
    if check_lr_schedule(schedule) == "constant":
        return 1.0
    if total_steps < 1:
        raise ValueError(f"a cosine schedule needs total_steps >= 1, got {total_steps}")
    return 0.5 * (1.0 + math.cos(math.pi * min(step, total_steps) / total_steps))


def set_lr(optim: torch.optim.Optimizer, base_lr: float, schedule: str, step: int, total_steps: int) -> float:
    """Set every parameter group of ``optim`` to step ``step``'s learning rate; returns it."""
    lr = base_lr * lr_factor(schedule, step, total_steps)
    for group in optim.param_groups:
        group["lr"] = lr
    return lr
