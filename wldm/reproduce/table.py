"""``wldm reproduce tableN``: collect if needed, train each row per seed, evaluate, write the table and its JSON."""

from __future__ import annotations

import os
import shlex
import time
from functools import partial
from pathlib import Path

from omegaconf import DictConfig

from wldm.atomic import write_json_atomic, write_text_atomic
from wldm.reproduce.merge import merge_into
from wldm.rundir import locked
from wldm.config import import_modules, load_config
from wldm.reproduce.floor_row import floor_config, floor_results
from wldm.reproduce.launch import Launcher, launched_rows
from wldm.reproduce.pool import run_rows
from wldm.reproduce.report import table_lines, table_results
from wldm.reproduce.rows import row_run_config, run_row, stored_row
from wldm.reproduce.stored import check_folders, load_stored
from wldm.reproduce.specs import (
    experiment_of,
    check_rows,
    check_table,
    paired_dataset,
    profile_name,
    profile_train_overrides,
    row_datasets,
    run_name,
    seed_label,
    select_rows,
    table_bins,
    table_data_dir,
    table_dirs,
    table_entries,
    table_eval_protocol,
    table_seeds,
)
from wldm.reproduce.status import CommandClock, table_status


def table_train_overrides(cfg: DictConfig, quick: bool, precision: str) -> list[str]:
    """The training overrides every row of the table gets: its profile's and precision's, the user's
    ``imports`` (imported here, for the checks) and ``checkpoint_every``."""
    extra = profile_train_overrides(cfg, quick, precision)
    imports = [str(m) for m in cfg.get("imports") or []]
    if imports:  # the rows' trunks may be the user's: imported here (checks) and by each row's training
        import_modules(imports)
        extra.append(f"imports=[{','.join(imports)}]")
    every = cfg.get("checkpoint_every")
    if every is not None:
        if not isinstance(every, int) or isinstance(every, bool) or every < 1:
            raise ValueError(f"checkpoint_every must be a positive number of optimizer steps or null, got {every!r}")
        extra.append(f"checkpoint_every={every}")  # how often, not what a row trains: runs stay resumable and shared
    return extra


def validation_protocol(cfg: DictConfig) -> dict | None:
    """The evaluation on the training combinations that ``validation`` asks for, or ``None``."""
    val = cfg.get("validation") or {}
    return ({"videos_per_combo": int(val.videos_per_combo), "runs_per_video": int(val.runs_per_video)}
            if val.get("enabled") else None)


def collection_settings(path: Path, settings: dict) -> dict:
    """How the dataset at ``path`` was collected (its ``meta.json``), but its seed and workers, over ``settings``
    (the row's own; the paper's defaults where the dataset is not collected yet)."""
    from wldm.data.storage import read_meta

    if not (Path(path) / "meta.json").exists():
        return dict(settings)
    made = read_meta(path)["config"]
    keep = ("combos", "demos_per_combo", "pixels", "image_size", "camera", "max_episode_steps", "n_clusters",
            "max_passes", "expert")
    return {k: made[k] for k in keep if k in made} | dict(settings)


def paired_data(cfg: DictConfig) -> bool:
    """``cfg.paired_data``: each seed trains on its own collection (seed 0 on ``dataset``, seed s on
    ``<dataset>-seed<s>``, collected with ``--seed s``), so the spread over seeds is the data's and the
    training's together. Only where the rows' data is collected with seed 0 otherwise."""
    paired = cfg.get("paired_data", False)
    if not isinstance(paired, bool):
        raise ValueError(f"paired_data must be true or false, got {paired!r}")
    if paired and int(cfg.seed) != 0:
        raise ValueError(f"paired_data=true collects seed s's data with --seed s; seed={cfg.seed} would collect "
                         f"seed 0's with another seed: leave seed at 0")
    return paired


def stored_seeds(table: str, cfg: DictConfig, quick: bool = False) -> dict[str, str]:
    """Each row and seed of ``table`` (its :func:`seed_label`) whose every evaluation is among ``stored_evals``,
    with the held-out file it would be read back from instead of trained; runs nothing. A row whose data is
    not collected yet has none (its hash is unknown)."""
    from wldm.data import load_dataset

    folders = [str(f) for f in cfg.get("stored_evals") or []]
    if not folders:
        return {}
    stored = load_stored(folders)  # read once for every row and seed
    _, runs, precision = table_dirs(table, cfg, quick)
    extra = table_train_overrides(cfg, quick, precision)
    ev, validation, bins = table_eval_protocol(cfg, quick), validation_protocol(cfg), table_bins(cfg)
    data_dir, loaded, found = table_data_dir(cfg), {}, {}
    for seed in table_seeds(cfg):
        for label, method, overrides in table_entries(cfg.tables[table]):
            run_cfg = row_run_config(cfg.suite, method, overrides, data_dir=data_dir, out=runs / run_name(label),
                                     seed=seed, extra_train=extra, paired_data=paired_data(cfg))
            dataset, split = str(run_cfg.dataset), run_cfg.get("split")
            if not (Path(dataset) / "meta.json").exists():
                continue
            if (dataset, split) not in loaded:
                loaded[dataset, split] = load_dataset(dataset, split=split)
            row = stored_row(stored, run_cfg, loaded[dataset, split], ev, label=label, suite=cfg.suite, seed=seed,
                             bins=bins, validation=validation)
            if row is not None:
                found[seed_label(label, seed)] = row.stored
    return found


