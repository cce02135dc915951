"""``wldm report``: ``results/README.md``, the front page, generated from the published tables
(``results/<suite>/<table>.json``, :mod:`wldm.reproduce.publish`) and the evaluations beside them.

Each table shows its rows' Avg ordered success held out and on the training combinations with 95%
intervals (:mod:`wldm.reproduce.intervals`), each row's paired difference to WL-DM, the paper's value,
and what the numbers were made on: profile, dataset hash, commits, and the command that reproduces it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from omegaconf import OmegaConf

from wldm.envs.registry import DEFAULT_SUITE, registered_suites
from wldm.machine import cpu_of
from wldm.reproduce.intervals import RESAMPLES, Interval, cell_interval, paired_difference

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def suite_titles() -> dict[str, str]:
    """Registered suite -> the name tables give it, wldm's own first."""
    return {name: definition.title for name, definition in registered_suites().items()}

REFERENCE = "wldm"
TABLE_NAMES = {"table1": "Table 1: WL-DM and the baselines", "table2": "Table 2: ablations of WL-DM",
               "table7": "Table 7: WL-DM's loss on the V-DT and VIMA backbones"}
SPLIT_NAMES = {"heldout": "held out", "train": "training orders"}


@dataclass
class Row:
    """One published row: per split, per seed, per combination, its episodes' ordered counts."""

    label: str
    seeds: list[int]
    scores: dict[str, dict[int, dict[str, list[float]]]] = field(default_factory=dict)
    episodes: dict[str, list[dict]] = field(default_factory=dict)  # per split, every seed's episodes
    dataset_hashes: set[str] = field(default_factory=set)
    commits: set[str] = field(default_factory=set)
    cpus: dict[int, str] = field(default_factory=dict)  # per seed, the CPU kind its held-out evaluation ran on


@dataclass
class Table:
    suite: str
    name: str
    path: Path
    saved: dict
    rows: dict[str, Row]


def load_rows(saved: dict, results_dir: Path, source: Path) -> dict[str, Row]:
    """Each row of a published table, its episodes read back from the evaluations it names."""
    rows = {}
    for label, entry in saved["rows"].items():
        evals = entry.get("evals")
        if not evals or len(evals) != len(entry["seeds"]) or not all(evals):
            raise ValueError(f"{source}: row {label!r} names no evaluation for some seed; publish it with "
                             f"`wldm results publish` (it records each seed's evaluations)")
        row = Row(label, list(entry["seeds"]))
        for seed, per_split in zip(entry["seeds"], evals):
            for split, rel in per_split.items():
                saved_eval = json.loads((results_dir / rel).read_text())
                by_combo: dict[str, list[float]] = {c: [] for c in saved_eval["combos"]}
                for e in saved_eval["episodes"]:
                    by_combo[e["combo"]].append(float(e["ordered"]))
                row.scores.setdefault(split, {})[seed] = by_combo
                row.episodes.setdefault(split, []).extend(saved_eval["episodes"])
                row.dataset_hashes.add(saved_eval["provenance"]["dataset_hash"])
                row.commits.add(saved_eval["provenance"]["commit"][:7])
                if split == "heldout":
                    row.cpus[seed] = cpu_of(saved_eval["provenance"].get("machine") or "an unrecorded machine")
        rows[label] = row
    return rows


def load_tables(results_dir: Path) -> list[Table]:
    """Every published table under ``results_dir``, suite by suite (Meta-World first), table by name."""
    tables = []
    for suite in suite_titles():
        for path in sorted((results_dir / suite).glob("*.json")):
            saved = json.loads(path.read_text())
            tables.append(Table(suite, path.stem, path, saved, load_rows(saved, results_dir, path)))
    return tables


def paper_values() -> dict:
    return OmegaConf.to_container(OmegaConf.load(CONFIGS / "paper.yaml"))


def reference_hashes() -> dict[str, str]:
    return OmegaConf.to_container(OmegaConf.load(CONFIGS / "datasets.yaml"))


def paper_rows(paper: dict, table: Table) -> dict:
    """The paper's rows of ``table`` (``{label: {name, avg, ...}}``; empty where the paper has none)."""
    return (paper.get(table.suite, {}).get(table.name) or {}).get("rows", {})


def row_order(table: Table, paper: dict) -> list[str]:
    named = list(paper_rows(paper, table))
    return [r for r in named if r in table.rows] + sorted(r for r in table.rows if r not in named)


