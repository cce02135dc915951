"""After the demanded first task, what did a policy do next? Over evaluations' ``results.json`` files.

    .venv/bin/python bench/second_task.py RESULTS.json [RESULTS.json ...]

Prints, per file, the episodes that did the demanded first task and how many then did the demanded
second, another task, or nothing more, and the most frequent "demanded -> done" pairs
(:func:`wldm.eval.orders.second_task_choices`).
"""

from __future__ import annotations

import argparse
import json

from wldm.eval.orders import second_task_choices


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", nargs="+", help="results.json of `wldm eval` (or a floor.json)")
    args = parser.parse_args()
    for path in args.results:
        with open(path) as f:
            c = second_task_choices(json.load(f)["episodes"])
        pairs = ", ".join(f"{k} {v}" for k, v in list(c["pairs"].items())[:6])
        print(f"{path}: first task {c['first_done']}/{c['episodes']}; then the right second {c['right_second']}, "
              f"another {c['other_second']}, nothing more {c['nothing_more']}; {pairs}")


if __name__ == "__main__":
    main()
