"""``wldm reproduce tableN``: collect if needed, train each method, evaluate, write the table."""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import re
import signal
import sys
import time
import traceback
from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Callable

import torch

from omegaconf import DictConfig, OmegaConf

from wldm.config import load_config
from wldm.data.storage import file_sha256, write_json_atomic
from wldm.eval.evaluate import EvalReport
from wldm.envs.tasks import get_suite
from wldm.interrupt import SIGTERM_EXIT, unwind_on_sigterm
from wldm.provenance import code_stamp, evaluation_provenance

EXPERIMENTS = {"metaworld": "mw", "kitchen": "kitchen"}  # suite -> configs/experiment/<dir> (and data/<dir>)


def _entries(spec) -> list[tuple[str, str, list[str]]]:
    """``(label, method, overrides)`` for each row of a table spec (a row's ``data`` becomes ``dataset=``)."""
    rows = []
    for item in spec:
        if isinstance(item, str):
            rows.append((item, item, []))
        else:
            data = [f"dataset={item['data']['path']}"] if item.get("data") else []
            rows.append((str(item["label"]), str(item["method"]), data + [str(o) for o in item.get("overrides", [])]))
    return rows


def row_datasets(spec, default: Path) -> dict[Path, dict]:
    """The datasets a table's rows train on, each with its collection settings beyond the paper's defaults
    (``{}`` for the default dataset; a row's ``data: {path: ..., demos_per_combo: 40}`` for its own)."""
    out: dict[Path, dict] = {}
    for item in spec:
        data = None if isinstance(item, str) else item.get("data")
        if not data:
            out.setdefault(default, {})
            continue
        settings = {k: v for k, v in OmegaConf.to_container(data).items() if k != "path"}
        path = Path(str(data["path"]))
        if out.setdefault(path, settings) != settings:
            raise ValueError(f"rows collect {path} with different settings: {out[path]} and {settings}")
    return out


def per_combo_lines(reports) -> list[str]:
    """The rows' ordered counts per held-out combination (Table 1 layout), one table per distinct
    set of combinations (rows on another split, e.g. Table 3's, are held out on others)."""
    groups: dict[tuple[str, ...], list] = {}
    for report in reports:
        groups.setdefault(tuple(report.combos), []).append(report)
    lines: list[str] = []
    for group in groups.values():
        lines += ([""] if lines else []) + group[0].markdown().splitlines()[:2]
        lines += [r.markdown().splitlines()[2] for r in group]
    return lines


