"""Task suites, task combinations, the held-out split and the success-count metric.

A combination is written as its task letters, e.g. ``"DOBW"`` (Meta-World: close
drawer, open door, push button, open window).  Everything here is pure Python /
NumPy so that data and evaluation code can share it without importing a simulator.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Sequence

import numpy as np


@dataclass(frozen=True)
class Suite:
    """A multi-task suite: its task letters, names, and its train/test combinations."""

    name: str
    letters: str  # canonical order of the task letters; index = task id
    task_names: tuple[str, ...]
    combo_length: int
    ordered: bool  # True: every permutation is a combination; False: canonical order only
    test_combos: tuple[str, ...]
    fixed_train_combos: tuple[str, ...] | None = None  # None: every valid combination not in test
    # other held-out sets, by name (the paper's Table 3: fewer or more training combinations);
    # a dataset of every combination can be re-split to any of them (``load_dataset(split=...)``)
    splits: tuple[tuple[str, tuple[str, ...]], ...] = ()

    @property
    def n_tasks(self) -> int:
        return len(self.letters)

    def all_combos(self) -> tuple[str, ...]:
        """Every valid combination of the suite, in a fixed order."""
        if self.ordered:
            perms = itertools.permutations(self.letters, self.combo_length)
        else:
            perms = itertools.combinations(self.letters, self.combo_length)
        return tuple("".join(p) for p in perms)

    def train_combos(self) -> tuple[str, ...]:
        """Combinations used for training: the fixed list, or all valid ones minus the test set."""
        if self.fixed_train_combos is not None:
            return self.fixed_train_combos
        return tuple(c for c in self.all_combos() if c not in self.test_combos)

    def split_test_combos(self, split: str) -> tuple[str, ...]:
        """The held-out combinations of the named alternative ``split`` (see :attr:`splits`)."""
        named = dict(self.splits)
        if split not in named:
            raise ValueError(f"{self.name} has no split {split!r}; expected one of {sorted(named)} "
                             f"(or none: the paper's {len(self.test_combos)} held-out combinations)")
        return named[split]

    def dataset_combos(self) -> tuple[str, ...]:
        """The combinations a dataset of this suite holds: train then test, in canonical order."""
        keep = set(self.train_combos()) | set(self.test_combos)
        return tuple(c for c in self.all_combos() if c in keep)

    def parse(self, combo: str | Sequence[int], any_length: bool = False) -> tuple[int, ...]:
        """Turn ``"DOBW"`` (or a sequence of task ids) into task ids, validating it.

        ``any_length=True`` accepts one or more tasks (for scripted sub-sequences)
        instead of exactly ``combo_length``.

        Raises:
            ValueError: unknown letters, repeats, wrong length, or (for suites without
                ordering) letters out of the canonical order.
        """
        if isinstance(combo, str):
            unknown = sorted(set(combo) - set(self.letters))
            if unknown:
                raise ValueError(
                    f"{self.name}: unknown task letter(s) {unknown} in {combo!r}; "
                    f"expected letters from {self.letters!r}"
                )
            ids = tuple(self.letters.index(ch) for ch in combo)
        else:
            ids = tuple(int(i) for i in combo)
            bad = [i for i in ids if not 0 <= i < self.n_tasks]
            if bad:
                raise ValueError(f"{self.name}: task ids {bad} outside [0, {self.n_tasks})")
        text = "".join(self.letters[i] for i in ids)
        if len(set(ids)) != len(ids):
            raise ValueError(f"{self.name}: combination {text!r} repeats a task")
        if (len(ids) != self.combo_length and not any_length) or not ids:
            raise ValueError(
                f"{self.name}: combination {text!r} has {len(ids)} tasks, "
                f"expected {self.combo_length}"
            )
        if not self.ordered and list(ids) != sorted(ids):
            raise ValueError(
                f"{self.name}: combination {text!r} is not in the canonical order "
                f"{self.letters!r}"
            )
        return ids

    def format(self, ids: Sequence[int]) -> str:
        """Task ids back to letters."""
        return "".join(self.letters[int(i)] for i in ids)


METAWORLD = Suite(
    name="metaworld",
    letters="DOBW",
    task_names=("drawer-close", "door-open", "button-press", "window-open"),
    combo_length=4,
    ordered=True,
    test_combos=("ODWB", "DOBW", "DBWO", "WBOD", "BDOW", "BDWO", "BWDO"),
    # Table 3's other splits: 15 training combinations (9 held out) and 20 (4 held out). The paper
    # does not list its combinations; ours are nested: the first 4 of the 7 above, and the 7 plus
    # one order starting with each of the two tasks that start only one of them (O, W).
    splits=(
        ("train15", ("ODWB", "DOBW", "DBWO", "WBOD", "BDOW", "BDWO", "BWDO", "OBWD", "WDOB")),
        ("train20", ("ODWB", "DOBW", "DBWO", "WBOD")),
    ),
)

KITCHEN = Suite(
    name="kitchen",
    letters="MKBTLSH",
    task_names=(
        "microwave",
        "kettle",
        "bottom burner",
        "top burner",
        "light switch",
        "slide cabinet",
        "hinge cabinet",
    ),
    combo_length=4,
    ordered=False,
    test_combos=("MBTH", "MBLS", "MBTL", "KBTH", "MTLH", "KBLS", "KBTS"),
    # The paper's 24 combinations are those of the human demonstrations it distils (Gupta et al.'s
    # kitchen_demos_multitask: one folder per task set, e.g. friday_kettle_bottomknob_hinge_slide = KBSH),
    # and its 17 training combinations the 24 minus the 7 held out: 10 start with the microwave,
    # 5 with the kettle, 2 with the bottom burner, so the kettle-first held-out orders have
    # kettle-first training orders beside them.
    fixed_train_combos=(
        "MKBH", "MKBS", "MKTH", "MKTL", "MKLS", "MKLH", "MKSH", "MBTS", "MBSH", "MLSH",
        "KBTL", "KBLH", "KBSH", "KTLS", "KLSH", "BTLS", "BTSH",
    ),
)

def get_suite(name: str) -> Suite:
    """The task set of the registered suite ``name`` (``"metaworld"``, ``"kitchen"``, or a user's:
    :func:`wldm.envs.registry.register_suite`)."""
    from wldm.envs.registry import suite_definition

    return suite_definition(name).tasks


def ordered_success_count(completion_step: np.ndarray, demo_tasks: np.ndarray) -> np.ndarray:
    """How many tasks of the demonstrated sequence were completed in that order.

    Walks the completion events in time; a pointer into ``demo_tasks`` advances when
    the completed task is the next expected one.  Because a task's first completion
    is its only event, this is the longest prefix of ``demo_tasks`` whose completion
    steps are non-decreasing (tasks completing in the same step count in demo order).

    Args:
        completion_step: ``[*B, n_tasks]`` int, the step each task was first
            completed at, or a negative value if it never was.
        demo_tasks: ``[*B, N]`` int task ids of the demonstration, in order.

    Returns:
        ``[*B]`` int64 ordered success counts.
    """
    completion_step = np.asarray(completion_step)
    demo_tasks = np.asarray(demo_tasks, dtype=np.int64)
    steps = np.take_along_axis(completion_step, demo_tasks, axis=-1)  # [*B, N]
    done = steps >= 0
    prev = np.concatenate([np.zeros_like(steps[..., :1]), steps[..., :-1]], axis=-1)
    in_order = done & (steps >= prev)
    return np.cumprod(in_order, axis=-1).sum(-1).astype(np.int64)


def set_success_count(completed: np.ndarray, demo_tasks: np.ndarray) -> np.ndarray:
    """How many tasks of the demonstration were completed, in any order.

    Args:
        completed: ``[*B, n_tasks]`` bool completion flags.
        demo_tasks: ``[*B, N]`` int task ids of the demonstration.

    Returns:
        ``[*B]`` int64 counts.
    """
    completed = np.asarray(completed, dtype=bool)
    demo_tasks = np.asarray(demo_tasks, dtype=np.int64)
    return np.take_along_axis(completed, demo_tasks, axis=-1).sum(-1).astype(np.int64)
