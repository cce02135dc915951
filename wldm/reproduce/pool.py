"""Rows run at once in worker processes, which may share their cores as rows finish (``share_idle_cores``)."""

from __future__ import annotations

import multiprocessing as mp
from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Callable

from wldm.interrupt import unwind_on_sigterm
from wldm.reproduce.status import CommandClock, status_line

_active_rows = None  # in a reproduce worker with share_idle_cores: how many rows the workers hold now (shared int)


_cores = 1  # ... and the cores they share


def start_worker(active_rows=None, cores: int = 1) -> None:
    """Initializer of reproduce's worker processes: SIGTERM unwinds; with ``active_rows`` (a
    ``multiprocessing.Value``), rows share ``cores`` (:func:`shared_threads`)."""
    global _active_rows, _cores
    unwind_on_sigterm()
    _active_rows, _cores = active_rows, cores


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
    """``row(*args)``, counted among the active rows while it runs (where rows share their cores)."""
    if _active_rows is None:
        return row(*args)
    with _active_rows.get_lock():
        _active_rows.value += 1
    try:
        return row(*args)
    finally:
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
    shared = (ctx.Value("i", 0), share_cores) if share_cores else ()
    pool = ProcessPoolExecutor(jobs, mp_context=ctx, initializer=start_worker, initargs=shared)
    try:
        futures = [pool.submit(counted_row, row, *entry) for entry in entries]
        while True:
            finished, pending = wait(futures, timeout=status_every or None, return_when=FIRST_EXCEPTION)
            if not pending or any(f.exception() is not None for f in finished):
                break
            print(status_line([label for label, *_ in entries], runs, started), flush=True)
            clock.tick()
        for f in pending:
            f.cancel()  # a row failed: the rows not started yet are not run
        results = [f.result() for f in futures]
    except (KeyboardInterrupt, SystemExit):  # Ctrl-C, kill: stop the running rows, not wait hours for them
        # (a row that fails lets the running ones finish, as before: only the queued ones are dropped)
        for process in list((getattr(pool, "_processes", None) or {}).values()):
            process.terminate()  # SIGTERM: each row unwinds (its collectors' workers shut down)
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    return results
