"""A table's report: per-combination lines, the paper's grid layout, seeds' means and spreads, and the results JSON."""

from __future__ import annotations

import time

from wldm.provenance import code_stamp
from wldm.reproduce.rows import RowResult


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


def grid_lines(spec, reports: list[list]) -> list[str]:
    """The ordered count of each row in a grid, as the paper's Table 8 (alpha1 rows x alpha2 columns), for table
    specs whose every row names its ``grid: {row, col}`` cell; else ``[]``. ``reports``: per row of ``spec``, its
    reports, one per training seed. A cell is the Avg ± std over the held-out combinations for one seed, and the
    mean ± std over seeds of the Avg for several."""
    cells = [None if isinstance(item, str) else item.get("grid") for item in spec]
    if not cells or any(c is None for c in cells):
        return []
    if len(reports) != len(cells):
        raise ValueError(f"grid_lines: {len(reports)} rows of reports for the spec's {len(cells)} rows")
    rows = list(dict.fromkeys(str(c["row"]) for c in cells))
    cols = list(dict.fromkeys(str(c["col"]) for c in cells))
    one_seed = all(len(row_reports) == 1 for row_reports in reports)  # (every row has the table's seeds)
    value = {}
    for c, row_reports in zip(cells, reports):
        if one_seed:
            s = row_reports[0].summary()
            value[str(c["row"]), str(c["col"])] = f"{s['ordered_mean']:.2f} ± {s['ordered_std']:.2f}"
        else:
            value[str(c["row"]), str(c["col"])] = spread([r.summary()["ordered_mean"] for r in row_reports])
    over = "the held-out combinations" if one_seed else "training seeds of the held-out Avg"
    lines = [f"Ordered success count (Avg ± std over {over}):", "",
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


def spread(values: list[float]) -> str:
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
                     spread([h["ordered_mean"] for h in held]), " / ".join(f"{h['ordered_mean']:.2f}" for h in held),
                     spread([h["set_mean"] for h in held]),
                     spread([c["ordered_mean"] for c in train]) if train else "",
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
                    "runs": [r.run for r in results],
                    "dataset_hashes": [(r.report.provenance or {}).get("dataset_hash") for r in results],
                    "commits": [(r.report.provenance or {}).get("commit") for r in results]}
            for label, results in by_row.items()}
    stamp = code_stamp()
    date = time.strftime("%Y-%m-%d")
    return {"table": table, "suite": suite, "profile": profile, "commit": stamp["commit"], "machine": stamp["machine"],
            "date": date, "version": stamp["version"], "protocol": protocol, "rows": rows,
            "sources": seed_sources(by_row, {"commit": stamp["commit"], "machine": stamp["machine"], "date": date})}


def seed_sources(by_row: dict[str, list[RowResult]], here: dict) -> list[dict]:
    """Where each row's seeds were made, as ``sources`` (:func:`wldm.reproduce.merge.table_source`): the commit,
    machine and date of the seed's headline evaluation, which for a seed read back from ``stored_evals`` or a
    reused evaluation is another command's, maybe on another machine. ``here``: this command's, for a report
    that records none."""
    grouped: dict[tuple, dict[str, list[int]]] = {}
    for label, results in by_row.items():
        for r in results:
            made = r.report.provenance or {}
            key = (made.get("commit") or here["commit"], made.get("machine") or here["machine"],
                   str(made.get("date") or here["date"])[:10])
            grouped.setdefault(key, {}).setdefault(label, []).append(r.seed)
    return [{"commit": commit, "machine": machine, "date": date, "rows": rows}
            for (commit, machine, date), rows in grouped.items()]


def row_timings(runs_of: list, results: list) -> dict[str, str]:
    """Per (row, seed) label: how long it took, and what it reused (a run, an evaluation, stored files)."""
    from wldm.reproduce.rows import run_name

    timings = {}
    for (label, _, _, _), r in zip(runs_of, results):
        shared = "" if r.run == run_name(label) else f" of {r.run}"
        reused = "eval reused" if r.eval_reused else "eval only"
        timings[label] = f"{r.seconds:.0f} s" + ("" if r.trained else f" (run{shared} reused, {reused})")
        if r.stored:
            timings[label] = f"read from {r.stored}"
        if r.train_seconds > r.seconds:  # trained (also) by earlier commands: its training time in all
            timings[label] += f", {r.train_seconds:.0f} s of training in all"
    return timings


def table_lines(spec, results: list, by_row: dict, runs_of: list, *, bins: tuple[str, ...], seeds: list[int],
                ev: dict, jobs: int, validation: dict | None, floor_entry: dict | None, clock) -> list[str]:
    """A table's ``table.md``: per combination, over seeds, the paper's grid, the training combinations,
    the floor, and the wall time (``clock``: :class:`wldm.reproduce.status.CommandClock`)."""
    from wldm.reproduce.floor_row import floor_lines
    from wldm.reproduce.status import COMMANDS_FILE

    rows = [r.report for r in results]
    lines = [f"Action bins: {bins[0]}" + (f" (also evaluated: {', '.join(bins[1:])}, below)" if bins[1:] else "")
             + f"; {len(seeds)} training seed(s) per row ({', '.join(map(str, seeds))}).", ""]
    lines += per_combo_lines(rows) + [""]
    if len(seeds) > 1 or len(bins) > 1:
        lines += seed_lines(by_row, bins) + [""]
    grid = grid_lines(spec, [[r.report for r in rs] for rs in by_row.values()])
    if grid:
        lines += grid + [""]
    if validation:
        lines += validation_lines(results, validation) + [""]
    if floor_entry:
        lines += floor_lines(floor_entry) + [""]
    timings = row_timings(runs_of, results)
    resumed = len(clock.commands) > 1
    lines.append(f"{ev['videos_per_combo']} videos x {ev['runs_per_video']} runs per held-out combination; "
                 f"wall time {clock.seconds:.0f} s with {jobs} job(s) ("
                 + ", ".join(f"{k}: {v}" for k, v in timings.items()) + ")"
                 + (f"; {clock.total:.0f} s over the {len(clock.commands)} commands in {COMMANDS_FILE}"
                    if resumed else ""))
    return lines
