"""Steps where a Kitchen demonstration's arm stays still and then moves on, per task.

    .venv/bin/python bench/still_arm.py DATA [DATA ...] [--fingers open|closed]

A run of at least 3 steps in which the 7 arm joints move less than ``STALL_RAD`` per step with the
fingers' label open (``--fingers closed``: closed, as while pushing a lever or a handle), ended by a
step that moves more than 0.03 rad, is a wait followed by a move: the same still state carries both
"stay" and "go" labels, and what ends the wait is not in the observation. Prints, per dataset and per
task letter, such steps per demonstration that has the task, and all still steps with the fingers
so, over the training and held-out demonstrations together.
"""

from __future__ import annotations

import argparse

import numpy as np

from wldm.data import load_dataset
from wldm.envs.kitchen_expert import STALL_RAD
from wldm.envs.tasks import KITCHEN

MOVE_RAD = 0.03  # arm motion per step that ends a wait
MIN_WAIT = 3  # still steps that make a wait


def still_steps(path: str, fingers: str = "open") -> dict[str, tuple[float, float]]:
    """``{letter: (wait-then-move steps, still steps with the fingers so)}`` per demonstration that has the task."""
    if fingers not in ("open", "closed"):
        raise ValueError(f"fingers must be 'open' or 'closed', got {fingers!r}")
    data = load_dataset(path)
    if data.suite != "kitchen":
        raise ValueError(f"{path} is a {data.suite!r} dataset; expected a kitchen one")
    waits: dict[str, list[int]] = {}
    still_total: dict[str, list[int]] = {}
    for split in (data.train, data.test):
        for i in range(len(split)):
            ep = split.episode(i)
            q = ep["observation"][:, :7].numpy()  # [T, 7] arm joints
            moved = np.r_[np.linalg.norm(np.diff(q, axis=0), axis=1), np.inf]  # [T] motion after step t
            grip = ep["action"][:, 7].numpy()  # [T] the fingers' label: +1 open, -1 closed
            still = (moved < STALL_RAD) & ((grip > 0) if fingers == "open" else (grip < 0))  # [T]
            task = ep["current_task"].numpy()  # [T] task id
            for tid in np.unique(task):
                letter = KITCHEN.letters[int(tid)]
                steps = np.flatnonzero(task == tid)
                run, n_wait = 0, 0
                for t in steps:
                    if still[t]:
                        run += 1
                        continue
                    if run >= MIN_WAIT and moved[t] > MOVE_RAD:
                        n_wait += run
                    run = 0
                waits.setdefault(letter, []).append(n_wait)
                still_total.setdefault(letter, []).append(int(still[steps].sum()))
    return {k: (float(np.mean(waits[k])), float(np.mean(still_total[k]))) for k in KITCHEN.letters if k in waits}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data", nargs="+", help="Kitchen dataset directories")
    parser.add_argument("--fingers", choices=("open", "closed"), default="open", help="the fingers' label while still")
    args = parser.parse_args()
    for path in args.data:
        per_task = still_steps(path, args.fingers)
        print(f"{path}: wait-then-move steps (still, fingers {args.fingers}) per demonstration with the task: "
              + ", ".join(f"{k} {w:.1f} ({s:.1f})" for k, (w, s) in per_task.items()))


if __name__ == "__main__":
    main()
