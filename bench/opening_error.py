"""Open-loop action error at the start of each order: ``python bench/opening_error.py DATA CKPT... [--split train] [--steps 80]``.

Prints, per checkpoint and demonstrated order, :func:`wldm.eval.diagnostics.opening_error`: the action
error (argmax bins, each demonstration with its own video) at the expert's states of the first
``--steps`` steps (every 4th), on the ``--split`` demonstrations, acting on ``h_v``'s mean and on its
samples, with the posterior's std, and the head's probability of the expert's bin and how often its argmax
is that bin. ``--steps 1`` keeps step 0 alone, where Meta-World's demonstrations share one pose and only
the video tells the first task. On the training split, an order whose
opening errs far more than the others is one the policy has not learned from its own data.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch


def main() -> None:
    from wldm.checkpoint import load_checkpoint, parts_from_checkpoint
    from wldm.data import load_dataset
    from wldm.eval.diagnostics import opening_error

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data", type=Path)
    parser.add_argument("checkpoints", type=Path, nargs="+")
    parser.add_argument("--split", choices=("test", "train"), default="train")
    parser.add_argument("--steps", type=int, default=80, help="the first this many steps, every 4th (1: step 0)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    data = load_dataset(args.data)
    split = data.test if args.split == "test" else data.train
    results = {ckpt: opening_error(parts_from_checkpoint(load_checkpoint(ckpt)), split, tuple(range(0, args.steps, 4)))
               for ckpt in args.checkpoints}
    orders = list(next(iter(results.values())))
    print(f"{args.split} split: action MSE over the first {args.steps} steps (every 4th), per order")
    print("(each cell: MSE on h_v's mean, as evaluated / MSE on samples of h_v, as trained / the posterior's std"
          " / the head's probability of the expert's bin / its argmax is that bin)")
    print("| checkpoint | " + " | ".join(orders) + " |")
    print("|---|" + "---|" * len(orders))
    for ckpt, per_order in results.items():
        cells = [f"{v['mse']:.3f} / {v['mse_sampled']:.3f} / {v['scale']:.2f} / {v['bin_probability']:.2f} / "
                 f"{v['bin_accuracy']:.2f}" for v in (per_order[o] for o in orders)]
        print(f"| {ckpt} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