def grid_lines(spec, reports) -> list[str]:
    """The ordered-count Avg +- std of each row in a grid, as the paper's Table 8 (alpha1 rows x
    alpha2 columns), for table specs whose every row names its ``grid: {row, col}`` cell; else ``[]``."""
    cells = [None if isinstance(item, str) else item.get("grid") for item in spec]
    if not cells or any(c is None for c in cells):
        return []
    rows = list(dict.fromkeys(str(c["row"]) for c in cells))
    cols = list(dict.fromkeys(str(c["col"]) for c in cells))
    value = {}
    for c, report in zip(cells, reports):
        s = report.summary()
        value[str(c["row"]), str(c["col"])] = f"{s['ordered_mean']:.2f} ± {s['ordered_std']:.2f}"
    lines = ["Ordered success count (Avg ± std over the held-out combinations):", "",
             "| | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
    lines += [f"| {r} | " + " | ".join(value.get((r, c), "") for c in cols) + " |" for r in rows]
    return lines


def validation_lines(results, validation: dict) -> list[str]:
    """Each row's Avg on the training combinations (``validation``: its protocol), for model selection."""
    lines = [f"Training combinations (test-free model selection; {validation['videos_per_combo']} videos x "
             f"{validation['runs_per_video']} runs per combination):", "",
             "| row | ordered Avg | set Avg |", "|---|---|---|"]
    for r in results:
        s = r.check.summary()
        lines.append(f"| {r.report.label} | {s['ordered_mean']:.2f} ± {s['ordered_std']:.2f} | "
                     f"{s['set_mean']:.2f} ± {s['set_std']:.2f} |")
    return lines


SCHEDULE_EPOCH_FIELDS = {"delayed": "start", "linear": "epochs"}


def scale_schedules(cfg: DictConfig, factor: float) -> None:
    """Stretch the epoch fields of ``cfg.method``'s alpha schedules by ``factor`` (in place).

    ``--quick`` trains for fewer epochs than the paper; Meta-World's alpha1 (0 for 10
    of 30 epochs, then 1e-3) would otherwise never switch on in a 3-epoch run."""
    for name in ("alpha1", "alpha2"):
        spec = cfg.method.get(name)
        if isinstance(spec, DictConfig) and spec.get("kind") in SCHEDULE_EPOCH_FIELDS:
            field = SCHEDULE_EPOCH_FIELDS[spec.kind]
            spec[field] = float(spec[field]) * factor


def row_config(suite: str, method: str, overrides: list[str], extra_train: list[str]) -> DictConfig:
    """The training config of one table row, ``extra_train`` (the profile's overrides: quick epochs, precision)
    last; where they change the epochs, the alpha schedules keep their share of them."""
    base = [f"experiment={EXPERIMENTS[suite]}/{method}", *overrides]
    cfg = load_config("train", base + extra_train)
    paper_epochs = int(load_config("train", base).epochs)
    if int(cfg.epochs) != paper_epochs:
        scale_schedules(cfg, int(cfg.epochs) / paper_epochs)
    return cfg


def schedules_never_on(cfg: DictConfig) -> list[str]:
    """The alpha schedules of ``cfg.method`` that are delayed past the run's last epoch (never switched on)."""
    from wldm.objectives.schedules import Delayed, as_schedule

    out = []
    for name in ("alpha1", "alpha2"):
        spec = cfg.method.get(name)
        if spec is None:  # a method without this term
            continue
        schedule = as_schedule(OmegaConf.to_container(spec) if isinstance(spec, DictConfig) else spec)
        if isinstance(schedule, Delayed) and schedule.value != 0 and schedule.start >= int(cfg.epochs):
            out.append(f"{name} (delayed, on from epoch {float(schedule.start):g})")
    return out


def check_rows(table: str, suite: str, entries: list[tuple[str, str, list[str]]], extra_train: list[str]) -> None:
    """Every row's training config composes (known method, valid overrides) and switches its alphas on
    within its epochs; raises ``ValueError`` naming the row, before anything is collected or trained."""
    from wldm.config import CONFIG_DIR

    methods = sorted(p.stem for p in (CONFIG_DIR / "experiment" / EXPERIMENTS[suite]).glob("*.yaml"))
    for label, method, overrides in entries:
        if method not in methods:
            raise ValueError(f"table {table!r}, row {label!r}: unknown method {method!r} for suite {suite!r}; "
                             f"expected one of {methods}")
        try:
            cfg = row_config(suite, method, overrides, extra_train)
        except Exception as e:
            raise ValueError(f"table {table!r}, row {label!r} (method {method!r}): {e}") from None
        if cfg.get("split"):
            try:
                get_suite(suite).split_test_combos(str(cfg.split))
            except ValueError as e:
                raise ValueError(f"table {table!r}, row {label!r}: {e}") from None
        never = schedules_never_on(cfg)
        if never:
            raise ValueError(
                f"table {table!r}, row {label!r}: {', '.join(never)} never switches on in a {int(cfg.epochs)}-epoch "
                f"{suite} run; expected a start before the last epoch (the alpha grid of table8 is the paper's "
                f"Meta-World one, 30 epochs)")


def run_name(label: str) -> str:
    """A row's run directory name: its label with anything but letters, digits and ``._+-`` as ``_``
    (``"wldm a1=1e-3 a2=10"`` -> ``"wldm_a1_1e-3_a2_10"``; ``=`` would break the override)."""
    return re.sub(r"[^\w.+-]", "_", label)


LENGTH_KEYS = ("epochs", "max_steps")  # how long a run trains: resumable, but a row of another length trains another run


def equal_run(runs: Path, cfg: DictConfig, dataset_hash: str) -> Path | None:
    """A run directory in ``runs`` whose checkpoint trained what ``cfg`` trains, on the same data and for as
    long (another table's row under another label, e.g. table8's default-alpha row and table1's ``wldm``),
    if any. (A run that differs only in its length could be resumed, but then the row would
    train on in another row's directory.)"""
    from wldm.train import config_differences, load_checkpoint

    length = {k: cfg.get(k) for k in LENGTH_KEYS}
    for ckpt in sorted(runs.glob("*/last.pt")):
        state = load_checkpoint(ckpt)
        if state["dataset_hash"] != dataset_hash or {k: state["config"].get(k) for k in LENGTH_KEYS} != length:
            continue
        if not config_differences(state["config"], cfg):
            return ckpt.parent
    return None


def read_progress(run_dir: Path, since: float | None = None) -> dict:
    """A run's ``progress.json`` (see :func:`wldm.train.train`), or ``{}`` if it is missing or older than ``since``."""
    from wldm.train import PROGRESS_FILE

    path = run_dir / PROGRESS_FILE
    if not path.exists() or (since is not None and path.stat().st_mtime < since):
        return {}
    return json.loads(path.read_text())


def set_phase(run_dir: Path, phase: str) -> None:
    """Record a table row's phase in its ``progress.json`` (keeping the training's step counts)."""
    from wldm.train import PROGRESS_FILE

    state = read_progress(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    write_json_atomic(run_dir / PROGRESS_FILE, state | {"phase": phase})


def duration_text(seconds: float) -> str:
    """``"42 s"``, ``"44 min"`` or ``"9.6 h"``."""
    if seconds < 90:
        return f"{seconds:.0f} s"
    return f"{seconds / 60:.0f} min" if seconds < 5400 else f"{seconds / 3600:.1f} h"


def status_line(labels: list[str], runs: Path, since: float | None, ages: bool = False) -> str:
    """``[hh:mm:ss] wldm: step 5940/23000 (6.5/s, 44 min left) | vbet: evaluating | ...``: each row's phase,
    from the ``progress.json`` of its run directory (``queued`` if it has none, or one older than ``since``);
    the time left is the row's training at its last rate. ``ages``: also how long ago each was written."""
    from wldm.train import PROGRESS_FILE

    parts = []
    for label in labels:
        state = read_progress(runs / run_name(label), since)
        phase = state.get("phase", "queued")
        if phase == "train":
            rate = float(state["steps_per_s"])
            left = f", {duration_text((state['steps'] - state['step']) / rate)} left" if rate > 0 else ""
            threads = f", {state['threads']} threads" if state.get("threads", 1) > 1 else ""
            phase = f"step {state['step']}/{state['steps']} ({rate:.1f}/s{threads}{left})"
        if ages and state:
            age = time.time() - (runs / run_name(label) / PROGRESS_FILE).stat().st_mtime
            phase += f" [{duration_text(max(age, 0.0))} ago]"
        parts.append(f"{label}: {phase}")
    return time.strftime("[%H:%M:%S] ") + " | ".join(parts)


COMMANDS_FILE = "commands.json"  # in a table's directory: the wall time of every command that worked on it


def read_commands(table_dir: Path) -> list[dict]:
    """The commands recorded in a table's ``commands.json`` (``[]`` if it has none)."""
    path = table_dir / COMMANDS_FILE
    return json.loads(path.read_text())["commands"] if path.exists() else []


class CommandClock:
    """The wall time of every ``reproduce`` command that worked on one table, in its ``commands.json``.

    Each command appends its entry (``started``, ``seconds``, ``finished``) and rewrites it
    as it goes (:meth:`tick`, atomic), so a table resumed over several commands adds up
    its wall time, and a killed command keeps all but its last few minutes. A command
    after one that finished the table starts the list anew (a new reproduction).
    """

    def __init__(self, table_dir: Path) -> None:
        self.path = table_dir / COMMANDS_FILE
        self.t0 = time.perf_counter()
        past = read_commands(table_dir)
        if past and past[-1]["finished"]:
            past = []
        self.commands = past + [{"started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "seconds": 0.0,
                                 "finished": False}]
        self.tick()

    @property
    def seconds(self) -> float:
        """This command's wall time so far."""
        return time.perf_counter() - self.t0

    @property
    def total(self) -> float:
        """The wall time of all recorded commands, this one included."""
        return sum(c["seconds"] for c in self.commands[:-1]) + self.seconds

    def tick(self, finished: bool = False) -> None:
        self.commands[-1].update(seconds=round(self.seconds, 1), finished=finished)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        write_json_atomic(self.path, {"commands": self.commands})


def run_row(label: str, method: str, overrides: list[str], seed: int, **kwargs) -> RowResult:
    """Train (or resume) one table row and evaluate it.

    The run directory is the row's label (:func:`run_name`), or a finished run of the same
    training config under another label (:func:`equal_run`). Runs in a worker with
    ``jobs > 1``, where an error comes back as a ``RuntimeError`` with the worker's
    traceback (some errors do not pickle)."""
    sharing = {"threads": shared_threads} if _active_rows is not None else {}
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

    @property
    def report(self) -> EvalReport:
        """The headline report (the table's first ``eval.bins``)."""
        return next(iter(self.reports.values()))

    @property
    def check(self) -> EvalReport | None:
        return next(iter(self.checks.values()), None)


BINS = {"sampled": True, "argmax": False}  # eval.bins -> the policy's ``sample``


EVALUATED_FILE = "evaluated.json"  # beside an eval's results.json: what was evaluated (checkpoint hash, protocol)


def _evaluation(eval_dir: Path, key: dict, run, reuse: bool) -> tuple[EvalReport, bool]:
    """``(report, reused)``: the report saved in ``eval_dir`` if it evaluated ``key`` (and ``reuse``), else
    ``run()``'s, saved there with ``key``. Episodes are fixed by their seeds, so a saved one is what a rerun gives."""
    done = eval_dir / EVALUATED_FILE
    if reuse and done.exists() and (eval_dir / "results.json").exists() and json.loads(done.read_text()) == key:
        return EvalReport.load(eval_dir), True
    report = run()
    report.save(eval_dir)
    write_json_atomic(done, key)
    return report, False


_active_rows = None  # in a reproduce worker with share_idle_cores: how many rows the workers hold now (shared int)
_cores = 1  # ... and the cores they share


def _start_worker(active_rows=None, cores: int = 1) -> None:
    """Initializer of reproduce's worker processes: SIGTERM unwinds; with ``active_rows`` (a
    ``multiprocessing.Value``), rows share ``cores`` (:func:`shared_threads`)."""
    global _active_rows, _cores
    unwind_on_sigterm()
    _active_rows, _cores = active_rows, cores


def shared_threads() -> int:
    """A row's torch threads under ``share_idle_cores``: the cores over the rows being worked on now."""
    return max(1, _cores // max(1, active_rows()))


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


def _run_row(label: str, method: str, overrides: list[str], *, suite: str, data_dir: Path, runs: Path,
             seed: int, extra_train: list[str], ev: dict, threads: int | Callable[[], int] | None = None,
             validation: dict | None = None, reuse_evals: bool = True,
             bins: tuple[str, ...] = ("argmax",)) -> RowResult:
    """One row, trained (or resumed) with ``seed`` and evaluated in this process, once per way of picking the
    bin in ``bins``; ``threads``: torch threads, or a function asked for them as the row goes
    (:func:`shared_threads`); ``reuse_evals``: read back an evaluation of the same checkpoint under the
    same protocol instead of rerunning it."""
    from wldm.data import load_dataset
    from wldm.eval import evaluate
    from wldm.train import load_checkpoint, parts_from_checkpoint, train

    t = time.perf_counter()
    run_dir = own_dir = runs / run_name(label)
    set_phase(own_dir, "starting")

    def config(out: Path) -> DictConfig:
        fixed = [f"threads={threads}"] if isinstance(threads, int) else []
        return row_config(suite, method, [f"dataset={data_dir}", f"out_dir={out}", f"seed={seed}", "resume=true",
                                          *overrides, *fixed], extra_train)

    run_cfg = config(run_dir)
    data = load_dataset(run_cfg.dataset, split=run_cfg.get("split"))  # the row's own data or split, if it has one
    if not (run_dir / "last.pt").exists() and runs.is_dir():
        same = equal_run(runs, run_cfg, data.hash)
        if same is not None:  # the same training under another row's name: share it
            run_dir, run_cfg = same, config(same)
    ckpt = run_dir / "last.pt"
    written_before = ckpt.stat().st_mtime_ns if ckpt.exists() else None
    train(run_cfg, threads=threads if callable(threads) else None)
    trained = ckpt.stat().st_mtime_ns != written_before  # False: a finished run reused as it was (not rewritten)
    state = load_checkpoint(ckpt)
    parts = parts_from_checkpoint(state)
    if threads:
        torch.set_num_threads(threads() if callable(threads) else int(threads))
    set_phase(own_dir, "evaluating")
    ev, fixed = row_eval_protocol(ev, data, parts, suite=suite, seed=seed, label=label)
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

        reports[mode], again = _evaluation(  # a shared run's directory keeps its own row's evals
            own_dir / f"eval-{mode}", what | {"eval": key}, lambda: evaluated(ev), reuse_evals)
        reused.append(again)
        if validation:  # the same policy on the dataset's training combinations
            set_phase(own_dir, "validating")
            val = ev | validation | {"combos": list(data.train.combos)}
            checks[mode], _ = _evaluation(own_dir / f"eval-train-{mode}", what | {"eval": key | val},
                                          lambda: evaluated(val), reuse_evals)
            set_phase(own_dir, "evaluating")
    set_phase(own_dir, "done")
    return RowResult(reports, time.perf_counter() - t, trained, run_dir.name, checks,
                     float(state.get("train_seconds", 0.0)), all(reused), seed)


def _run_rows(row, entries: list, jobs: int, runs: Path, started: float, status_every: float,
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
    pool = ProcessPoolExecutor(jobs, mp_context=ctx, initializer=_start_worker, initargs=shared)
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


def _table_dirs(table: str, cfg: DictConfig, quick: bool) -> tuple[Path, Path, str]:
    """``(table directory, runs directory, precision)`` of ``table`` under ``cfg``, after checking the three."""
    from wldm.train import PRECISIONS

    if table not in cfg.tables:
        raise ValueError(f"unknown table {table!r}; available: {sorted(cfg.tables)}")
    if cfg.suite not in EXPERIMENTS:
        raise ValueError(f"unknown suite {cfg.suite!r}; expected one of {sorted(EXPERIMENTS)}")
    precision = str(cfg.get("precision", "fp32"))
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {sorted(PRECISIONS)}, got {precision!r}")
    tag = ("-quick" if quick else "") + ("" if precision == "fp32" else f"-{precision}")
    out = Path(cfg.out_dir) / f"{table}-{EXPERIMENTS[cfg.suite]}{tag}"  # e.g. table1-mw-quick, table1-kitchen
    # runs are shared by the tables of one suite and profile (table2 reuses table1's wldm);
    # resuming refuses a run directory that was trained with another config
    runs = Path(cfg.out_dir) / "runs" / (EXPERIMENTS[cfg.suite] + tag)
    return out, runs, precision


def table_eval_protocol(cfg: DictConfig, quick: bool) -> dict:
    """The evaluation settings of a table's rows: ``cfg.eval``, with the quick profile's on top (how the
    bin is picked is :func:`table_bins`'s)."""
    ev = OmegaConf.to_container(cfg.eval) | (OmegaConf.to_container(cfg.quick.eval) if quick else {})
    ev.pop("bins", None)
    if not isinstance(ev.get("combos", "test"), str):
        ev["combos"] = list(ev["combos"])
    return ev


def row_eval_protocol(ev: dict, data, parts, *, suite: str, seed: int, label: str) -> tuple[dict, dict]:
    """``(settings, fixed)`` of one row's :func:`~wldm.eval.evaluate` call: the table's ``ev`` with the row's
    budget (default: its dataset's collection budget) and the videos it trained on (state or pixels), and
    what the row fixes besides (suite, video length, seed, label)."""
    ev = ev | {"max_episode_steps": int(ev.get("max_episode_steps") or data.meta["config"]["max_episode_steps"]),
               "frames": parts.config.frames}
    return ev, {"suite": suite, "video_frames": parts.config.video_frames, "seed": seed, "label": label}


def table_bins(cfg: DictConfig) -> tuple[str, ...]:
    """How a table's rows pick their action bin when evaluated (``cfg.eval.bins``), each evaluated in turn;
    the first is the table's headline."""
    bins = cfg.eval.get("bins", ["argmax"])
    bins = (bins,) if isinstance(bins, str) else tuple(str(b) for b in bins)
    if not bins or len(set(bins)) != len(bins) or any(b not in BINS for b in bins):
        raise ValueError(f"eval.bins must list distinct ways of picking the bin from {sorted(BINS)}, got {list(bins)}")
    return bins


def table_seeds(cfg: DictConfig) -> tuple[int, ...]:
    """The training seeds of every row: ``cfg.seeds`` (a list), or ``[cfg.seed]``."""
    seeds = cfg.get("seeds")
    seeds = [cfg.seed] if seeds is None else list(seeds)
    if not seeds or len(set(seeds)) != len(seeds) or not all(isinstance(x, int) and not isinstance(x, bool)
                                                             for x in seeds):
        raise ValueError(f"seeds must be a list of distinct integers, got {seeds!r}")
    return tuple(int(x) for x in seeds)


def seed_label(label: str, seed: int) -> str:
    """The label of a row's run with ``seed``: the row's own for seed 0 (so one-seed tables keep their runs),
    else ``"<label> seed<N>"``."""
    return label if seed == 0 else f"{label} seed{seed}"


def profile_name(quick: bool, precision: str) -> str:
    """``quick`` | ``full``, with the precision when it is not fp32 (``full-bf16``)."""
    return ("quick" if quick else "full") + ("" if precision == "fp32" else f"-{precision}")


def _spread(values: list[float]) -> str:
    """``"1.23 ± 0.45"``: mean ± std over seeds (population std, as over combinations; one seed: ± 0.00)."""
    import numpy as np

    return f"{np.mean(values):.2f} ± {np.std(values):.2f}"


def seed_lines(by_row: dict[str, list[RowResult]], bins: tuple[str, ...]) -> list[str]:
    """Each row's Avg over combinations, as mean ± std over its seeds and per seed, for each way of picking
    the bin: held out (ordered, set), and on the training combinations where they were evaluated."""
    lines = ["Over training seeds (each value: the Avg over combinations; mean ± std over seeds, then per seed):",
             "", "| row | bins | seeds | held-out ordered | per seed | held-out set | training ordered | per seed |",
             "|---|---|---|---|---|---|---|---|"]
    for label, results in by_row.items():
        for mode in bins:
            held = [r.reports[mode].summary() for r in results]
            train = [r.checks[mode].summary() for r in results if mode in r.checks]
            cells = [label, mode, ", ".join(str(r.seed) for r in results),
                     _spread([h["ordered_mean"] for h in held]), " / ".join(f"{h['ordered_mean']:.2f}" for h in held),
                     _spread([h["set_mean"] for h in held]),
                     _spread([c["ordered_mean"] for c in train]) if train else "",
                     " / ".join(f"{c['ordered_mean']:.2f}" for c in train)]
            lines.append("| " + " | ".join(cells) + " |")
    return lines


def table_results(table: str, suite: str, profile: str, by_row: dict[str, list[RowResult]], bins: tuple[str, ...],
                  protocol: dict) -> dict:
    """A table's results as the design's JSON: for each row its ``seeds`` and, per seed, the Avg over
    combinations held out and on the training ones (ordered, set) with the headline bins, and the same
    under ``by_bins`` for every way of picking the bin that was evaluated."""
    def values(results: list[RowResult], mode: str) -> dict:
        out = {"heldout_ordered": [r.reports[mode].summary()["ordered_mean"] for r in results],
               "heldout_set": [r.reports[mode].summary()["set_mean"] for r in results],
               "train_ordered": [], "train_set": []}
        if all(mode in r.checks for r in results):
            out["train_ordered"] = [r.checks[mode].summary()["ordered_mean"] for r in results]
            out["train_set"] = [r.checks[mode].summary()["set_mean"] for r in results]
        return out

    rows = {label: {"seeds": [r.seed for r in results], **values(results, bins[0]), "bins": bins[0],
                    "by_bins": {mode: values(results, mode) for mode in bins},
                    "runs": [r.run for r in results]}
            for label, results in by_row.items()}
    stamp = code_stamp()
    return {"table": table, "suite": suite, "profile": profile, "commit": stamp["commit"], "machine": stamp["machine"],
            "date": time.strftime("%Y-%m-%d"), "version": stamp["version"], "protocol": protocol, "rows": rows}


def profile_train_overrides(cfg: DictConfig, quick: bool, precision: str) -> list[str]:
    """The training overrides every row of a table gets from its profile (``--quick``) and precision."""
    return (list(cfg.quick.train) if quick else []) + ([] if precision == "fp32" else [f"precision={precision}"])


def table_data_dir(cfg: DictConfig) -> Path:
    """The dataset of a table's rows that name none of their own: ``cfg.dataset``, or the suite's default."""
    return Path(cfg.dataset or f"data/{EXPERIMENTS[cfg.suite]}")


def table_status(table: str, cfg: DictConfig, quick: bool = False) -> str:
    """Where ``table``'s rows stand, read from their runs' ``progress.json`` and the table's
    ``commands.json``; runs nothing (``wldm reproduce TABLE --status``)."""
    out, runs, _ = _table_dirs(table, cfg, quick)
    labels = [seed_label(label, s) for label, *_ in _entries(cfg.tables[table]) for s in table_seeds(cfg)]
    lines = [status_line(labels, runs, since=None, ages=True)]
    if (out / "table.md").exists():
        lines.append(f"table: {out / 'table.md'}")
    commands = read_commands(out)
    if commands:
        state = "finished" if commands[-1]["finished"] else "not finished"
        lines.append(f"{len(commands)} command(s) on it, {duration_text(sum(c['seconds'] for c in commands))} of "
                     f"wall time, {state}; the last started {commands[-1]['started']}")
    return "\n".join(lines)


def reproduce(table: str, cfg: DictConfig, quick: bool = False, threads: int | None = None, jobs: int = 1) -> Path:
    """Collect (if needed), train and evaluate every row of ``table``; writes and returns its ``table.md``.

    ``jobs > 1`` runs that many rows at once in worker processes, each with
    ``threads`` (default: the CPU count / ``jobs``) torch threads: on a few cores,
    small models train faster as parallel single-thread jobs than as one multi-thread job.
    """
    from wldm.data.collect import CollectConfig, collect
    from wldm.data.storage import read_meta

    if jobs < 1:
        raise ValueError(f"jobs must be a positive number of processes, got {jobs}")
    out, runs, precision = _table_dirs(table, cfg, quick)
    entries = _entries(cfg.tables[table])
    extra = profile_train_overrides(cfg, quick, precision)
    every = cfg.get("checkpoint_every")
    if every is not None:
        if not isinstance(every, int) or isinstance(every, bool) or every < 1:
            raise ValueError(f"checkpoint_every must be a positive number of optimizer steps or null, got {every!r}")
        extra.append(f"checkpoint_every={every}")  # how often, not what a row trains: runs stay resumable and shared
    share, reuse_evals = cfg.get("share_idle_cores", False), cfg.get("reuse_evals", True)
    for key, flag in (("share_idle_cores", share), ("reuse_evals", reuse_evals)):
        if not isinstance(flag, bool):
            raise ValueError(f"{key} must be true or false, got {flag!r}")
    check_rows(table, cfg.suite, entries, extra)
    bins, seeds = table_bins(cfg), table_seeds(cfg)
    started = time.time()
    data_dir = table_data_dir(cfg)
    datasets = row_datasets(cfg.tables[table], data_dir)
    for path, settings in datasets.items():  # before anything is collected: the settings are CollectConfig's
        try:
            CollectConfig(suite=cfg.suite, seed=int(cfg.seed), **settings).validate()
        except (TypeError, ValueError) as e:
            raise ValueError(f"table {table!r}: cannot collect {path} with {settings}: {e}") from None
    clock = CommandClock(out)  # the table's inputs are checked: from here on, this command's time counts for it
    for path, settings in datasets.items():
        if not (path / "meta.json").exists():
            print(f"collecting the {cfg.suite} dataset with the paper's defaults"
                  + "".join(f", {k}={v}" for k, v in settings.items()) + f" -> {path}")
            collect(CollectConfig(suite=cfg.suite, seed=int(cfg.seed), **settings), path)
        held = read_meta(path)["suite"]  # (each row loads and verifies its dataset itself)
        if held != cfg.suite:
            raise ValueError(f"{path} holds a {held!r} dataset; expected suite {cfg.suite!r}")
    ev = table_eval_protocol(cfg, quick)
    # seed by seed: a table stopped half-way has whole seeds of every row to report
    runs_of = [(seed_label(label, s), method, overrides, s) for s in seeds for label, method, overrides in entries]
    jobs = min(jobs, len(runs_of))
    if jobs > 1:
        threads = threads or max(1, (os.cpu_count() or 1) // jobs)
        extra.append("log.progress=false")  # parallel bars would interleave
    val = cfg.get("validation") or {}
    validation = ({"videos_per_combo": int(val.videos_per_combo), "runs_per_video": int(val.runs_per_video)}
                  if val.get("enabled") else None)
    row = partial(run_row, suite=cfg.suite, data_dir=data_dir, runs=runs, extra_train=extra,
                  ev=ev, threads=threads, validation=validation, reuse_evals=reuse_evals, bins=bins)
    try:
        results = _run_rows(row, runs_of, jobs, runs, started, float(cfg.get("status_every") or 0), clock,
                            share_cores=jobs * threads if share and jobs > 1 else 0)
    finally:
        clock.tick()
    rows = [r.report for r in results]
    by_row = {label: [r for r, (_, m, o, _) in zip(results, runs_of) if (m, o) == (method, overrides)]
              for label, method, overrides in entries}
    timings = {}
    for (label, _, _, _), r in zip(runs_of, results):
        shared = "" if r.run == run_name(label) else f" of {r.run}"
        reused = "eval reused" if r.eval_reused else "eval only"
        timings[label] = f"{r.seconds:.0f} s" + ("" if r.trained else f" (run{shared} reused, {reused})")
        if r.train_seconds > r.seconds:  # trained (also) by earlier commands: its training time in all
            timings[label] += f", {r.train_seconds:.0f} s of training in all"
    lines = [f"Action bins: {bins[0]}" + (f" (also evaluated: {', '.join(bins[1:])}, below)" if bins[1:] else "")
             + f"; {len(seeds)} training seed(s) per row ({', '.join(map(str, seeds))}).", ""]
    lines += per_combo_lines(rows) + [""]
    if len(seeds) > 1 or len(bins) > 1:
        lines += seed_lines(by_row, bins) + [""]
    grid = grid_lines(cfg.tables[table], [rs[0].report for rs in by_row.values()] if len(seeds) == 1 else [])
    if grid:
        lines += grid + [""]
    if validation:
        lines += validation_lines(results, validation) + [""]
    resumed = len(clock.commands) > 1
    lines.append(f"{ev['videos_per_combo']} videos x {ev['runs_per_video']} runs per held-out combination; "
                 f"wall time {clock.seconds:.0f} s with {jobs} job(s) ("
                 + ", ".join(f"{k}: {v}" for k, v in timings.items()) + ")"
                 + (f"; {clock.total:.0f} s over the {len(clock.commands)} commands in {COMMANDS_FILE}"
                    if resumed else ""))
    summary = table_results(table, cfg.suite, profile_name(quick, precision), by_row, bins, {
        "eval": ev, "bins": list(bins), "validation": validation, "train_overrides": extra, "seeds": list(seeds)})
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "results.json", summary)
    if cfg.get("results_dir"):
        results_file = Path(cfg.results_dir) / f"{table}-{EXPERIMENTS[cfg.suite]}-{summary['profile']}.json"
        results_file.parent.mkdir(parents=True, exist_ok=True)
        write_json_atomic(results_file, summary)
        lines.append(f"Results: {results_file}")
    tmp = out / ".table.md.tmp"
    tmp.write_text("\n".join(lines) + "\n")
    tmp.replace(out / "table.md")
    clock.tick(finished=True)
    print("\n".join(lines))
    return out / "table.md"


def main(table: str, suite: str, quick: bool, overrides: list[str], threads: int | None = None, jobs: int = 1,
         status: bool = False, estimate: bool = False, seeds: int | None = None) -> Path | None:
    if seeds is not None:
        if seeds < 1:
            raise ValueError(f"--seeds must be a positive number of training seeds, got {seeds}")
        overrides = [f"seeds=[{','.join(map(str, range(seeds)))}]", *overrides]
    cfg = load_config("reproduce", [f"suite={suite}", *overrides])
    if status:
        print(table_status(table, cfg, quick=quick))
        return None
    if estimate:
        from wldm.estimate import estimate as estimate_table

        command = " ".join(["wldm reproduce", table, f"--suite {suite}", "--quick" if quick else "",
                            f"--threads {threads}" if threads else "", f"--jobs {jobs}", "--estimate", *overrides])
        return estimate_table(table, cfg, quick=quick, threads=threads, jobs=jobs, command=" ".join(command.split()))
    return reproduce(table, cfg, quick=quick, threads=threads, jobs=jobs)
