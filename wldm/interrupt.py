"""``kill`` (SIGTERM) unwinds like Ctrl-C, so worker processes are shut down and nothing is left half-done.

Python's default SIGTERM ends a process at once: ``finally`` blocks do not run, so a
collector's worker processes (TorchRL's ``MultiSyncCollector``, a ``ProcessPoolExecutor``)
keep running as orphans. With :func:`unwind_on_sigterm` installed, SIGTERM raises
``SystemExit(143)`` instead: collectors shut their workers down and the atomic writers
drop their temporary files. (Signals reach the main thread only; elsewhere nothing changes.)
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

SIGTERM_EXIT = 128 + int(signal.SIGTERM)  # the exit status a killed shell command reports


def _unwind(signum: int, frame) -> None:
    raise SystemExit(128 + signum)


def unwind_on_sigterm() -> None:
    """Install the handler for good (e.g. as a worker process's ``initializer``)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _unwind)


@contextlib.contextmanager
def sigterm_unwinds() -> Iterator[None]:
    """Within the block SIGTERM raises ``SystemExit(143)``; the previous handler comes back after."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _unwind)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
