"""Does ``h_v`` hold the first task at step 0, and does the action head act on it? ``python bench/first_step.py DATA CKPT... [--head-steps N]``.

Every Meta-World demonstration starts from one pose, so the first action depends on the video alone. Per
checkpoint this prints (1) a logistic-regression probe of the demonstration's first task from ``h_v``'s
mean at step 0 and from the action head's hidden layer there (:func:`wldm.eval.diagnostics.probe`:
fitted on half of the training demonstrations, scored on the other half; and fitted on the training
orders, scored on the held-out ones, with what it reads the held-out ``--task`` openings as), with the
distance between each pair of first tasks' mean ``h_v``;
(2) :func:`wldm.eval.diagnostics.opening_error` at step 0, pooled over the orders that open with
``--task`` (default ``B``, the button) and over the others. ``--head-steps N`` then trains the action head
alone (Adam at ``--lr``, gradients clipped at 1, batch 64) on samples of the frozen encoder's ``h_v`` over
uniformly drawn training windows with the method's BC (focal + ``offset_loss_scale`` x offset MSE at every
window position; the encoder's dropout on as in training, off with ``--encoder-eval``), and repeats (2) every
``--every`` steps: whether more training of the decoder mends it.
"""

from __future__ import annotations

import argparse
import itertools
from pathlib import Path

import numpy as np
import torch


def step0_features(parts, split) -> dict[str, np.ndarray]:
    """``h_v``'s mean and the action head's hidden layer at step 0 of every demonstration of ``split``, with its first task."""
    from wldm.data.windows import WindowSpec
    from wldm.eval.diagnostics import _last_step, _windows_at, demo_orders
    from wldm.modules.heads import decoder_input

    cfg = parts.config
    encoder, head = parts.encoder.module.eval(), parts.action_head.eval()
    sampler = split.sampler(1, spec=WindowSpec(window=cfg.window, video_frames=cfg.video_frames, frames=cfg.frames))
    demos = torch.arange(len(split))
    with torch.no_grad():
        loc, _, state = _last_step(encoder, head, _windows_at(split, sampler, demos, 0))  # [E, D]
        hidden = head.mlp[:-1](decoder_input(loc, state, head.state_dim))  # [E, hidden]: all but the output layer
    orders = np.array(demo_orders(split))  # [E]
    return {"h": loc.numpy(), "head": hidden.numpy(), "first": split.episodes["tasks"][:, 0].numpy(),
            "episode": demos.numpy(), "order": orders}


def pooled_step0(parts, split, task: int) -> str:
    """``opening_error`` at step 0, averaged over the orders opening with ``task`` and over the others."""
    from wldm.envs.tasks import get_suite
    from wldm.eval.diagnostics import opening_error

    letter = get_suite(split.suite_name).letters[task]
    per_order = opening_error(parts, split, steps=(0,))
    cells = []
    for name, keep in ((f"{letter} first", lambda o: o[0] == letter), ("others", lambda o: o[0] != letter)):
        group = [v for o, v in per_order.items() if keep(o)]
        if group:
            mean = {k: float(np.mean([v[k] for v in group])) for k in ("mse", "bin_probability", "bin_accuracy")}
            cells.append(f"{name} ({len(group)}): MSE {mean['mse']:.3f}, P(expert bin) {mean['bin_probability']:.2f}, "
                         f"argmax right {mean['bin_accuracy']:.2f}")
    orders = " ".join(f"{o} {v['mse']:.2f}" for o, v in per_order.items() if o[0] == letter)
    return " | ".join(cells) + f" | MSE per {letter}-first order: {orders}"


def read_as(result: dict, task: int, letters: str) -> str:
    """The classes a probe reads ``task``'s scored steps as, by share (``probe``'s ``read_as``)."""
    shares = sorted(result.get("read_as", {}).get(task, {}).items(), key=lambda kv: -kv[1])
    return " ".join(f"{letters[c]} {v:.2f}" for c, v in shares) or "none scored"


