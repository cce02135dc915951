"""Rows run at once in worker processes, which may share their cores as rows finish (``share_idle_cores``)."""

from __future__ import annotations

import multiprocessing as mp
import sys
from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Callable

from wldm.interrupt import unwind_on_sigterm
from wldm.reproduce.status import CommandClock, status_line

_active_rows = None  # in a reproduce worker with share_idle_cores: how many rows the workers hold now (shared int)


_cores = 1  # ... and the cores they share


_stop = None  # in a reproduce worker: set once any row has failed (a multiprocessing.Event shared by the workers)


class RowNotStarted(RuntimeError):
    """A queued row that a worker did not start because another row had failed."""


def start_worker(stop=None, active_rows=None, cores: int = 1) -> None:
    """Initializer of reproduce's worker processes: SIGTERM unwinds; ``stop`` (a ``multiprocessing.Event``)
    is set by the first row that fails, and no row starts after it; with ``active_rows`` (a
    ``multiprocessing.Value``), rows share ``cores`` (:func:`shared_threads`)."""
    global _active_rows, _cores, _stop
    unwind_on_sigterm()
    _active_rows, _cores, _stop = active_rows, cores, stop


def shared_threads() -> int:
    """A row's torch threads under ``share_idle_cores``: the cores over the rows being worked on now."""
    return max(1, _cores // max(1, active_rows()))


def sharing_cores() -> bool:
    """Whether this process is a reproduce worker whose rows share their cores (``share_idle_cores``)."""
    return _active_rows is not None


def active_rows() -> int:
    """How many rows reproduce's workers are running now (0 where rows do not share their cores)."""
    return 0 if _active_rows is None else _active_rows.value


def counted_row(row: Callable, *args):
    """``row(*args)``, counted among the active rows while it runs (where rows share their cores); not
    started once another row has failed (``RowNotStarted``), and a failure here stops the rows queued
    after it. (The pool hands rows to its workers before they are free, so cancelling them is not enough.)"""
    if _stop is not None and _stop.is_set():
        raise RowNotStarted("another row failed")
    if _active_rows is not None:
        with _active_rows.get_lock():
            _active_rows.value += 1
    try:
        return row(*args)
    except BaseException:
        if _stop is not None:
            _stop.set()
        raise
    finally:
        if _active_rows is not None:
            with _active_rows.get_lock():
                _active_rows.value -= 1


def run_rows(row, entries: list, jobs: int, runs: Path, started: float, status_every: float,
              clock: CommandClock, share_cores: int = 0) -> list:
    """Every table row's :func:`run_row` result, in order: in this process, or ``jobs`` at once in workers
    (whose bars are off: a :func:`status_line` every ``status_every`` seconds instead). ``share_cores``:
    the workers' rows share that many cores (:func:`shared_threads`; 0: their threads are fixed)."""
    if jobs == 1:
        results = []
        for entry in entries:
            results.append(row(*entry))
            clock.tick()
        return results
    ctx = mp.get_context("spawn")
    stop = ctx.Event()
    shared = (ctx.Value("i", 0), share_cores) if share_cores else ()
    pool = ProcessPoolExecutor(jobs, mp_context=ctx, initializer=start_worker, initargs=(stop, *shared))
    try:
        futures = [pool.submit(counted_row, row, *entry) for entry in entries]
        while True:
            finished, pending = wait(futures, timeout=status_every or None, return_when=FIRST_EXCEPTION)
            failed = [i for i, f in enumerate(futures) if f in finished and f.exception() is not None
                      and not isinstance(f.exception(), RowNotStarted)]
            if failed:  # said now: the rows still running may take hours before the error is raised
                stop.set()
                for f in pending:
                    f.cancel()
                entry = entries[failed[0]]
                print(f"row {entry[0] if entry else failed[0]!r} failed; no queued row starts, and the error is "
                      "raised once the running rows finish (Ctrl-C stops them; their checkpoints are kept):\n"
                      f"{futures[failed[0]].exception()}", file=sys.stderr, flush=True)
                wait(futures)
                raise futures[failed[0]].exception()
            if not pending:
                break
            print(status_line([label for label, *_ in entries], runs, started), flush=True)
            clock.tick()
        results = [f.result() for f in futures]
    except (KeyboardInterrupt, SystemExit):  # Ctrl-C, kill: stop the running rows, not wait hours for them
        # (a row that fails lets the running ones finish: only the queued ones are dropped)
        for process in list((getattr(pool, "_processes", None) or {}).values()):
            process.terminate()  # SIGTERM: each row unwinds (its collectors' workers shut down)
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    return results
