"""What ``h_v`` says the first task is, at the start of each held-out order's demonstrations.

    .venv/bin/python bench/first_task_reading.py CHECKPOINT [--steps 10] [--demos 60]

A linear probe of the current task is fitted on ``h_v`` (the encoder's mean) at every step of the training
orders' demonstrations (:func:`wldm.eval.diagnostics.representations`, :func:`~wldm.eval.diagnostics.probe`)
and read at the first ``--steps`` steps of every held-out demonstration, where the current task is the
order's first and the state does not yet show it: per held-out order, the share of those steps read as each
task. A policy that skips the video's first task (e.g. starts a ``BD..`` order with the drawer) and whose
``h_v`` reads that order's start as ``D`` acts on what its video representation says, not against it.
"""

from __future__ import annotations

import argparse
from collections import Counter

import numpy as np
import torch

from wldm.checkpoint import load_checkpoint, parts_from_checkpoint
from wldm.data import load_dataset
from wldm.envs.tasks import get_suite
from wldm.eval.diagnostics import demo_orders, representations


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint")
    parser.add_argument("--steps", type=int, default=10, help="first steps of each held-out demonstration read")
    parser.add_argument("--demos", type=int, default=60, help="training demonstrations the probe is fitted on")
    args = parser.parse_args()
    torch.set_num_threads(1)
    state = load_checkpoint(args.checkpoint)
    parts = parts_from_checkpoint(state)
    data = load_dataset(state["config"]["dataset"], split=state["config"].get("split"))
    letters = get_suite(data.suite).letters
    enc, cfg = parts.encoder.module.eval(), parts.config
    with torch.no_grad():
        train, test = (representations(enc, split, window=cfg.window, video_frames=cfg.video_frames,
                                       frames=cfg.frames, max_demos=n)
                       for split, n in ((data.train, args.demos), (data.test, None)))
    from sklearn.linear_model import LogisticRegression
    from sklearn.preprocessing import StandardScaler

    scaler = StandardScaler().fit(train["h"])
    clf = LogisticRegression(max_iter=2000).fit(scaler.transform(train["h"]), train["current"])
    start = test["t"] < args.steps
    read = clf.predict(scaler.transform(test["h"][start]))  # [n]
    orders = demo_orders(data.test)
    by_order: dict[str, Counter] = {}
    for episode, task in zip(test["episode"][start], read):
        by_order.setdefault(orders[int(episode)], Counter())[letters[int(task)]] += 1
    print(f"{args.checkpoint}: the current task read from h_v at steps 0-{args.steps - 1} of the held-out "
          f"demonstrations (probe fitted on {args.demos} training demonstrations, all steps)")
    print("| held-out order | read as (share of its first steps) |")
    print("|---|---|")
    for order, counts in sorted(by_order.items()):
        n = sum(counts.values())
        print(f"| {order} | " + ", ".join(f"{k} {v / n:.2f}" for k, v in counts.most_common()) + " |")
    fit = np.mean(clf.predict(scaler.transform(train["h"])) == train["current"])
    print(f"(probe accuracy on its own training steps: {fit:.2f})")


if __name__ == "__main__":
    main()
