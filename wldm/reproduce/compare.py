"""Does a rerun reproduce a committed table? Every (row, seed) the two JSONs share, value for value.

``wldm results compare RERUN --against COMMITTED`` (exit 1 where one differs). A row's seed is
reproduced when its scores under every bins mode, on the held-out and the training combinations,
and the hash of the data it was trained on are the same to the last bit; the commit and the run's
name may differ (the code stamps and folders of two reruns are their own). Where a seed differs and
the two were made on other CPU kinds, the line says so: the training rounds differently on another
vector extension, so an exact rerun needs a row made on the same kind.

``wldm results difference TABLE --against REFERENCE`` asks another question of two tables of one
protocol that trained differently (``precision=bf16`` against fp32, say): by how much each row moves,
seed by seed, with the t interval over the shared seeds (:mod:`wldm.reproduce.intervals`' rule).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from wldm.machine import cpu_of
from wldm.reproduce.intervals import Interval, t_interval
from wldm.reproduce.merge import (IDENTITY_KEYS, MergeConflict, comparable_protocol, comparable_values, differing_keys,
                                  seed_values)


@dataclass
class SeedComparison:
    """One (row, seed) of both tables: ``differences`` maps each value that differs to (rerun, committed)."""

    row: str
    seed: int
    rerun: dict
    differences: dict[str, tuple]
    machines: tuple[str | None, str | None] = (None, None)  # (rerun's, committed's)

    @property
    def identical(self) -> bool:
        return not self.differences

    @property
    def other_cpu_kind(self) -> bool:
        """Both machines are known and their CPUs (model, family, vector extension) are not the same."""
        return _other_cpu_kind(*self.machines)

    def line(self) -> str:
        """One line for the terminal: the scores, and what differs if anything does."""
        data = str(self.rerun.get("dataset_hashes") or "?")[:8]
        scores = (f"held out {self.rerun.get('heldout_ordered', float('nan')):.2f}, "
                  f"training {self.rerun.get('train_ordered', float('nan')):.2f}, data {data}")
        if self.identical:
            return f"{self.row} seed {self.seed}: identical ({scores})"
        differ = "; ".join(f"{key} {mine!r} here, {theirs!r} committed" for key, (mine, theirs)
                           in sorted(self.differences.items()))
        kinds = (f"; made on another CPU kind: {cpu_of(self.machines[0])} here, {cpu_of(self.machines[1])} "
                 "committed") if self.other_cpu_kind else ""
        return f"{self.row} seed {self.seed}: DIFFERS ({differ}){kinds}"


def seed_machine(table: dict, label: str, seed: int) -> str | None:
    """The machine a table's (row, seed) was written on: the last of its ``sources`` that holds it, else the
    table's own."""
    for source in reversed(table.get("sources") or []):
        if seed in (source.get("rows") or {}).get(label, []):
            return source.get("machine")
    return table.get("machine")


def compare_tables(rerun: dict, committed: dict, rerun_name: str = "the rerun",
                   committed_name: str = "the committed table") -> list[SeedComparison]:
    """Compare every (row, seed) that ``rerun`` and ``committed`` both hold; refuses two JSONs of other tables
    or protocols, or two that share no (row, seed), naming what each holds."""
    for key in IDENTITY_KEYS:
        if rerun.get(key) != committed.get(key):
            raise MergeConflict(f"{rerun_name} and {committed_name} are not the same table: {key} "
                                f"{rerun.get(key)!r} against {committed.get(key)!r}")
    if differ := differing_keys(comparable_protocol(rerun), comparable_protocol(committed)):
        raise MergeConflict(f"{rerun_name} and {committed_name} were evaluated under other protocols: {differ}")
    out = []
    for label, row in rerun["rows"].items():
        other = committed["rows"].get(label)
        if other is None:
            continue
        for i, seed in enumerate(row["seeds"]):
            if seed not in other["seeds"]:
                continue
            a = comparable_values(seed_values(row, i, label, rerun_name))
            b = comparable_values(seed_values(other, other["seeds"].index(seed), label, committed_name))
            differences = {k: (a.get(k), b.get(k)) for k in differing_keys(a, b)}
            machines = (seed_machine(rerun, label, seed), seed_machine(committed, label, seed))
            out.append(SeedComparison(label, seed, a, differences, machines))
    if not out:
        held = lambda t: {label: r["seeds"] for label, r in t["rows"].items()}  # noqa: E731
        raise MergeConflict(f"{rerun_name} and {committed_name} share no (row, seed): {held(rerun)} against "
                            f"{held(committed)}")
    return out


SPLITS = {"heldout": "held out", "train": "training orders"}


@dataclass
class PairedDifference:
    """One row's ordered success in a table minus its reference on one split, seed by seed over the seeds
    both hold; ``interval`` is the t interval over those differences (None with one shared seed)."""

    row: str
    split: str  # a key of SPLITS
    seeds: list[int]
    differences: list[float]  # per shared seed: table − reference
    interval: Interval | None
    other_cpu_seeds: list[int]  # the shared seeds whose two sides were made on other CPU kinds
    other_references: dict[int, str] = field(default_factory=dict)  # seed: the reference it was taken from, where
                                                                      # that is not the first

    def line(self) -> str:
        """One line for the terminal: each seed's difference, their mean and interval, and the noise's verdict."""
        each = ", ".join(f"{d:+.2f}" for d in self.differences)
        seeds = ", ".join(map(str, self.seeds))
        if self.interval is None:
            verdict = f"{self.differences[0]:+.2f} (one seed: no interval)"
        else:
            noise = "beyond the noise" if self.interval.excludes_zero else "inside the noise"
            verdict = f"{self.interval.text(signed=True)}, {noise}"
        cpus = (f"; seeds {', '.join(map(str, self.other_cpu_seeds))} made on other CPU kinds"
                if self.other_cpu_seeds else "")
        taken = "".join(f"; seed {seed} against {name}" for seed, name in self.other_references.items())
        return f"{self.row} {SPLITS[self.split]}: {each} (seeds {seeds}) -> {verdict}{cpus}{taken}"


