"""Merging table results: rows and seeds of several runs of one table into one results JSON, never dropping one.

A table's JSON (:func:`wldm.reproduce.report.table_results`) holds, per row, one value per seed in every
per-seed list. Two JSONs of the same table, suite, profile and protocol merge into their union of rows
and seeds. A seed that both hold must agree value for value, or the merge is refused: which of the two
is right is the user's call, not the merge's.
"""

from __future__ import annotations

import json
from pathlib import Path

from wldm.atomic import write_json_atomic

IDENTITY_KEYS = ("table", "suite", "profile")  # what makes two JSONs the same table
PER_SEED_KEYS = ("heldout_ordered", "heldout_set", "train_ordered", "train_set", "runs", "commits",
                 "dataset_hashes", "evals")  # per-seed lists of a row (the first four also under by_bins[mode])
PROVENANCE_KEYS = ("runs", "commits", "evals")  # where a seed's values came from: not compared when merging
VALUE_KEYS = ("heldout_ordered", "heldout_set", "train_ordered", "train_set")


class MergeConflict(ValueError):
    """Two table JSONs that cannot be merged: another table or protocol, or a seed with other values."""


# training overrides that change how a run is logged and saved, not what it learns
NEUTRAL_OVERRIDES = ("checkpoint_every", "log")


def comparable_protocol(summary: dict) -> dict:
    """``summary``'s protocol without what two runs of one table may differ in (its seeds, logging overrides)."""
    protocol = {k: v for k, v in (summary.get("protocol") or {}).items() if k != "seeds"}
    if "train_overrides" in protocol:
        protocol["train_overrides"] = [o for o in protocol["train_overrides"]
                                       if o.split("=", 1)[0].lstrip("+").split(".")[0] not in NEUTRAL_OVERRIDES]
    return protocol


def comparable_values(values: dict) -> dict:
    """One seed's values (:func:`seed_values`) without where they came from (:data:`PROVENANCE_KEYS`)."""
    return {k: v for k, v in values.items() if k not in PROVENANCE_KEYS}


def differing_keys(a: dict, b: dict) -> list[str]:
    """The keys whose values ``a`` and ``b`` disagree on (a key one of them lacks included), sorted."""
    return sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))


def seed_values(row: dict, seed_index: int, label: str, source: str) -> dict:
    """One seed's values of ``row``: ``{key: value}`` over the per-seed lists it holds."""
    out = {}
    for key in PER_SEED_KEYS:
        values = row.get(key)
        if values:  # (train_* are empty where the training combinations were not evaluated)
            if len(values) != len(row["seeds"]):
                raise MergeConflict(f"{source}: row {label!r} has {len(values)} {key} for {len(row['seeds'])} seeds")
            out[key] = values[seed_index]
    for mode, values in (row.get("by_bins") or {}).items():
        for key in VALUE_KEYS:
            if values.get(key):
                out[f"by_bins.{mode}.{key}"] = values[key][seed_index]
    return out


def _row_from_seeds(seeds: dict[int, dict], bins: str) -> dict:
    order = sorted(seeds)
    row: dict = {"seeds": order, "bins": bins}
    keys = {k for v in seeds.values() for k in v}
    for key in PER_SEED_KEYS:
        if key in keys:
            row[key] = [seeds[s].get(key) for s in order]
        elif key in VALUE_KEYS:
            row[key] = []
    modes = sorted({k.split(".")[1] for k in keys if k.startswith("by_bins.")})
    row["by_bins"] = {m: {key: ([seeds[s].get(f"by_bins.{m}.{key}") for s in order]
                                if f"by_bins.{m}.{key}" in keys else []) for key in VALUE_KEYS} for m in modes}
    return row


def merge_tables(old: dict, new: dict, old_name: str = "the existing table", new_name: str = "the new table") -> dict:
    """The union of two results JSONs of one table: every row and seed of both. A seed both hold keeps ``old``'s
    source (``sources``: where each row's seeds were made). Raises :class:`MergeConflict` when they are of another
    table, suite, profile or protocol, or hold one seed of a row with other values."""
    for key in IDENTITY_KEYS:
        if old.get(key) != new.get(key):
            raise MergeConflict(f"cannot merge {new_name} into {old_name}: {key} {new.get(key)!r} against "
                                f"{old.get(key)!r}")
    if differ := differing_keys(comparable_protocol(old), comparable_protocol(new)):
        raise MergeConflict(f"cannot merge {new_name} into {old_name}: their protocols differ in {differ}")
    rows = {}
    for label in [*old["rows"], *(k for k in new["rows"] if k not in old["rows"])]:
        seeds: dict[int, dict] = {}
        bins = None
        for name, summary in ((old_name, old), (new_name, new)):
            row = summary["rows"].get(label)
            if row is None:
                continue
            if bins is not None and row.get("bins") != bins:
                raise MergeConflict(f"row {label!r}: headline bins {row.get('bins')!r} in {name}, {bins!r} before")
            bins = row.get("bins")
            for i, seed in enumerate(row["seeds"]):
                values = seed_values(row, i, label, name)
                if seed in seeds:
                    if differ := differing_keys(comparable_values(seeds[seed]), comparable_values(values)):
                        raise MergeConflict(f"row {label!r} seed {seed}: {new_name} and {old_name} differ in "
                                            f"{differ}; keep one (remove the row's seed from the other) and merge again")
                    if values.get("evals") and not seeds[seed].get("evals"):  # published since
                        seeds[seed]["evals"] = values["evals"]
                    continue
                seeds[seed] = values
        rows[label] = _row_from_seeds(seeds, bins)
    # a seed both tables hold keeps the source it came from: a table that read it back made nothing new of it
    held = {label: set(row["seeds"]) for label, row in old["rows"].items()}
    added = []
    for source in new.get("sources") or [table_source(new)]:
        fresh = {label: [s for s in seeds if s not in held.get(label, set())] for label, seeds in source["rows"].items()}
        if any(fresh.values()):
            added.append(dict(source, rows={label: seeds for label, seeds in fresh.items() if seeds}))
    sources = [*(old.get("sources") or [table_source(old)]), *added]
    merged = {k: v for k, v in new.items() if k not in ("rows", "sources")}
    merged["protocol"] = dict(new.get("protocol") or {}, seeds=sorted({s for r in rows.values() for s in r["seeds"]}))
    merged["rows"], merged["sources"] = rows, sources
    return merged


def table_source(summary: dict) -> dict:
    """Where a table JSON's values were made: its commit, machine, date, and the rows and seeds it held."""
    return {"commit": summary.get("commit"), "machine": summary.get("machine"), "date": summary.get("date"),
            "rows": {label: list(row["seeds"]) for label, row in summary["rows"].items()}}


def merge_into(new: dict, path: str | Path, new_name: str = "the new table") -> dict:
    """Merge ``new`` into the results JSON at ``path`` (written, atomically, if there is none yet); returns it."""
    path = Path(path)
    if path.exists():
        merged = merge_tables(json.loads(path.read_text()), new, str(path), new_name)
    else:
        merged = dict(new, sources=new.get("sources") or [table_source(new)])
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(path, merged)
    return merged
