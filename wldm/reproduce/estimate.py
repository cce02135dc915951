"""``wldm reproduce TABLE --estimate``: a table's wall time at its full size, projected from short measured runs.

A full-protocol table can take longer than one wants to wait for a number (Meta-World's Table 1 is
four 30-epoch runs of 78,960 steps each). The estimate measures what the table would do, on this
machine, for a short while, and projects it:

- each row trains its own config (:func:`~wldm.reproduce.specs.row_config`, the profile's and precision's
  overrides included) on its own dataset for ``warmup`` optimizer steps, then ``steps`` more in the
  same process (kernels and allocator warm); the rate is the training loop's time over those steps
  (the checkpoints' ``train_seconds``), times the row's planned steps;
- the row's policy (untrained: its episodes run to the budget, as most of a trained policy's do)
  is evaluated with the table's protocol but ``eval_runs`` of its runs per video; the evaluation's
  env slots run their videos' runs one after another, so its time scales with the runs (setting up
  the envs is counted in every run: an upper bound);
- rows are measured ``jobs`` at a time in worker processes with the table's threads, so their rates
  include the contention of the other rows, and the table's wall time is the rows' times scheduled
  as ``wldm reproduce --jobs`` runs them: in order, each to the first free worker.

Not counted: collecting a missing dataset (the estimate needs its datasets on disk), validation on
the training combinations, and what ``share_idle_cores`` would gain on the last row.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import shutil
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf

from wldm.atomic import write_text_atomic
from wldm.reproduce.pool import start_worker
from wldm.reproduce.specs import (
    check_rows,
    profile_train_overrides,
    row_config,
    row_datasets,
    row_eval_protocol,
    run_name,
    table_bins,
    table_data_dir,
    table_dirs,
    table_entries,
    table_eval_protocol,
    table_seeds,
)

ESTIMATE_FILE = "estimate.md"  # in the table's directory


@dataclass
class RowEstimate:
    """One row's measured rates and projected time at its full size."""

    label: str
    steps: int  # the row's planned optimizer steps
    measured_steps: int  # steps timed after the warm-up
    step_seconds: float  # training-loop seconds per optimizer step, measured
    setup_seconds: float  # loading the dataset and building the run, measured
    eval_seconds: float  # projected, for the table's protocol
    eval_fraction: float  # the share of the protocol's episodes that were run for it
    threads: int

    @property
    def train_seconds(self) -> float:
        return self.steps * self.step_seconds

    @property
    def seconds(self) -> float:
        return self.setup_seconds + self.train_seconds + self.eval_seconds


def schedule(durations: list[float], jobs: int) -> float:
    """Wall time of tasks of ``durations`` run in order on ``jobs`` workers, each task to the first free
    worker (as ``wldm reproduce --jobs`` hands rows to its process pool)."""
    if jobs < 1:
        raise ValueError(f"jobs must be a positive number of workers, got {jobs}")
    free = [0.0] * jobs  # when each worker is free
    for d in durations:
        i = min(range(jobs), key=free.__getitem__)
        free[i] += d
    return max(free)


def measure_row(label: str, method: str, overrides: list[str], *, suite: str, data_dir: Path, scratch: Path,
                seed: int, extra_train: list[str], ev: dict, threads: int, steps: int, warmup: int,
                eval_runs: int, evaluations: int = 1) -> RowEstimate:
    """Train one row for ``warmup`` + ``steps`` steps in ``scratch`` and evaluate it on ``eval_runs`` runs per
    video; its :class:`RowEstimate` at the row's full size, with ``evaluations`` such evaluations (one per
    way of picking the bin)."""
    from wldm.data import load_dataset
    from wldm.eval import evaluate
    from wldm.checkpoint import load_checkpoint, parts_from_checkpoint
    from wldm.train import planned_steps, train

    torch.set_num_threads(threads)
    started = time.perf_counter()
    run_dir = scratch / run_name(label)
    cfg = row_config(suite, method, [f"dataset={data_dir}", f"seed={seed}", f"threads={threads}", *overrides],
                     extra_train)
    data = load_dataset(cfg.dataset, split=cfg.get("split"))
    total = planned_steps(cfg, data)
    if total < 2:
        raise ValueError(f"row {label!r} plans {total} step(s); the estimate needs at least 2")
    warmup = max(1, min(warmup, total - 1))
    measured = min(steps, total - warmup)
    OmegaConf.set_struct(cfg, False)
    cfg.out_dir, cfg.resume = str(run_dir), True
    cfg.log.progress, cfg.log.wandb, cfg.log.csv, cfg.log.tensorboard = False, False, False, False
    cfg.checkpoint_every = None
    ckpt = run_dir / "last.pt"
    cfg.max_steps = warmup
    train(cfg)
    warm_seconds = float(load_checkpoint(ckpt)["train_seconds"])
    setup = time.perf_counter() - started - warm_seconds  # the row's dataset, sampler and model, built once
    cfg.max_steps = warmup + measured
    train(cfg)
    state = load_checkpoint(ckpt)
    step_seconds = (float(state["train_seconds"]) - warm_seconds) / measured

    parts = parts_from_checkpoint(state, cfg.get("imports"))  # the run just trained here
    runs = int(ev["runs_per_video"])
    ran = max(1, min(int(eval_runs), runs))
    row_ev, fixed = row_eval_protocol(ev, data, parts, suite=suite, seed=seed, label=label)
    t = time.perf_counter()
    evaluate(parts.policy(), data, **fixed, **(row_ev | {"runs_per_video": ran, "progress": False}))
    eval_seconds = (time.perf_counter() - t) * runs / ran * evaluations
    return RowEstimate(label, total, measured, step_seconds, setup, eval_seconds, ran / runs, threads)


