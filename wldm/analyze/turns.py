"""Per-task turn counts of evaluations' ``results.json`` files, one row per label over its seeds' files.

    wldm analyze turns "w/o MI-=a.json,b.json,c.json" "1e-3=d.json,e.json" ...

Each argument is ``LABEL=FILE[,FILE...]`` (split at its last ``=``), one file per training seed
(evaluations of one protocol).
Prints a markdown table: the ordered and set count (each file's mean over its episodes, the Avg
of ``summary``), as mean ± std over the files (:func:`wldm.reproduce.report.spread`) and per file,
the share of episodes per demanded first task that completed that task first
(:func:`wldm.analyze.orders.by_first_task`), and per task how often it was done once its turn came
(:func:`wldm.analyze.orders.by_task_in_order`), both pooled over the files. ``--first-position`` adds, per
demanded first task, where in the demanded order the first completed task stands (1st, 2nd, ...; pooled:
:func:`wldm.analyze.orders.first_completion_position`): a policy that skips the video's first task shows as "2".
``--second`` adds, of the episodes that did the demanded first task, how many then did the demanded
second, another task, or nothing more (:func:`wldm.analyze.orders.second_task_choices`).
``--missed`` adds, per task, its turns not done by what the episode completed next
(:func:`wldm.analyze.orders.missed_turns`): another demanded task (a wrong choice), a task outside the demanded ones
(Kitchen), or nothing more (a failure at the task, or no task at all).
``--seen FILE`` (an evaluation on the training combinations, e.g. ``*-train-argmax.json``) adds each step of the
demanded orders split by its prefix (:func:`wldm.analyze.orders.novel_prefixes`): done once its turn came where the
tasks so far begin a training order ("seen"), and where they begin none ("novel": the video alone says what
comes next), with the novel prefixes' own rates, and of the episodes that did every task, the share that did
them in the demanded order and in another, training, order (:func:`wldm.analyze.orders.whole_orders`).
"""

from __future__ import annotations

import argparse
import json

from wldm.analyze.orders import (
    begins_one_of,
    by_first_task,
    by_prefix,
    by_task_in_order,
    first_completion_position,
    missed_turns,
    novel_prefixes,
    second_task_choices,
    whole_orders,
)
from wldm.reproduce.report import spread


def rate(tally: dict) -> str:
    return f"{tally['done']}/{tally['attempts']}" + (f" ({tally['rate']:.2f})" if tally["attempts"] else "")


def row(label: str, paths: list[str], first_position: bool = False, seen: list[str] | None = None,
        missed: bool = False, second: bool = False) -> str:
    """One markdown row for the evaluations in ``paths`` (one per seed); ``seen``: the training orders."""
    ordered, sets, episodes = [], [], []
    for path in paths:
        with open(path) as f:
            results = json.load(f)
        ordered.append(results["summary"]["ordered_mean"])
        sets.append(results["summary"]["set_mean"])
        episodes += results["episodes"]
    first = ", ".join(f"{k} {v['first_done']:.2f} ({v['episodes']})" for k, v in by_first_task(episodes).items())
    turns = ", ".join(f"{k} {v['done']}/{v['attempts']}" for k, v in by_task_in_order(episodes).items())
    per_seed = " / ".join(f"{v:.2f}" for v in ordered)
    line = f"| {label} | {spread(ordered)} | {per_seed} | {spread(sets)} | {first} | {turns} |"
    if first_position:
        places = first_completion_position(episodes)
        line += " " + "; ".join(f"{k}: " + " ".join(f"{p} {v[p]:.2f}" for p in v if p != "episodes" and v[p])
                                for k, v in places.items()) + " |"
    if second:
        c = second_task_choices(episodes)
        line += (f" {c['first_done']}/{c['episodes']}: the demanded second {c['right_second']}, another "
                 f"{c['other_second']}, nothing more {c['nothing_more']} |")
    if missed:
        line += " " + ", ".join(f"{k} {v['other_demanded']}/{v['outside']}/{v['nothing']}"
                                for k, v in missed_turns(episodes).items()) + " |"
    if seen is not None:
        prefixes = by_prefix(episodes)
        pooled = novel_prefixes(prefixes, seen)
        novel = ", ".join(f"{p} {rate(t)}" for p, t in prefixes.items() if not begins_one_of(p, seen))
        whole = whole_orders(episodes, seen)
        complete, demanded, other = (sum(v[k] for v in whole.values()) for k in ("complete", "demanded", "other_seen"))
        share = (lambda k: f"{k / complete:.2f}") if complete else (lambda k: "-")
        line += (f" {rate(pooled['seen'])} | {rate(pooled['novel'])} | {novel} | {complete}: demanded {share(demanded)},"
                 f" another training order {share(other)}; " + ", ".join(
                     f"{k} {v['demanded']}/{v['other_seen']}/{v['complete']}" for k, v in whole.items()) + " |")
    return line


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="wldm analyze turns", description=__doc__.splitlines()[0])
    parser.add_argument("rows", nargs="+", metavar="LABEL=FILE[,FILE...]")
    parser.add_argument("--first-position", action="store_true",
                        help="add where in the demanded order each episode's first completed task stands")
    parser.add_argument("--missed", action="store_true",
                        help="add, per task, what its missed turns completed next: another demanded task / one "
                             "outside the demanded ones / nothing")
    parser.add_argument("--second", action="store_true",
                        help="add what the episodes that did the demanded first task did next")
    parser.add_argument("--seen", metavar="FILE", help="an evaluation on the training combinations: its combinations "
                                                        "are the training orders; adds the steps by seen/novel prefix")
    args = parser.parse_args(argv)
    seen = None
    if args.seen:
        with open(args.seen) as f:
            seen = list(json.load(f)["combos"])
    extra = " place of the first completed task in the order, by demanded first task |" if args.first_position else ""
    extra += " did the first task: then the demanded second / another / nothing |" if args.second else ""
    extra += (" missed turns, by what came next: another demanded task / outside / nothing |"
              if args.missed else "")
    extra += (" steps after a prefix of a training order | steps after a novel prefix | each novel prefix "
              "| episodes that did every task: in the demanded order, in another training order (per order: "
              "demanded/other training/all) |" if seen is not None else "")
    print("| row | ordered, mean ± std over seeds | per seed | set | first task done first, by demanded first task "
          "| done once its turn came |" + extra)
    print("|---|---|---|---|---|---|" + "---|" * extra.count("|"))
    for arg in args.rows:
        label, sep, files = arg.rpartition("=")  # the last "=": labels such as "a1=0.01" keep theirs
        if not sep or not label or not files:
            parser.error(f"expected LABEL=FILE[,FILE...], got {arg!r}")
        print(row(label, files.split(","), args.first_position, seen, args.missed, args.second))
    return 0
