"""Closing TorchRL collectors."""

from __future__ import annotations


def shutdown_collector(collector) -> None:
    """Shut ``collector`` down, its weight-sync schemes included, while the interpreter still runs.

    A scheme left to its ``__del__`` at interpreter exit sends its workers a last message through a
    ``multiprocessing`` queue, whose feeder thread cannot start once the interpreter is finalising: the
    process then never exits (seen after a reproduce command that collected data and evaluated)."""
    collector.shutdown()
    schemes = getattr(collector, "_weight_sync_schemes", None) or {}
    for scheme in list(schemes.values()):
        scheme.shutdown()
