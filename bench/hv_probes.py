"""What does ``h_v`` say of the order? ``python bench/hv_probes.py DATA CKPT... [--split test] [--demos N] [--fit-on-train]``.

Prints, per checkpoint, :func:`wldm.eval.diagnostics.probe` for the current, the next and the previous
task of the demonstrated order: a linear probe's accuracy from ``h_v`` (the mean, each step conditioned on
its own demonstration's video) and from the state alone, on half of the split's demonstrations after
fitting on the other half. On held-out orders the next task is what the video alone can tell.
``--fit-on-train`` fits the probes on the training orders' demonstrations instead and scores them on
every demonstration of ``--split test``: whether ``h_v`` holds the next task of a new order where a
reader trained on the training orders (as the action head is) finds it.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import torch


def spread_demos(split, n: int | None) -> list[int]:
    """``n`` demonstrations taken in turn from each combination of ``split`` (all of them if ``n`` is None)."""
    orders = [tuple(t.tolist()) for t in split.episodes["tasks"]]
    by_combo: dict[tuple, list[int]] = {}
    for e, order in enumerate(orders):
        by_combo.setdefault(order, []).append(e)
    turns = [e for group in zip(*by_combo.values()) for e in group]
    return turns if n is None else turns[:n]


def transfer_probe(fit: dict, score: dict, target: str, features: str = "h") -> float:
    """Accuracy on ``score``'s steps of a logistic-regression probe ``features -> target`` fitted on ``fit``'s."""
    from sklearn.linear_model import LogisticRegression
    from sklearn.preprocessing import StandardScaler

    tr, te = fit[target] >= 0, score[target] >= 0
    scaler = StandardScaler().fit(fit[features][tr])
    clf = LogisticRegression(max_iter=2000).fit(scaler.transform(fit[features][tr]), fit[target][tr])
    return float((clf.predict(scaler.transform(score[features][te])) == score[target][te]).mean())


def subset(split, n: int | None):
    return dataclasses.replace(split, episodes=split.episodes[torch.tensor(spread_demos(split, n))].clone())


def main() -> None:
    from wldm.checkpoint import load_checkpoint, parts_from_checkpoint
    from wldm.data import load_dataset
    from wldm.eval.diagnostics import probe, representations

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data", type=Path)
    parser.add_argument("checkpoints", type=Path, nargs="+")
    parser.add_argument("--split", choices=("test", "train"), default="test")
    parser.add_argument("--demos", type=int, default=None, help="demonstrations probed, spread over combinations")
    parser.add_argument("--fit-on-train", action="store_true", help="fit on the training orders, score on --split")
    args = parser.parse_args()
    torch.set_num_threads(1)
    data = load_dataset(args.data)
    sub = subset(data.test if args.split == "test" else data.train, args.demos)
    fit_sub = subset(data.train, args.demos) if args.fit_on_train else None
    print(f"{len(sub)} demonstrations of the {args.split} split, {len(set(map(tuple, sub.episodes['tasks'].tolist())))} orders"
          + (f"; probes fitted on {len(fit_sub)} of the training split's" if fit_sub is not None else ""))
    print("| checkpoint | current: h_v / state | next: h_v / state | previous: h_v / state | next, majority |")
    print("|---|---|---|---|---|")
    for ckpt in args.checkpoints:
        parts = parts_from_checkpoint(load_checkpoint(ckpt))
        cfg = parts.config
        def reps_of(split):
            return representations(parts.encoder.module.eval(), split, window=cfg.window,
                                   video_frames=cfg.video_frames, frames=cfg.frames)

        reps = reps_of(sub)
        fit = reps_of(fit_sub) if fit_sub is not None else None
        cells = []
        for target in ("current", "next", "previous"):
            if fit is None:
                h, s = probe(reps, target)["accuracy"], probe(reps, target, features="observation")["accuracy"]
            else:
                h, s = transfer_probe(fit, reps, target), transfer_probe(fit, reps, target, "observation")
            cells.append(f"{h:.2f} / {s:.2f}")
        majority = probe(reps, "next")["majority"]
        print(f"| {ckpt} | " + " | ".join(cells) + f" | {majority:.2f} |")
        del reps


if __name__ == "__main__":
    main()
