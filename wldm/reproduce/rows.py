"""One table row for one seed: trained (or resumed, or shared with an equal run) and evaluated once per way of picking the bin."""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import signal
import sys
import time
import traceback
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Callable

import torch
from omegaconf import DictConfig

from wldm.atomic import write_json_atomic
from wldm.data.storage import file_sha256
from wldm.eval.evaluate import EvalReport
from wldm.interrupt import SIGTERM_EXIT
from wldm.provenance import evaluation_provenance
from wldm.reproduce.pool import shared_threads, sharing_cores
from wldm.reproduce.specs import (
    BINS,
    episode_budget,
    equal_run,
    paired_dataset,
    row_config,
    row_eval_protocol,
    run_name,
)
from wldm.reproduce.status import set_phase
from wldm.reproduce.stored import StoredEvaluation, find_stored, load_stored


@dataclass
class RowResult:
    """What one table row (one seed) gave: its reports on the held-out combinations, one per way of
    picking the action bin (:data:`BINS`; the first is the table's headline), and how it got there."""

    reports: dict[str, EvalReport]  # bins -> held-out report
    seconds: float  # this command's time on the row
    trained: bool  # False: a finished run reused as it was
    run: str  # the run directory's name (another row's, for a shared run)
    checks: dict[str, EvalReport]  # bins -> report on the training combinations (validation); {} if not asked for
    train_seconds: float  # the run's training time over all its resumed parts
    eval_reused: bool = False  # every evaluation of this very checkpoint and protocol was read back, not rerun
    seed: int = 0
    stored: str = ""  # the stored evaluation it was read from (``stored_evals``), not trained: its held-out file

    @property
    def report(self) -> EvalReport:
        """The headline report (the table's first ``eval.bins``)."""
        return next(iter(self.reports.values()))

    @property
    def check(self) -> EvalReport | None:
        return next(iter(self.checks.values()), None)


EVALUATED_FILE = "evaluated.json"  # beside an eval's results.json: what was evaluated (checkpoint hash, protocol)


def _evaluated(eval_dir: Path, key: dict, *, but_label: bool = False) -> bool:
    """Whether ``eval_dir`` holds a report of ``key`` (``but_label``: under any row label)."""
    done = eval_dir / EVALUATED_FILE
    if not (done.exists() and (eval_dir / "results.json").exists()):
        return False
    saved = json.loads(done.read_text())
    if but_label:
        saved = saved | {"eval": saved.get("eval", {}) | {"label": key["eval"]["label"]}}
    return saved == key


def stored_evaluation(eval_dir: Path, key: dict, run, reuse: bool,
                      shared: Path | None = None) -> tuple[EvalReport, bool]:
    """``(report, reused)``: the report saved in ``eval_dir`` if it evaluated ``key`` (and ``reuse``), else
    ``run()``'s, saved there with ``key``. Episodes are fixed by their seeds, so a saved one is what a rerun gives.
    ``shared``: where the row's run (another row's, shared) keeps the same evaluation; the row label only names
    the report, so that one is reused too, under this row's label."""
    if reuse and _evaluated(eval_dir, key):
        return EvalReport.load(eval_dir), True
    if reuse and shared is not None and shared != eval_dir and _evaluated(shared, key, but_label=True):
        report, reused = EvalReport.load(shared).relabel(key["eval"]["label"]), True
    else:
        report, reused = run(), False
    report.save(eval_dir)
    write_json_atomic(eval_dir / EVALUATED_FILE, key)
    return report, reused


def stored_row(stored: list[StoredEvaluation], cfg: DictConfig, data, ev: dict, *, label: str, suite: str,
               seed: int, bins: tuple[str, ...], validation: dict | None) -> RowResult | None:
    """The row's result read from the ``stored`` evaluations (:func:`~wldm.reproduce.stored.load_stored`) if
    every one it asks for (each bin, held out and, with ``validation``, on the training combinations) is
    there, else ``None`` (it trains)."""
    held = ev | {"max_episode_steps": episode_budget(ev, data), "suite": suite, "seed": seed}
    named = {"test": list(data.test.combos), "train": list(data.train.combos)}
    reports, checks, heldout_file = {}, {}, ""
    for mode in bins:
        found = find_stored(stored, cfg, data.hash, seed, held | {"bins": mode}, named)
        if found is None:
            return None
        reports[mode] = found.report(label)
        heldout_file = heldout_file or str(found.path)
        if validation:
            val = held | validation | {"combos": list(data.train.combos), "bins": mode}
            check = find_stored(stored, cfg, data.hash, seed, val, named)
            if check is None:
                return None
            checks[mode] = check.report(label)
    return RowResult(reports, 0.0, False, f"stored {heldout_file}", checks, 0.0, True, seed, stored=heldout_file)