def reproduce_command(table: Table) -> str:
    """The command that makes the table again (the saved ``command`` where publishing recorded one)."""
    if table.saved.get("command"):
        return table.saved["command"]
    protocol = table.saved.get("protocol") or {}
    parts = ["wldm reproduce", table.name]
    parts += [f"--suite {table.suite}"] if table.suite != DEFAULT_SUITE else []
    parts += ["--quick"] if table.saved.get("profile") == "quick" else []
    parts += [f'"seeds=[{",".join(map(str, protocol.get("seeds", [0])))}]"']
    parts += ["validation.enabled=true"] if protocol.get("validation") else []
    parts += [f'"eval.bins=[{",".join(protocol["bins"])}]"'] if protocol.get("bins") else []
    return " ".join(parts)


@dataclass
class Cells:
    """A table's computed cells: per row and split, the Avg and the difference to the reference."""

    avg: dict[tuple[str, str], Interval]
    diff: dict[tuple[str, str], Interval]


def base_of(label: str, published: dict) -> str:
    """The row ``label`` is compared with: the paper row's ``against`` (Table 7: WL-DM's loss on a backbone,
    against that backbone alone), else WL-DM."""
    return published.get(label, {}).get("against", REFERENCE)


def compute_cells(table: Table, paper: dict) -> Cells:
    avg, diff = {}, {}
    published = paper_rows(paper, table)
    for label, row in table.rows.items():
        base = table.rows.get(base_of(label, published))
        for split, per_seed in row.scores.items():
            avg[label, split] = cell_interval([per_seed[s] for s in sorted(per_seed)])
            if base is not None and base is not row and split in base.scores:
                diff[label, split] = paired_difference(per_seed, base.scores[split])
    return Cells(avg, diff)


def display_names(table: Table, paper: dict) -> tuple[list[str], list[str]]:
    """The table's row labels in the paper's order, and the names it shows them by."""
    order = row_order(table, paper)
    published = paper_rows(paper, table)
    return order, [published.get(label, {}).get("name", label) for label in order]


def table_lines(table: Table, cells: Cells, paper: dict, hashes: dict[str, str]) -> list[str]:
    """One table's section of the front page."""
    order = row_order(table, paper)
    published = paper_rows(paper, table)
    seeds = sorted({s for r in table.rows.values() for s in r.seeds})
    title = TABLE_NAMES.get(table.name, table.name)
    bases = {base_of(label, published) for label in order}
    base = "WL-DM" if bases <= {REFERENCE} else "base"
    lines = [f"### {title}", "",
             f"Profile `{table.saved.get('profile')}`, {len(seeds)} seed(s) per row ({', '.join(map(str, seeds))}), "
             f"`{table.path.relative_to(table.path.parents[1]).as_posix()}`."
             + ("" if base == "WL-DM" else " A difference is to the row's base: the same backbone without WL-DM's loss."),
             "", f"| row | seeds | held out | training orders | paper | held out − {base} | training − {base} |",
             "|---|---|---|---|---|---|---|"]
    for label in order:
        row = table.rows[label]
        name = published.get(label, {}).get("name", label)
        cell = [cells.avg[label, s].text() if (label, s) in cells.avg else "" for s in SPLIT_NAMES]
        delta = [_diff_text(cells.diff.get((label, s))) for s in SPLIT_NAMES]
        paper_avg = published.get(label, {}).get("avg")
        lines.append(f"| {name} | {len(row.seeds)} | {cell[0]} | {cell[1]} | "
                     f"{'' if paper_avg is None else f'{paper_avg:.2f}'} | {delta[0]} | {delta[1]} |")
    lines += [""] + _noise_lines(table, cells, order, published) + [""] + _made_on_lines(table, hashes, published)
    return lines


def _diff_text(interval: Interval | None) -> str:
    if interval is None:
        return ""
    text = interval.text(signed=True)
    return f"**{text}**" if interval.excludes_zero else text


def _noise_lines(table: Table, cells: Cells, order: list[str], published: dict) -> list[str]:
    beyond, inside = [], []
    for label in order:
        for split, split_name in SPLIT_NAMES.items():
            interval = cells.diff.get((label, split))
            if interval is None:
                continue
            name = published.get(label, {}).get("name", label)
            base = base_of(label, published)
            if base != REFERENCE:
                name += f" − {published.get(base, {}).get('name', base)}"
            entry = f"{name} {split_name} ({interval.mean:+.2f})"
            (beyond if interval.excludes_zero else inside).append(entry)
    lines = []
    if beyond:
        lines.append("Beyond the noise (the difference's interval excludes 0, in bold): " + "; ".join(beyond) + ".")
    if inside:
        lines.append("Inside the noise, where more seeds would decide: " + "; ".join(inside) + ".")
    return lines