def table_bins(table: dict) -> str:
    """The bins mode a table reports first (its protocol's; argmax where it names none)."""
    return ((table.get("protocol") or {}).get("bins") or ["argmax"])[0]


def _other_cpu_kind(machine: str | None, other: str | None) -> bool:
    return bool(machine and other) and cpu_of(machine) != cpu_of(other)


def training_differences(table: dict, reference: dict) -> tuple[list[str], list[str]]:
    """The training overrides that change what trains (not logging's or checkpointing's) each table's protocol
    holds and the other's does not: (table's, reference's)."""
    mine = comparable_protocol(table).get("train_overrides") or []
    theirs = comparable_protocol(reference).get("train_overrides") or []
    return [o for o in mine if o not in theirs], [o for o in theirs if o not in mine]


def _check_same_evaluation(table: dict, reference: dict, table_name: str, reference_name: str) -> None:
    for key in ("table", "suite"):
        if table.get(key) != reference.get(key):
            raise MergeConflict(f"{table_name} and {reference_name} are not the same table: {key} "
                                f"{table.get(key)!r} against {reference.get(key)!r}")
    evaluation = lambda t: {k: v for k, v in comparable_protocol(t).items() if k in ("eval", "validation")}  # noqa: E731
    if differ := differing_keys(evaluation(table), evaluation(reference)):
        raise MergeConflict(f"{table_name} and {reference_name} were evaluated under other protocols: {differ}")


def _reference_of(references: list[tuple[str, dict]], label: str, seed: int, machine: str | None):
    """The (name, table) among ``references`` that holds row ``label``'s ``seed``: the first made on
    ``machine``'s CPU kind, else the first; None where none holds it."""
    holding = [(name, ref) for name, ref in references if seed in (ref["rows"].get(label) or {}).get("seeds", [])]
    same = [(name, ref) for name, ref in holding if not _other_cpu_kind(machine, seed_machine(ref, label, seed))]
    return (same or holding or [None])[0]


def paired_differences(table: dict, references: dict | list[dict], bins: str | None = None,
                       table_name: str = "the table", reference_names: list[str] | None = None,
                       same_cpu_kind: bool = False) -> list[PairedDifference]:
    """Every row ``table`` and its references hold, on each split both evaluated: ``table`` − reference in
    ordered success under ``bins`` (default: the first bins mode of ``table``'s protocol), paired by seed.

    ``references``: one table, or several; each (row, seed) is taken from the first that holds it made on
    the same CPU kind as ``table``'s, else from the first that holds it (``same_cpu_kind``: that seed is left
    out). Refuses JSONs of other tables, suites or evaluations (their training may differ: that is what is
    measured), a bins mode a side lacks, and references that share no (row, seed) with ``table``."""
    references = [references] if isinstance(references, dict) else list(references)
    names = reference_names or [f"reference {i + 1}" for i in range(len(references))]
    for name, reference in zip(names, references):
        _check_same_evaluation(table, reference, table_name, name)
    bins = bins or table_bins(table)
    out = []
    for label, row in table["rows"].items():
        pairs = []  # (seed, reference name, its row, other CPU kind)
        for seed in row["seeds"]:
            machine = seed_machine(table, label, seed)
            found = _reference_of(list(zip(names, references)), label, seed, machine)
            if found is None:
                continue
            other_kind = _other_cpu_kind(machine, seed_machine(found[1], label, seed))
            if not (same_cpu_kind and other_kind):
                pairs.append((seed, found[0], found[1]["rows"][label], other_kind))
        for name, side in [(table_name, row), *((n, r) for _, n, r, _ in pairs)]:
            if bins not in (side.get("by_bins") or {}):
                raise MergeConflict(f"{name}: row {label!r} has no {bins!r} bins; it has "
                                    f"{sorted(side.get('by_bins') or {})}")
        for split in SPLITS:
            mine = row["by_bins"][bins].get(f"{split}_ordered")
            used = [pair for pair in pairs if pair[2]["by_bins"][bins].get(f"{split}_ordered")]
            if not mine or not used:  # (a table that skipped the training combinations)
                continue
            differences = [mine[row["seeds"].index(seed)]
                           - other["by_bins"][bins][f"{split}_ordered"][other["seeds"].index(seed)]
                           for seed, _, other, _ in used]
            seeds = [seed for seed, _, _, _ in used]
            out.append(PairedDifference(
                label, split, seeds, differences, t_interval(differences) if len(seeds) > 1 else None,
                [seed for seed, _, _, other_kind in used if other_kind],
                {seed: name for seed, name, _, _ in used if name != names[0]}))
    if not out:
        held = lambda t: {label: r["seeds"] for label, r in t["rows"].items()}  # noqa: E731
        raise MergeConflict(f"{table_name} and {', '.join(names)} share no (row, seed): {held(table)} against "
                            f"{[held(r) for r in references]}"
                            + (" made on the same CPU kind" if same_cpu_kind else ""))
    return out
