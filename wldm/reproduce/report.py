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
    return {"table": table, "suite": suite, "profile": profile, "commit": stamp["commit"], "machine": stamp["machine"],
            "date": time.strftime("%Y-%m-%d"), "version": stamp["version"], "protocol": protocol, "rows": rows}