def row_run_config(suite: str, method: str, overrides: list[str], *, data_dir: Path, out: Path, seed: int,
                   extra_train: list[str], threads: int | Callable[[], int] | None = None,
                   paired_data: bool = False) -> DictConfig:
    """The training config of one table row and seed, run in ``out`` on the table's data ``data_dir`` (unless
    the row names its own); a fixed number of ``threads`` is part of it, a function asked as it goes is not.
    ``paired_data``: the seed's own collection of that data (:func:`paired_dataset`)."""
    fixed = [f"threads={threads}"] if isinstance(threads, int) else []
    cfg = row_config(suite, method, [f"dataset={data_dir}", f"out_dir={out}", f"seed={seed}", "resume=true",
                                     *overrides, *fixed], extra_train)
    if paired_data:
        cfg.dataset = str(paired_dataset(cfg.dataset, seed))
    return cfg


def run_row(label: str, method: str, overrides: list[str], seed: int, **kwargs) -> RowResult:
    """Train (or resume) one table row and evaluate it.

    The run directory is the row's label (:func:`run_name`), or a finished run of the same
    training config under another label (:func:`equal_run`). Runs in a worker with
    ``jobs > 1``, where an error comes back as a ``RuntimeError`` with the worker's
    traceback (some errors do not pickle)."""
    sharing = {"threads": shared_threads} if sharing_cores() else {}
    try:
        return _run_row(label, method, overrides, seed=seed, **(kwargs | sharing))
    except Exception:
        if mp.parent_process() is None:  # in this process: the original error
            raise
        raise RuntimeError(f"table row {label!r} failed:\n{traceback.format_exc()}") from None
    except (KeyboardInterrupt, SystemExit) as stop:  # Ctrl-C or kill, after the row has unwound
        if mp.parent_process() is None:
            raise
        # a pool worker would report this as the row's error and take the next queued row: end the process
        # instead (the pool then stops every worker, and the command ends)
        if isinstance(stop, KeyboardInterrupt):
            code = 128 + int(signal.SIGINT)
        else:
            code = stop.code if isinstance(stop.code, int) else SIGTERM_EXIT
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


def train_row(runs: Path, run_dir: Path, run_cfg: DictConfig, data_hash: str, config: Callable[[Path], DictConfig],
              threads) -> tuple[Path, DictConfig, bool]:
    """Train (or resume, or reuse) a row's run: ``(run directory, its config, whether it trained now)``. A row
    whose training equals another row's run (:func:`equal_run`) shares that run."""
    from wldm.train import train

    if not (run_dir / "last.pt").exists() and runs.is_dir():
        same = equal_run(runs, run_cfg, data_hash)
        if same is not None:  # the same training under another row's name: share it
            run_dir, run_cfg = same, config(same)
    ckpt = run_dir / "last.pt"
    written_before = ckpt.stat().st_mtime_ns if ckpt.exists() else None
    train(run_cfg, threads=threads if callable(threads) else None)
    return run_dir, run_cfg, ckpt.stat().st_mtime_ns != written_before  # False: a finished run reused as it was