def planned_datasets(table: str, cfg: DictConfig, data_dir: Path, seeds: list[int], paired: bool) -> dict:
    """``{path: collection settings}`` of every dataset the table's rows train on (each seed's own under
    ``paired``), their settings checked before anything is collected."""
    from wldm.data.collect import CollectConfig

    datasets = row_datasets(cfg.tables[table], data_dir)
    if paired:  # each seed trains on its own collection: (data, training) pairs, collected as seed 0's was
        datasets = {paired_dataset(path, s): collection_settings(path, settings) | {"seed": s}
                    for path, settings in datasets.items() for s in seeds}
    for path, settings in datasets.items():  # the settings are CollectConfig's
        try:
            CollectConfig(suite=cfg.suite, **({"seed": int(cfg.seed)} | settings)).validate()
        except (TypeError, ValueError) as e:
            raise ValueError(f"table {table!r}: cannot collect {path} with {settings}: {e}") from None
    return datasets


def collect_missing(cfg: DictConfig, datasets: dict, paired: bool) -> None:
    """Collects each of ``datasets`` not on disk yet, and refuses one of another suite (or, ``paired``, seed)."""
    from wldm.data.collect import CollectConfig, collect
    from wldm.data.storage import read_meta

    for path, settings in datasets.items():
        if not (path / "meta.json").exists():
            print(f"collecting the {cfg.suite} dataset with the paper's defaults"
                  + "".join(f", {k}={v}" for k, v in settings.items()) + f" -> {path}")
            collect(CollectConfig(suite=cfg.suite, **({"seed": int(cfg.seed)} | settings)), path)
        meta = read_meta(path)  # (each row loads and verifies its dataset itself)
        if meta["suite"] != cfg.suite:
            raise ValueError(f"{path} holds a {meta['suite']!r} dataset; expected suite {cfg.suite!r}")
        if paired and meta["seed"] != settings["seed"]:
            raise ValueError(f"paired_data: {path} holds data collected with seed {meta['seed']}, not "
                             f"{settings['seed']}; collect it with `wldm collect --seed {settings['seed']}`")


def job_layout(jobs: int, threads: int | None, launcher: Launcher | None, extra: list[str]) -> tuple[int, int | None]:
    """``(rows at once in this command, torch threads per row)``; a launcher's job runs one row on its own
    allocation's cores. Rows in parallel or in a scheduler's logs draw no progress bars (added to ``extra``)."""
    if launcher is not None:
        jobs, threads = 1, threads or launcher.cpus_per_task
        extra.append("log.progress=false")
    if jobs > 1:
        threads = threads or max(1, (os.cpu_count() or 1) // jobs)
        extra.append("log.progress=false")  # parallel bars would interleave
    return jobs, threads


def table_flag(cfg: DictConfig, key: str, default: bool) -> bool:
    """The boolean ``cfg.<key>``, refused by name if it is anything but true or false."""
    flag = cfg.get(key, default)
    if not isinstance(flag, bool):
        raise ValueError(f"{key} must be true or false, got {flag!r}")
    return flag


def write_table(table: str, cfg: DictConfig, out: Path, entries: list, results: list, runs_of: list,
                floor_entry: dict | None, clock: CommandClock, *, profile: str, protocol: dict, jobs: int) -> list[str]:
    """A table's ``results.json`` and ``table.md`` in ``out`` (and the JSON merged into ``cfg.results_dir``);
    returns the table's lines."""
    by_row = {label: [r for r, (_, m, o, _) in zip(results, runs_of) if (m, o) == (method, overrides)]
              for label, method, overrides in entries}
    bins = tuple(protocol["bins"])
    lines = table_lines(cfg.tables[table], results, by_row, runs_of, bins=bins, seeds=protocol["seeds"],
                        ev=protocol["eval"], jobs=jobs, validation=protocol["validation"], floor_entry=floor_entry,
                        clock=clock)
    summary = table_results(table, cfg.suite, profile, by_row, bins, protocol)
    if floor_entry:
        summary["floor"] = floor_entry
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "results.json", summary)
    lines.append(f"Results: {out / 'results.json'}")
    if cfg.get("results_dir"):  # the explicit step: merged with what is there, never replacing a row or seed
        results_file = Path(cfg.results_dir) / f"{table}-{experiment_of(cfg.suite)}-{summary['profile']}.json"
        merge_into(summary, results_file, new_name=str(out / "results.json"))
        lines.append(f"Merged into: {results_file}")
    write_text_atomic(out / "table.md", "\n".join(lines) + "\n")
    return lines