def _cpu_text(table: Table, published: dict) -> str:
    """The CPU kinds the rows' seeds were evaluated on: a run reproduces exactly only on its own kind."""
    by_cpu: dict[str, list[str]] = {}
    for label, row in table.rows.items():
        for cpu in dict.fromkeys(row.cpus.values()):
            seeds = [s for s in row.seeds if row.cpus.get(s) == cpu]
            name = published.get(label, {}).get("name", label)
            by_cpu.setdefault(cpu, []).append(f"{name} seed{'s' if len(seeds) > 1 else ''} {', '.join(map(str, seeds))}")
    if len(by_cpu) == 1:
        return f"on {next(iter(by_cpu))}"
    return ", and ".join(f"on {cpu} for {' and '.join(rows)}" for cpu, rows in by_cpu.items())


def _made_on_lines(table: Table, hashes: dict[str, str], published: dict) -> list[str]:
    data = sorted({h for r in table.rows.values() for h in r.dataset_hashes})
    reference = hashes.get(table.suite)
    if reference in data and len(data) == 1:
        data_text = f"data `{reference[:8]}`, what a fresh clone's `wldm collect --suite {table.suite}` writes here"
    elif reference in data:
        data_text = (f"data `{', '.join(h[:8] for h in data)}`: seed 0 on `{reference[:8]}`, what a fresh clone "
                     f"collects here, and each other seed on its own collection (`paired_data=true`; each seed's "
                     f"command and hash: docs/data.md)")
    else:
        data_text = (f"data `{', '.join(h[:8] for h in data)}`, which a fresh clone here does not collect "
                     f"(it collects `{(reference or '?')[:8]}`; docs/data.md): not reproducible as it stands")
    trained = sorted({c for r in table.rows.values() for c in r.commits})
    return [f"Made on {data_text}. Trained and evaluated at {', '.join(f'`{c}`' for c in trained)}, "
            f"{_cpu_text(table, published)}. Table written at `{str(table.saved.get('commit', ''))[:7]}`.",
            "", "```", reproduce_command(table) + " dataset=<data>", "```"]


HOW_TO_READ = [
    "## How to read this",
    "",
    "- A number is the **ordered success count**: how many of the 4 demanded tasks an episode completed in",
    "  the video's order, averaged over the episodes of each combination and then over the combinations",
    "  (held out: the 7 combinations no demonstration shows; training orders: the 17 others).",
    "- **Profile `quick`** trains 3 epochs of a 3-layer, 4-head, 64-wide model (the paper: 30 epochs of",
    "  6 x 6 x 120 on Meta-World, 10 of 3 x 3 x 60 on Kitchen), and evaluates 3 videos x 10 runs per held-out",
    "  combination as the paper does (3 x 4 per training combination). Profile `full` is the paper's protocol.",
    "  The paper's column is its own number, made at its protocol.",
    "- **Intervals**: 95% (`wldm/reproduce/intervals.py`). With several seeds, Student's t over the seeds'",
    "  Avgs (a seed's Avg carries its episodes' noise; over 3 seeds t(2) = 4.30, so an interval is wide); with",
    f"  one seed, a percentile bootstrap of the episodes within each combination ({RESAMPLES:,} resamples,",
    "  `scipy.stats.bootstrap`), which covers the episodes' noise only. A difference to WL-DM is the t",
    "  interval of the per-seed differences over the seeds both rows share. It is **beyond the noise**",
    "  (bold) only where its interval excludes 0: add seeds where a difference is close.",
    "  Where seeds are (data, training) pairs it covers the data's draw; where they share one dataset, only",
    "  the training seed's.",
    "- Regenerate this page and its figures with `wldm report`; never edit it by hand.",
]


def notes_lines(results_dir: Path) -> list[str]:
    notes = sorted((results_dir / "notes").glob("*.md"))
    if not notes:
        return []
    lines = ["## The record", "", "How each setting was chosen, what was tried, and every earlier number:", ""]
    for note in notes:
        first = note.read_text().splitlines()[0].lstrip("# ").strip() if note.stat().st_size else note.stem
        lines.append(f"- [{first}](notes/{note.name})")
    return lines


