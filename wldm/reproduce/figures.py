"""The front page's figures: per suite, each table's Avg with its interval beside the paper's value, and
the per-task picture (how often a task was done once its turn came, by row)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from wldm.analyze.orders import by_task_in_order
from wldm.reproduce.frontpage import paper_rows

SPLIT_COLOURS = {"heldout": "#1f77b4", "train": "#9ecae1"}
SPLIT_LABELS = {"heldout": "held out", "train": "training orders"}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight", metadata={"Software": None})  # no version stamp: stable bytes


def tables_figure(tables, cells, names, paper, path: Path) -> Path:
    """Bars of each table's rows (held out, training orders) with their 95% intervals, the paper's
    held-out values as markers; one panel per table. ``cells``: per table name, :class:`Cells`;
    ``names``: per table name, the row labels in order and their display names."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(tables), figsize=(4.2 * len(tables), 3.4), squeeze=False)
    for ax, table in zip(axes[0], tables):
        order, display = names[table.name]
        x = np.arange(len(order))
        for k, split in enumerate(SPLIT_COLOURS):
            got = [cells[table.name].avg.get((label, split)) for label in order]
            means = [c.mean if c else np.nan for c in got]
            err = np.array([[c.mean - c.low, c.high - c.mean] if c else [0, 0] for c in got]).T
            ax.bar(x + (k - 0.5) * 0.38, means, 0.38, yerr=err, capsize=3, color=SPLIT_COLOURS[split],
                   label=SPLIT_LABELS[split])
        published = paper_rows(paper, table)
        marks = [published.get(label, {}).get("avg", np.nan) for label in order]
        ax.scatter(x - 0.19, marks, marker="D", color="black", zorder=3, label="paper (held out)")
        ax.set_xticks(x, display, rotation=20, ha="right")
        ax.set_ylim(0, 4)
        ax.set_ylabel("ordered success (of 4)")
        ax.set_title(table.name)
        ax.grid(axis="y", alpha=0.3)
    axes[0][0].legend(fontsize=7, loc="upper right")
    _save(fig, path)
    plt.close(fig)
    return path


def per_task_figure(table, names, path: Path) -> Path:
    """Per task, the share of held-out turns a row completed: the task's turn comes once the demanded tasks
    before it are done in order (:func:`wldm.analyze.orders.by_task_in_order`), pooled over seeds."""
    from wldm.envs.tasks import get_suite

    plt = _pyplot()
    order, display = names[table.name]
    counts = {label: by_task_in_order(table.rows[label].episodes["heldout"]) for label in order}
    suite = get_suite(table.suite)
    letters = [t for t in suite.letters if any(t in c for c in counts.values())]
    fig, ax = plt.subplots(figsize=(7.5, 3.2))
    width = 0.8 / len(order)
    x = np.arange(len(letters))
    for k, label in enumerate(order):
        rates = [counts[label].get(t, {}).get("rate", np.nan) for t in letters]
        ax.bar(x + (k - (len(order) - 1) / 2) * width, rates, width, label=display[k])
    ax.set_xticks(x, [f"{t}\n{suite.task_names[suite.letters.index(t)]}" for t in letters], fontsize=8)
    ax.set_ylim(0, 1)
    ax.set_ylabel("done once its turn came")
    ax.set_title(f"{table.suite} {table.name}: held out, per task")
    ax.legend(fontsize=7, ncols=min(4, len(order)))
    ax.grid(axis="y", alpha=0.3)
    _save(fig, path)
    plt.close(fig)
    return path
