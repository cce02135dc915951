"""Coefficient schedules over training epochs (alpha1, alpha2 of WL-DM)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Union


class Schedule:
    """A coefficient as a function of the (fractional) training epoch."""

    def __call__(self, epoch: float) -> float:
        raise NotImplementedError


@dataclass(frozen=True)
class Constant(Schedule):
    value: float

    def __call__(self, epoch: float) -> float:
        return float(self.value)


@dataclass(frozen=True)
class Delayed(Schedule):
    """Zero for the first ``start`` epochs, then ``value`` (Meta-World's alpha1: 0 for 10 epochs, then 1e-3)."""

    value: float
    start: float

    def __call__(self, epoch: float) -> float:
        return float(self.value) if epoch >= self.start else 0.0


@dataclass(frozen=True)
class Linear(Schedule):
    """From ``start_value`` to ``end_value`` over ``epochs`` epochs, then constant (Appendix D.4)."""

    start_value: float
    end_value: float
    epochs: float

    def __call__(self, epoch: float) -> float:
        if self.epochs <= 0:
            return float(self.end_value)
        frac = min(max(epoch / self.epochs, 0.0), 1.0)
        return float(self.start_value + frac * (self.end_value - self.start_value))


ScheduleLike = Union[float, int, Schedule, dict]


def as_schedule(value: ScheduleLike) -> Schedule:
    """A number (constant), a :class:`Schedule`, or a config dict such as
    ``{"kind": "delayed", "value": 1e-3, "start": 10}`` / ``{"kind": "linear", ...}``."""
    if isinstance(value, Schedule):
        return value
    if isinstance(value, (int, float)):
        return Constant(float(value))
    if isinstance(value, dict) or hasattr(value, "items"):
        spec = dict(value)
        kind = spec.pop("kind", "constant")
        kinds = {"constant": Constant, "delayed": Delayed, "linear": Linear}
        if kind not in kinds:
            raise ValueError(f"unknown schedule kind {kind!r}; expected one of {sorted(kinds)}")
        try:
            return kinds[kind](**spec)
        except TypeError as e:
            raise ValueError(f"bad {kind} schedule {value!r}: {e}") from None
    raise TypeError(f"cannot make a schedule of {value!r}")