def estimate_lines(table: str, rows: list[RowEstimate], jobs: int, *, precision: str, suite: str, command: str,
                   machine: str, warmup: int) -> list[str]:
    """The estimate as Markdown: the table's projected wall time, then each row's parts."""
    wall = schedule([r.seconds for r in rows], jobs)
    fraction = {f"{r.eval_fraction:.2g}" for r in rows}
    lines = [
        f"Estimated wall time of `{table}` ({suite}, {precision}) with {jobs} job(s): **{wall / 3600:.1f} h** "
        f"({wall:.0f} s; the rows, {sum(r.seconds for r in rows) / 3600:.1f} h in all, in order on {jobs} worker(s)).",
        "",
        f"Measured by `{command}` on {machine}, {time.strftime('%Y-%m-%d')}: each row trained {warmup} warm-up "
        f"steps and then the timed ones, of its own config and data, {jobs} row(s) at a time; its evaluation "
        f"ran {' / '.join(sorted(fraction))} of the protocol's runs per video, scaled up. Not counted: collecting "
        f"missing data, validation, share_idle_cores.",
        "",
        "| row | threads | steps | timed steps | s/step | steps/s | training | setup | evaluation | row |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r.label} | {r.threads} | {r.steps} | {r.measured_steps} | {r.step_seconds:.3f} | "
                     f"{1 / r.step_seconds:.2f} | {_hours(r.train_seconds)} | {r.setup_seconds:.0f} s | "
                     f"{_hours(r.eval_seconds)} | {_hours(r.seconds)} |")
    return lines


def _hours(seconds: float) -> str:
    return f"{seconds / 3600:.2f} h" if seconds >= 3600 else f"{seconds:.0f} s"


def estimate(table: str, cfg: DictConfig, quick: bool = False, threads: int | None = None, jobs: int = 1,
             command: str = "") -> Path:
    """Measure and project ``table``'s wall time (module docstring); writes and returns its ``estimate.md``
    in the table's directory, beside the ``table.md`` the table itself would write."""
    from wldm.machine import machine

    if jobs < 1:
        raise ValueError(f"jobs must be a positive number of processes, got {jobs}")
    spec = cfg.get("estimate") or {}
    steps, warmup, eval_runs = (int(spec.get(k, d)) for k, d in (("steps", 50), ("warmup", 10), ("eval_runs", 1)))
    if steps < 1 or warmup < 1 or eval_runs < 1:
        raise ValueError(f"estimate needs steps >= 1, warmup >= 1 and eval_runs >= 1, got {dict(spec)}")
    out, _, precision = table_dirs(table, cfg, quick)
    entries = table_entries(cfg.tables[table])
    data_dir = table_data_dir(cfg)
    missing = [str(p) for p in row_datasets(cfg.tables[table], data_dir) if not (p / "meta.json").exists()]
    if missing:
        raise ValueError(f"the estimate of {table!r} needs its datasets on disk; missing: {missing} "
                         f"(collect them with `wldm collect`, or let `wldm reproduce {table}` do it)")
    extra = profile_train_overrides(cfg, quick, precision)
    check_rows(table, cfg.suite, entries, extra)
    ev = table_eval_protocol(cfg, quick)
    jobs = min(jobs, len(entries))
    threads = threads or max(1, (os.cpu_count() or 1) // jobs)
    Path(cfg.out_dir).mkdir(parents=True, exist_ok=True)
    scratch = Path(tempfile.mkdtemp(prefix=".estimate-", dir=cfg.out_dir))
    row = partial(measure_row, suite=cfg.suite, data_dir=data_dir, scratch=scratch, seed=int(cfg.seed),
                  extra_train=extra, ev=ev, threads=threads, steps=steps, warmup=warmup, eval_runs=eval_runs,
                  evaluations=len(table_bins(cfg)))
    try:
        if jobs == 1:
            rows = [row(*entry) for entry in entries]
        else:
            with ProcessPoolExecutor(jobs, mp_context=mp.get_context("spawn"), initializer=start_worker) as pool:
                rows = list(pool.map(row, *zip(*entries)))
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    rows = [r for r in rows for _ in table_seeds(cfg)]  # each seed trains the row again, at the rate measured
    lines = estimate_lines(table, rows, jobs, precision=precision, suite=cfg.suite, warmup=warmup,
                           command=command or f"wldm reproduce {table} --estimate --jobs {jobs}", machine=machine())
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / ESTIMATE_FILE, "\n".join(lines) + "\n")
    print("\n".join(lines))
    return out / ESTIMATE_FILE
