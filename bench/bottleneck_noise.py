"""How much of ``h_v`` does the bottleneck's noise hide? ``python bench/bottleneck_noise.py DATA CKPT... [--split train]``.

Prints, per checkpoint and step, :func:`wldm.eval.diagnostics.bottleneck_noise` on the split's
demonstrations: the posterior's std of ``h_v``, how far apart ``loc`` sits for orders with different
first tasks and for demonstrations of one first task, and the action error acting on ``loc`` (as
evaluated) and on sampled ``h_v`` (as trained).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch


def main() -> None:
    from wldm.checkpoint import load_checkpoint, parts_from_checkpoint
    from wldm.data import load_dataset
    from wldm.eval.diagnostics import bottleneck_noise

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data", type=Path)
    parser.add_argument("checkpoints", type=Path, nargs="+")
    parser.add_argument("--split", choices=("test", "train"), default="train")
    parser.add_argument("--steps", type=int, nargs="+", default=[0, 20, 40])
    args = parser.parse_args()
    torch.set_num_threads(1)
    data = load_dataset(args.data)
    split = data.train if args.split == "train" else data.test
    print("| checkpoint | step | posterior std | first tasks apart | one first task apart | action error, loc | sampled |")
    print("|---|---|---|---|---|---|---|")
    for ckpt in args.checkpoints:
        noise = bottleneck_noise(parts_from_checkpoint(load_checkpoint(ckpt)), split, steps=tuple(args.steps))
        for t, row in noise.items():
            print(f"| {ckpt} | {t} | {row['scale']:.3f} | {row['between']:.3f} | {row['within']:.3f} | "
                  f"{row['mse_mean']:.4f} | {row['mse_sampled']:.4f} |")


if __name__ == "__main__":
    main()
