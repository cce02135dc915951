"""Where WL-DM's KL sits in ``h_v``: ``wldm analyze kl DATA CKPT... [--batches N]``.

For each WL-DM checkpoint, the KL of its posterior (video and window) to its prior (the future
segment, or the state for ``wldm_state_prior``) per dimension of ``h_v`` (``kl_per_dim`` of
:class:`wldm.objectives.WLDMLoss`), averaged over ``N`` training batches of the checkpoint's own
windows: the total, how many dimensions hold half and nine tenths of it, the largest and the median
dimension, and how many dimensions carry more than 0.1 nat ("active": information about the video
that the prior does not share).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch


@torch.no_grad()
def kl_profile(ckpt: Path, data, batches: int) -> torch.Tensor:
    """``[D]``: the mean KL per dimension of ``h_v`` over ``batches`` training batches."""
    from omegaconf import OmegaConf

    from wldm.checkpoint import load_checkpoint, parts_from_checkpoint
    from wldm.methods import build_loss
    from wldm.train import window_sampler

    from wldm.checkpoint import with_added_keys

    state = load_checkpoint(ckpt)
    cfg = OmegaConf.create(with_added_keys(state["config"]))
    if cfg.method.loss != "wldm":
        raise ValueError(f"{ckpt}: a {cfg.method.loss!r} checkpoint has no KL; expected a WL-DM one")
    parts = parts_from_checkpoint(state)
    loss = build_loss(cfg.method, parts).eval()
    total, n = None, 0
    for i, batch in enumerate(window_sampler(cfg, data).iter_epoch(0)):
        if i == batches:
            break
        per_dim = loss(batch)["kl_per_dim"]  # [D]
        total = per_dim if total is None else total + per_dim
        n += 1
    return total / n


def main(argv: list[str] | None = None) -> int:
    from wldm.data import load_dataset

    parser = argparse.ArgumentParser(prog="wldm analyze kl", description=__doc__.splitlines()[0])
    parser.add_argument("data", type=Path)
    parser.add_argument("checkpoints", type=Path, nargs="+")
    parser.add_argument("--batches", type=int, default=20)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    data = load_dataset(args.data)
    print("| checkpoint | KL (nats) | dims | dims for 50% / 90% | largest dim | median dim | active (> 0.1 nat) |")
    print("|---|---|---|---|---|---|---|")
    for ckpt in args.checkpoints:
        kl = kl_profile(ckpt, data, args.batches).sort(descending=True).values  # [D]
        share = kl.cumsum(0) / kl.sum()
        half, most = int((share < 0.5).sum()) + 1, int((share < 0.9).sum()) + 1
        print(f"| {ckpt} | {float(kl.sum()):.1f} | {kl.numel()} | {half} / {most} | {float(kl[0]):.2f} | "
              f"{float(kl.median()):.3f} | {int((kl > 0.1).sum())} |")
    return 0