def reproduce(table: str, cfg: DictConfig, quick: bool = False, threads: int | None = None,
              jobs: int = 1) -> Path | None:
    """Collect (if needed), train and evaluate every row of ``table``; writes and returns its ``table.md``
    (``None``: its rows were submitted to ``cfg.launcher`` without waiting, :mod:`wldm.reproduce.launch`).

    ``jobs > 1`` runs that many rows at once in worker processes, each with
    ``threads`` (default: the CPU count / ``jobs``) torch threads: on a few cores,
    small models train faster as parallel single-thread jobs than as one multi-thread job.
    """
    from wldm.data.storage import read_meta

    if jobs < 1:
        raise ValueError(f"jobs must be a positive number of processes, got {jobs}")
    launcher = Launcher.from_config(cfg)  # (refused before anything is collected)
    out, runs, precision = table_dirs(table, cfg, quick)
    entries = table_entries(cfg.tables[table])
    extra = table_train_overrides(cfg, quick, precision)
    share, reuse_evals = (table_flag(cfg, "share_idle_cores", False), table_flag(cfg, "reuse_evals", True))
    stored_evals = cfg.get("stored_evals") or []
    check_folders(stored_evals)  # before anything is collected or trained
    check_rows(table, cfg.suite, entries, extra)
    floor = floor_config(cfg)
    bins, seeds = table_bins(cfg), table_seeds(cfg)
    started = time.time()
    data_dir = table_data_dir(cfg)
    paired = paired_data(cfg)
    datasets = planned_datasets(table, cfg, data_dir, seeds, paired)
    with locked(out):  # one command at a time works on a table's rows and files
        clock = CommandClock(out)  # the table's inputs are checked: from here on, this command's time counts for it
        collect_missing(cfg, datasets, paired)
        ev = table_eval_protocol(cfg, quick)
        # seed by seed: a table stopped half-way has whole seeds of every row to report
        runs_of = [(seed_label(label, s), method, overrides, s) for s in seeds for label, method, overrides in entries]
        jobs, threads = job_layout(min(jobs, len(runs_of)), threads, launcher, extra)
        validation = validation_protocol(cfg)
        row = partial(run_row, suite=cfg.suite, data_dir=data_dir, runs=runs, extra_train=extra,
                      ev=ev, threads=threads, validation=validation, reuse_evals=reuse_evals, bins=bins,
                      stored_evals=tuple(str(f) for f in stored_evals), paired_data=paired)
        try:
            if launcher is not None:  # each (row, seed) a job of the scheduler; None: submitted, not waited for
                results = launched_rows(row, runs_of, runs, out, launcher)
                if results is None:
                    return None
            else:
                results = run_rows(row, runs_of, jobs, runs, started, float(cfg.get("status_every") or 0), clock,
                                    share_cores=jobs * threads if share and jobs > 1 else 0)
            floor_entry = (floor_results(floor, data_dir, read_meta(data_dir)["hash"], runs, seeds, reuse=reuse_evals)
                           if floor else None)
        finally:
            clock.tick()
        lines = write_table(table, cfg, out, entries, results, runs_of, floor_entry, clock,
                            profile=profile_name(quick, precision), protocol={
                                "eval": ev, "bins": list(bins), "validation": validation, "train_overrides": extra,
                                "seeds": list(seeds)}, jobs=jobs)
        clock.tick(finished=True)
        print("\n".join(lines))
        return out / "table.md"


def main(table: str, suite: str, quick: bool, overrides: list[str], threads: int | None = None, jobs: int = 1,
         status: bool = False, estimate: bool = False, seeds: int | None = None,
         rows: list[str] | None = None) -> Path | None:
    """``wldm reproduce``: ``rows`` (``--row``), when given, are the only rows of ``table`` that run and are
    reported, in that order."""
    if seeds is not None:
        if seeds < 1:
            raise ValueError(f"--seeds must be a positive number of training seeds, got {seeds}")
        overrides = [f"seeds=[{','.join(map(str, range(seeds)))}]", *overrides]
    cfg = load_config("reproduce", [f"suite={suite}", *overrides])
    if rows:
        check_table(table, cfg)
        cfg.tables[table] = select_rows(table, cfg.tables[table], list(rows))
    if status:
        print(table_status(table, cfg, quick=quick, stored=stored_seeds(table, cfg, quick)))
        return None
    if estimate:
        from wldm.reproduce.estimate import estimate as estimate_table

        command = " ".join(["wldm reproduce", table, f"--suite {suite}", "--quick" if quick else "",
                            f"--threads {threads}" if threads else "", f"--jobs {jobs}", "--estimate",
                            *(f"--row {shlex.quote(r)}" for r in rows or []), *overrides])
        return estimate_table(table, cfg, quick=quick, threads=threads, jobs=jobs, command=" ".join(command.split()))
    return reproduce(table, cfg, quick=quick, threads=threads, jobs=jobs)
