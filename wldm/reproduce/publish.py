"""Publishing a table into ``results/``: its JSON at ``results/<suite>/<table>.json`` and, under
``results/runs/<suite>/<table>/``, the evaluations its values were read from, one per row, seed and split
(an evaluation already under ``results/runs/`` is named where it lies, not copied).

``wldm report`` reads the episodes of those evaluations for its intervals. A row's seed finds its
evaluations by what they hold: the evaluation whose Avg (ordered and set) is the row's value for that
seed, on the same data where the row records its hash. Two different checkpoints' evaluations that
both match are refused (name only the folder of the run you mean).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from wldm.atomic import write_json_atomic
from wldm.reproduce.merge import merge_tables, table_source
from wldm.reproduce.stored import StoredEvaluation, load_stored

SPLITS = {"heldout": ("heldout_ordered", "heldout_set"), "train": ("train_ordered", "train_set")}


def canonical_path(results_dir: Path, suite: str, table: str) -> Path:
    """Where a suite's table lives in ``results_dir``."""
    return results_dir / suite / f"{table}.json"


def _matching(stored: list[StoredEvaluation], ordered: float, set_: float, seed: int,
              dataset_hash: str | None, not_on: set[str]) -> StoredEvaluation | None:
    """The evaluation holding these Avgs, on none of the combinations ``not_on`` (the held-out ones, when
    looking for the training combinations' evaluation: a policy that never acts scores 0 on both)."""
    hits: dict[str, StoredEvaluation] = {}
    for ev in stored:
        s = ev.saved.get("summary", {})
        if s.get("ordered_mean") != ordered or s.get("set_mean") != set_ or not_on & set(ev.saved.get("combos", [])):
            continue
        if dataset_hash and ev.provenance.get("dataset_hash") not in (None, dataset_hash):
            continue
        hits.setdefault(ev.provenance.get("checkpoint_sha256") or str(ev.path), ev)
    if len(hits) > 1:  # the training seed tells apart two checkpoints of one value, where it was recorded
        by_seed = {k: ev for k, ev in hits.items() if ev.provenance.get("seed") == seed}
        hits = by_seed if len(by_seed) == 1 else hits
    if len(hits) > 1:
        raise ValueError(f"{len(hits)} evaluations of different checkpoints hold the Avg {ordered!r} (seed {seed}): "
                         + ", ".join(str(ev.path) for ev in hits.values()) + "; give only the folder of the run you mean")
    return next(iter(hits.values()), None)


def find_evals(table: dict, stored: list[StoredEvaluation]) -> dict[str, list[dict[str, StoredEvaluation]]]:
    """For each row of ``table`` (a table JSON), for each of its seeds, ``{split: evaluation}`` for the
    splits it has values on; a seed's value with no evaluation raises ``ValueError`` naming it."""
    found = {}
    for label, row in table["rows"].items():
        per_seed = []
        for i, seed in enumerate(row["seeds"]):
            evals = {}
            for split, (ordered_key, set_key) in SPLITS.items():
                if not row.get(ordered_key):
                    continue
                hashes = row.get("dataset_hashes") or []
                held = set(evals["heldout"].saved.get("combos", [])) if "heldout" in evals else set()
                ev = _matching(stored, row[ordered_key][i], row[set_key][i], seed,
                               hashes[i] if i < len(hashes) else None, held)
                if ev is None:
                    raise ValueError(f"row {label!r}, seed {seed}: no evaluation among the folders holds its "
                                     f"{split} Avg {row[ordered_key][i]!r}; give the folder of its run's evaluations")
                evals[split] = ev
            per_seed.append(evals)
        found[label] = per_seed
    return found


def publish(table_json: Path, eval_folders: list[Path], results_dir: Path, command: str | None = None) -> Path:
    """Copies the evaluations behind ``table_json`` into ``results_dir/runs/<suite>/<table>/``, records
    their paths (relative to ``results_dir``) in each row's ``evals``, and merges the table into
    ``results_dir/<suite>/<table>.json`` (:func:`merge_tables`: rows and seeds added, none dropped).
    ``command``: the command that makes the table, kept as the front page's. Returns the canonical path.
    Nothing is written unless every row's seed finds its evaluations and the merge is possible."""
    table = json.loads(Path(table_json).read_text())
    if command:
        table["command"] = command
    found = find_evals(table, load_stored(eval_folders))
    runs_dir = results_dir / "runs" / table["suite"] / table["table"]
    copies: list[tuple[Path, Path]] = []
    for label, per_seed in found.items():
        row = table["rows"][label]
        row["evals"] = []
        for seed, evals in zip(row["seeds"], per_seed):
            entry = {}
            for split, ev in evals.items():
                source = ev.path.resolve()
                if source.is_relative_to(results_dir.resolve() / "runs"):  # already kept: named where it lies
                    entry[split] = source.relative_to(results_dir.resolve()).as_posix()
                    continue
                name = f"{label.replace(' ', '_').replace('=', '_')}_seed{seed}-{split}-{row.get('bins', 'argmax')}.json"
                target = runs_dir / name
                copies.append((ev.path, target))
                entry[split] = target.relative_to(results_dir).as_posix()
            row["evals"].append(entry)
    for source, target in copies:
        if target.exists() and target.read_bytes() != source.read_bytes():
            raise ValueError(f"{target} already holds another evaluation; publish under another table name")
    into = canonical_path(results_dir, table["suite"], table["table"])
    if into.exists():  # refused before any copy
        before = json.loads(into.read_text())
        merged = merge_tables(before, table, str(into), str(table_json))
        merged.setdefault("command", before.get("command"))
    else:
        merged = dict(table, sources=table.get("sources") or [table_source(table)])
    for source, target in copies:
        target.parent.mkdir(parents=True, exist_ok=True)
        if not target.exists():
            shutil.copyfile(source, target)
    into.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(into, merged)
    return into
