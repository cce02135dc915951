"""What does ``h_v`` say of the order? ``python bench/hv_probes.py DATA CKPT... [--split test] [--demos N]``.

Prints, per checkpoint, :func:`wldm.eval.diagnostics.probe` for the current, the next and the previous
task of the demonstrated order: a linear probe's accuracy from ``h_v`` (the mean, each step conditioned on
its own demonstration's video) and from the state alone, on half of the split's demonstrations after
fitting on the other half. On held-out orders the next task is what the video alone can tell.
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


def main() -> None:
    from wldm.checkpoint import load_checkpoint, parts_from_checkpoint
    from wldm.data import load_dataset
    from wldm.eval.diagnostics import probe, representations

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data", type=Path)
    parser.add_argument("checkpoints", type=Path, nargs="+")
    parser.add_argument("--split", choices=("test", "train"), default="test")
    parser.add_argument("--demos", type=int, default=None, help="demonstrations probed, spread over combinations")
    args = parser.parse_args()
    torch.set_num_threads(1)
    data = load_dataset(args.data)
    split = data.test if args.split == "test" else data.train
    demos = spread_demos(split, args.demos)
    sub = dataclasses.replace(split, episodes=split.episodes[torch.tensor(demos)].clone())
    print(f"{len(demos)} demonstrations of the {args.split} split, {len(set(map(tuple, sub.episodes['tasks'].tolist())))} orders")
    print("| checkpoint | current: h_v / state | next: h_v / state | previous: h_v / state | next, majority |")
    print("|---|---|---|---|---|")
    for ckpt in args.checkpoints:
        parts = parts_from_checkpoint(load_checkpoint(ckpt))
        cfg = parts.config
        reps = representations(parts.encoder.module.eval(), sub, window=cfg.window, video_frames=cfg.video_frames,
                               frames=cfg.frames)
        cells = []
        for target in ("current", "next", "previous"):
            h, s = probe(reps, target), probe(reps, target, features="observation")
            cells.append(f"{h['accuracy']:.2f} / {s['accuracy']:.2f}")
        majority = probe(reps, "next")["majority"]
        print(f"| {ckpt} | " + " | ".join(cells) + f" | {majority:.2f} |")
        del reps


if __name__ == "__main__":
    main()