def train_head(parts, split, steps: int, lr: float, offset_loss_scale: float, focal_gamma: float,
               encoder_dropout: bool = True, seed: int = 0):
    """Yield ``(step, parts)`` after every optimizer step while training ``parts.action_head`` alone (see the
    module doc), with the checkpoint's own ``offset_loss_scale`` and ``focal_gamma``; ``encoder_dropout``: the
    frozen encoder runs in training mode (its dropout on, as when the method trained the head), else as evaluated."""
    from wldm.data.windows import WindowSpec

    cfg = parts.config
    encoder, head = parts.encoder.module.eval(), parts.action_head
    if head.state_dim:
        raise SystemExit("--head-steps trains a head that reads h_v alone (model.decoder_state: false)")
    spec = WindowSpec(window=cfg.window, video_frames=cfg.video_frames, frames=cfg.frames)
    sampler = split.sampler(64, spec=spec, seed=seed)
    batches = itertools.chain.from_iterable(sampler for _ in itertools.count())  # each pass its own epoch's order
    noise = torch.Generator().manual_seed(seed)
    torch.manual_seed(seed)  # the encoder's dropout draws from the global generator
    optimizer = torch.optim.Adam(head.parameters(), lr=lr)
    for step, b in zip(range(1, steps + 1), batches):
        encoder.train(encoder_dropout)
        with torch.no_grad():
            video = b["demo", "video"] if encoder.sees_video else None
            vmask = b["demo", "mask"] if encoder.sees_video else None
            loc, scale = encoder(b["observation"], b["mask"], video, vmask, b["action"])  # [B, W, D]
            h = loc + scale * torch.randn(loc.shape, generator=noise)
        head.train()
        logits, offsets = head(h)
        per_step, _ = head.loss(logits, offsets, b["action"], focal_gamma, offset_loss_scale)  # [B, W]
        valid = b["mask"].float()
        loss = (per_step * valid).sum() / valid.sum()
        optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(head.parameters(), 1.0)
        optimizer.step()
        head.eval()
        encoder.eval()
        yield step, parts


def main() -> None:
    from wldm.checkpoint import load_checkpoint, parts_from_checkpoint
    from wldm.data import load_dataset
    from wldm.envs.tasks import get_suite
    from wldm.eval.diagnostics import probe

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data", type=Path)
    parser.add_argument("checkpoints", type=Path, nargs="+")
    parser.add_argument("--task", default="B", help="the first task whose openings are pooled apart (a letter)")
    parser.add_argument("--head-steps", type=int, default=0)
    parser.add_argument("--every", type=int, default=1000)
    parser.add_argument("--lr", type=float, default=3e-4)
    parser.add_argument("--encoder-eval", action="store_true",
                        help="train the head on the encoder as evaluated (no dropout) instead of as it was trained")
    args = parser.parse_args()
    torch.set_num_threads(1)
    data = load_dataset(args.data)
    suite = get_suite(data.train.suite_name)
    if args.task not in suite.letters:
        raise SystemExit(f"--task must be one of the suite's letters {suite.letters!r}, got {args.task!r}")
    task = suite.letters.index(args.task)
    for ckpt in args.checkpoints:
        state = load_checkpoint(ckpt)
        parts, method = parts_from_checkpoint(state), state["config"]["method"]
        train, test = step0_features(parts, data.train), step0_features(parts, data.test)
        print(f"== {ckpt}")
        for features, name in (("h", "h_v"), ("head", "the head's hidden layer")):
            half = probe(train, "first", features=features)
            held = probe(test, "first", features=features, fit=train)
            print(f"first task from {name} at step 0: training demonstrations {half['accuracy']:.2f} "
                  f"({args.task} first {half['per_class'].get(task, float('nan')):.2f}); fitted on the training orders, "
                  f"held out {held['accuracy']:.2f} ({args.task} first {held['per_class'].get(task, float('nan')):.2f}, "
                  f"read as {read_as(held, task, suite.letters)})")
            for order in dict.fromkeys(o for o in test["order"] if o[0] == args.task):
                keep = test["order"] == order
                alone = probe({k: v[keep] for k, v in test.items()}, "first", features=features, fit=train)
                print(f"  held out {order}: read as {read_as(alone, task, suite.letters)}")
        means = {k: train["h"][train["first"] == k].mean(0) for k in np.unique(train["first"])}
        pairs = {suite.letters[i] + suite.letters[j]: float(np.linalg.norm(means[i] - means[j]))
                 for i, j in itertools.combinations(sorted(means), 2)}
        print("distance between the first tasks' mean h_v at step 0: " + ", ".join(f"{k} {v:.1f}" for k, v in pairs.items()))
        for name, split in (("training", data.train), ("held out", data.test)):
            print(f"step 0, {name}: {pooled_step0(parts, split, task)}")
        for step, trained in train_head(parts, data.train, args.head_steps, args.lr,
                                        float(method["offset_loss_scale"]), float(method["focal_gamma"]),
                                        encoder_dropout=not args.encoder_eval):
            if step % args.every == 0 or step == args.head_steps:
                for name, split in (("training", data.train), ("held out", data.test)):
                    print(f"head +{step} steps, step 0, {name}: {pooled_step0(trained, split, task)}", flush=True)


if __name__ == "__main__":
    main()
