"""After the demanded first task, what did a policy do next? Over evaluations' ``results.json`` files.

    .venv/bin/python bench/second_task.py RESULTS.json [RESULTS.json ...]

Prints, per file, the ordered count and the share that did the demanded first task per demanded
first task (:func:`wldm.eval.orders.by_first_task`), per task how often it was done once its turn came
(:func:`wldm.eval.orders.by_task_in_order`), the episodes that did the demanded first task
and how many then did the demanded second, another task, or nothing more, and the most frequent
"demanded -> done" pairs (:func:`wldm.eval.orders.second_task_choices`).
"""

from __future__ import annotations

import argparse
import json

from wldm.eval.orders import by_first_task, by_task_in_order, second_task_choices


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", nargs="+", help="results.json of `wldm eval` (or a floor.json)")
    args = parser.parse_args()
    for path in args.results:
        with open(path) as f:
            episodes = json.load(f)["episodes"]
        c = second_task_choices(episodes)
        first = ", ".join(f"{k}: {v['ordered']:.2f} ordered, first done {v['first_done']:.2f} ({v['episodes']})"
                          for k, v in by_first_task(episodes).items())
        print(f"{path}: by first task: {first}")
        turns = ", ".join(f"{k} {v['done']}/{v['attempts']}" for k, v in by_task_in_order(episodes).items())
        print(f"{path}: done once its turn came: {turns}")
        pairs = ", ".join(f"{k} {v}" for k, v in list(c["pairs"].items())[:6])
        print(f"{path}: first task {c['first_done']}/{c['episodes']}; then the right second {c['right_second']}, "
              f"another {c['other_second']}, nothing more {c['nothing_more']}; {pairs}")


if __name__ == "__main__":
    main()
