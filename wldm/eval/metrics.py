"""Episode metrics: functions of one episode's record, averaged per combination by :class:`EvalReport`.

An episode's record is the dict ``results.json`` keeps per episode: ``combo`` (the demanded order),
``completed`` (the scene's tasks it completed, as letters in the order it completed them), ``ordered``
and ``set`` (the success counts), ``steps``, ``video`` and ``run``. A metric maps one record to a
number; every registered metric gets a per-combination mean (``per_combo``) and the Avg ± std over
combinations (``summary``: ``<name>_mean``, ``<name>_std``) in the report and its ``results.json``::

    from wldm.eval import register_metric
    from wldm.analyze.orders import done_in_turn

    @register_metric("in_turn")
    def in_turn(episode):  # the demanded tasks done each in its turn (the longest correct prefix)
        return done_in_turn(episode["combo"], episode["completed"])
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

EpisodeMetric = Callable[[Mapping], float]

METRICS: dict[str, EpisodeMetric] = {}


def register_metric(name: str) -> Callable[[EpisodeMetric], EpisodeMetric]:
    """Decorator: report ``fn(episode_record)`` as the episode metric ``name``."""
    if not name.isidentifier():
        raise ValueError(f"a metric's name is a key of results.json; expected an identifier, got {name!r}")

    def deco(fn: EpisodeMetric) -> EpisodeMetric:
        if not callable(fn):
            raise TypeError(f"metric {name!r}: expected a function of one episode's record, got {fn!r}")
        if name in METRICS and METRICS[name] is not fn:
            raise ValueError(f"metric {name!r} is already registered ({METRICS[name].__name__})")
        METRICS[name] = fn
        return fn

    return deco


def unregister_metric(name: str) -> None:
    """Stop reporting the metric ``name`` (the built-in ``ordered`` and ``set`` stay)."""
    if name in ("ordered", "set"):
        raise ValueError(f"{name!r} is a built-in metric, every table reads it")
    METRICS.pop(name, None)


@register_metric("ordered")
def ordered(episode: Mapping) -> float:
    """The ordered success count: demanded tasks completed in the demanded order."""
    return float(episode["ordered"])


@register_metric("set")
def set_count(episode: Mapping) -> float:
    """The set success count: demanded tasks completed in any order."""
    return float(episode["set"])