def report(results_dir: Path, figures: bool = True, write: bool = True) -> str:
    """Writes ``results_dir/README.md`` (and, with ``figures``, each suite's figures beside its tables)
    from the published tables; returns the page (``write=False``: only returns it). The page is a function
    of the tables and evaluations only."""
    from wldm.atomic import write_text_atomic
    from wldm.reproduce.figures import per_task_figure, tables_figure

    paper, hashes = paper_values(), reference_hashes()
    tables = load_tables(results_dir)
    cells = {(t.suite, t.name): compute_cells(t, paper) for t in tables}
    shown: dict[str, list[str]] = {}
    for suite in suite_titles():
        of_suite = [t for t in tables if t.suite == suite]
        if not of_suite:
            continue
        names = {t.name: display_names(t, paper) for t in of_suite}
        files = [f"{suite}/tables.png"] + [f"{suite}/{t.name}-per-task.png" for t in of_suite if t.name == "table1"]
        shown[suite] = files
        if figures:
            tables_figure(of_suite, {t.name: cells[suite, t.name] for t in of_suite}, names, paper,
                          results_dir / files[0])
            for t in of_suite:
                if t.name == "table1":
                    per_task_figure(t, names, results_dir / f"{suite}/{t.name}-per-task.png")
    page = render(tables, cells, paper, hashes, shown, results_dir)
    if write:
        write_text_atomic(results_dir / "README.md", page)
    return page


def headline_lines(tables: list[Table], cells: dict, paper: dict, hashes: dict[str, str]) -> list[str]:
    """Table 1 of every suite side by side: the held-out Avg with its interval, and the paper's."""
    firsts = [t for t in tables if t.name == "table1"]
    if not firsts:
        return []
    labels = list(dict.fromkeys(label for t in firsts for label in row_order(t, paper)))
    titles = suite_titles()
    head = "| Table 1, held out | " + " | ".join(f"{titles[t.suite]} | paper" for t in firsts) + " |"
    lines = ["## Table 1 at a glance", "", head, "|---|" + "---|---|" * len(firsts)]
    for label in labels:
        cells_of_row = []
        for t in firsts:
            published = paper_rows(paper, t).get(label, {})
            got = cells[t.suite, t.name].avg.get((label, "heldout"))
            seeds = len(t.rows[label].seeds) if label in t.rows else 0
            cells_of_row += [f"{got.text()} ({seeds} seed{'s' * (seeds != 1)})" if got else "",
                             f"{published['avg']:.2f}" if "avg" in published else ""]
        name = next((paper_rows(paper, t).get(label, {}).get("name")
                     for t in firsts), None) or label
        lines.append(f"| {name} | " + " | ".join(cells_of_row) + " |")
    lines += ["", "Ordered success of 4 tasks, 95% interval in brackets; every table, its data and its command below."]
    for t in firsts:
        data = {h for r in t.rows.values() for h in r.dataset_hashes}
        if hashes.get(t.suite) not in data:
            lines.append(f"{titles[t.suite]}'s was made on data that a fresh clone does not collect (see its section).")
    return lines


def render(tables: list[Table], cells: dict, paper: dict, hashes: dict[str, str],
           figures: dict[str, list[str]], results_dir: Path) -> str:
    """The front page's markdown. ``figures``: per suite, its figure files (relative to ``results_dir``)."""
    lines = ["# Results", "",
             "<!-- generated by `wldm report` from results/<suite>/<table>.json; edits are overwritten -->", "",
             "WL-DM against its baselines on the paper's tables, as measured with this code on a 2-core CPU.",
             "Each table below is read from its JSON and the evaluations beside it (`results/runs/`).", ""]
    lines += headline_lines(tables, cells, paper, hashes) + [""]
    for suite, suite_name in suite_titles().items():
        of_suite = [t for t in tables if t.suite == suite]
        if not of_suite:
            continue
        lines += [f"## {suite_name}", ""]
        for figure in figures.get(suite, []):
            lines += [f"![{suite_name}: {Path(figure).stem}]({figure})", ""]
        for table in of_suite:
            lines += table_lines(table, cells[suite, table.name], paper, hashes) + [""]
    lines += HOW_TO_READ + [""] + notes_lines(results_dir)
    return "\n".join(lines).rstrip() + "\n"