def evaluate_row(parts, state: dict, data, run_dir: Path, own_dir: Path, ev: dict, fixed: dict, *, seed: int,
                 bins: tuple[str, ...], validation: dict | None, reuse_evals: bool) -> tuple[dict, dict, list[bool]]:
    """A row's evaluations, one per way of picking the bin (and on the training combinations with
    ``validation``), each read back where the same checkpoint was evaluated under the same protocol:
    ``(reports by bin, training-combination reports by bin, whether each was read back)``."""
    from wldm.eval import evaluate

    ckpt = run_dir / "last.pt"
    what = {"checkpoint_sha256": file_sha256(ckpt), "dataset_hash": data.hash}  # (a shared run: the same file)
    reports, checks, reused = {}, {}, []
    for mode in bins:
        policy = partial(parts.policy, sample=BINS[mode], seed=seed)
        key = fixed | ev | {"bins": mode}

        def evaluated(protocol: dict) -> EvalReport:  # (called at once: the loop's policy and mode)
            report = evaluate(policy(), data, **fixed, **protocol)
            report.provenance = evaluation_provenance(
                checkpoint=ckpt, checkpoint_sha256=what["checkpoint_sha256"], dataset=data.path,
                dataset_hash=data.hash, trained_dataset_hash=state["dataset_hash"], train_config=state["config"],
                seed=seed, protocol=fixed | protocol | {"bins": mode})
            return report

        reports[mode], again = stored_evaluation(  # a shared run's directory keeps its own row's evals
            own_dir / f"eval-{mode}", what | {"eval": key}, lambda: evaluated(ev), reuse_evals,
            run_dir / f"eval-{mode}")
        reused.append(again)
        if validation:  # the same policy on the dataset's training combinations
            set_phase(own_dir, "validating")
            val = ev | validation | {"combos": list(data.train.combos)}
            checks[mode], _ = stored_evaluation(own_dir / f"eval-train-{mode}", what | {"eval": key | val},
                                          lambda: evaluated(val), reuse_evals, run_dir / f"eval-train-{mode}")
            set_phase(own_dir, "evaluating")
    return reports, checks, reused


def _run_row(label: str, method: str, overrides: list[str], *, suite: str, data_dir: Path, runs: Path,
             seed: int, extra_train: list[str], ev: dict, threads: int | Callable[[], int] | None = None,
             validation: dict | None = None, reuse_evals: bool = True,
             bins: tuple[str, ...] = ("argmax",), stored_evals: tuple[str, ...] = (),
             paired_data: bool = False) -> RowResult:
    """One row, trained (or resumed) with ``seed`` and evaluated in this process, once per way of picking the
    bin in ``bins``; ``threads``: torch threads, or a function asked for them as the row goes
    (:func:`shared_threads`); ``reuse_evals``: read back an evaluation of the same checkpoint under the
    same protocol instead of rerunning it; ``stored_evals``: folders of evaluations whose runs may be gone
    (:mod:`wldm.reproduce.stored`): a row whose every evaluation is there is read back, not trained."""
    from wldm.checkpoint import load_checkpoint, parts_from_checkpoint
    from wldm.data import load_dataset

    t = time.perf_counter()
    run_dir = own_dir = runs / run_name(label)
    set_phase(own_dir, "starting")

    def config(out: Path) -> DictConfig:
        return row_run_config(suite, method, overrides, data_dir=data_dir, out=out, seed=seed,
                              extra_train=extra_train, threads=threads, paired_data=paired_data)

    run_cfg = config(run_dir)
    data = load_dataset(run_cfg.dataset, split=run_cfg.get("split"))  # the row's own data or split, if it has one
    if stored_evals and reuse_evals:
        found = stored_row(load_stored(list(stored_evals)), run_cfg, data, ev, label=label, suite=suite, seed=seed,
                           bins=bins, validation=validation)
        if found is not None:
            set_phase(own_dir, "done")
            return found
    run_dir, run_cfg, trained = train_row(runs, run_dir, run_cfg, data.hash, config, threads)
    state = load_checkpoint(run_dir / "last.pt")
    parts = parts_from_checkpoint(state, run_cfg.get("imports"))  # the run this process trained
    if threads:
        torch.set_num_threads(threads() if callable(threads) else int(threads))
    set_phase(own_dir, "evaluating")
    ev, fixed = row_eval_protocol(ev, data, parts, suite=suite, seed=seed, label=label)
    reports, checks, reused = evaluate_row(parts, state, data, run_dir, own_dir, ev, fixed, seed=seed, bins=bins,
                                           validation=validation, reuse_evals=reuse_evals)
    set_phase(own_dir, "done")
    return RowResult(reports, time.perf_counter() - t, trained, run_dir.name, checks,
                     float(state.get("train_seconds", 0.0)), all(reused), seed)
