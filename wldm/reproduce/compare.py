"""Does a rerun reproduce a committed table? Every (row, seed) the two JSONs share, value for value.

``wldm results compare RERUN --against COMMITTED`` (exit 1 where one differs). A row's seed is
reproduced when its scores under every bins mode, on the held-out and the training combinations,
and the hash of the data it was trained on are the same to the last bit; the commit and the run's
name may differ (the code stamps and folders of two reruns are their own). Where a seed differs and
the two were made on other CPU kinds, the line says so: the training rounds differently on another
vector extension, so an exact rerun needs a row made on the same kind.
"""

from __future__ import annotations

from dataclasses import dataclass

from wldm.machine import cpu_of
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
        here, there = self.machines
        return bool(here and there) and cpu_of(here) != cpu_of(there)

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
