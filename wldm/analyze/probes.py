"""What does ``h_v`` say of the order? ``wldm analyze probes DATA CKPT... [--split test] [--demos N] [--fit-on-train] [--per-task]``.

Prints, per checkpoint, :func:`wldm.eval.diagnostics.probe` for the current, the next and the previous
task of the demonstrated order: a linear probe's accuracy from ``h_v`` (the mean, each step conditioned on
its own demonstration's video) and from the state alone, on half of the split's demonstrations after
fitting on the other half (``N`` of them, spread over the split's orders). On held-out orders the next
task is what the video alone can tell. ``--fit-on-train`` fits the probes on ``N`` demonstrations of the
training orders instead and scores them on the split's: whether ``h_v`` holds the next task of a new
order where a reader trained on the training orders (as the action head is) finds it. ``--per-task``
also prints the current task's probe accuracy on the steps of each true task.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch


def representations_of(parts, split, demos: int | None) -> dict:
    """:func:`wldm.eval.diagnostics.representations` of ``parts``' encoder on ``demos`` of ``split``."""
    from wldm.eval.diagnostics import representations

    cfg = parts.config
    return representations(parts.encoder.module.eval(), split, window=cfg.window, video_frames=cfg.video_frames,
                           frames=cfg.frames, max_demos=demos)


def main(argv: list[str] | None = None) -> int:
    from wldm.checkpoint import load_checkpoint, parts_from_checkpoint
    from wldm.data import load_dataset
    from wldm.envs.tasks import get_suite
    from wldm.eval.diagnostics import probe

    parser = argparse.ArgumentParser(prog="wldm analyze probes", description=__doc__.splitlines()[0])
    parser.add_argument("data", type=Path)
    parser.add_argument("checkpoints", type=Path, nargs="+")
    parser.add_argument("--split", choices=("test", "train"), default="test")
    parser.add_argument("--demos", type=int, default=None, help="demonstrations probed, spread over the orders")
    parser.add_argument("--fit-on-train", action="store_true", help="fit on the training orders, score on --split")
    parser.add_argument("--per-task", action="store_true", help="also the current task's accuracy per true task")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    data = load_dataset(args.data)
    split = data.test if args.split == "test" else data.train
    print(f"{args.split} split, {args.demos or 'all'} demonstrations"
          + ("; probes fitted on as many of the training split's" if args.fit_on_train else ""))
    print("| checkpoint | current: h_v / state | next: h_v / state | previous: h_v / state | next, majority |")
    print("|---|---|---|---|---|")
    for ckpt in args.checkpoints:
        parts = parts_from_checkpoint(load_checkpoint(ckpt))
        reps = representations_of(parts, split, args.demos)
        fit = representations_of(parts, data.train, args.demos) if args.fit_on_train else None
        probes = {(target, f): probe(reps, target, features=f, fit=fit)
                  for target in ("current", "next", "previous") for f in ("h", "observation")}
        cells = [f"{probes[t, 'h']['accuracy']:.2f} / {probes[t, 'observation']['accuracy']:.2f}"
                 for t in ("current", "next", "previous")]
        print(f"| {ckpt} | " + " | ".join(cells) + f" | {probes['next', 'h']['majority']:.2f} |")
        if args.per_task:
            letters = get_suite(data.suite).letters
            for f in ("h", "observation"):
                per = probes["current", f]["per_class"]
                print(f"  current task per true task ({'h_v' if f == 'h' else 'state'}): "
                      + ", ".join(f"{letters[c]} {acc:.2f}" for c, acc in per.items()))
    return 0
