"""Memory and scale (benchmark, not a test): peak RSS of collection, training and evaluation, and
how time grows with the dataset size and the demo video length.

    .venv/bin/python bench/memory_scale.py [--dataset data/mw] [--work /tmp/wldm-memory]
        [--demos 1 2 4] [--video-frames 16 32 64] [--train-steps 4] [--eval-steps 100]
        [--out bench/RESULTS-memory.md]

Every measurement runs in a fresh subprocess (``--child JOB``), which reports its own
wall time and peak RSS (``getrusage(RUSAGE_SELF)``, plus ``RUSAGE_CHILDREN`` for the
worker processes it starts), so one job's memory never counts in another's.

Jobs:
- ``collect``: expert demonstrations of 3 combinations (2 train, 1 test) x ``N`` demos,
  one worker, into ``--work`` (the datasets of the scaling rows).
- ``train``: ``--train-steps`` optimizer steps of WL-DM at the default size (6 layers,
  6 heads, hidden 120, window 20, batch 64) on a dataset, with a given video length;
  reports load time, time per step (after one warm-up step) and the steps of an epoch.
- ``eval``: ``evaluate()`` of a default-size policy on the 7 held-out combinations
  (1 video x 1 run, ``--eval-steps`` steps each, 64-frame videos).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this checkout's wldm, not an installed one

COMBOS = ["DOWB", "BODW", "ODWB"]  # 2 training combinations, 1 held-out


def peak_rss_mib() -> float:
    """Peak RSS of this process and, separately counted, of its largest finished child (MiB)."""
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return max(own, kids) / 1024  # Linux: KiB


# ------------------------------------------------------------------ child jobs
def job_collect(demos: int, out: str) -> dict:
    from wldm.data.collect import CollectConfig, collect

    t = time.perf_counter()
    cfg = CollectConfig(combos=COMBOS, demos_per_combo=demos, workers=1, n_clusters=8)
    collect(cfg, Path(out), progress=False)
    return {"seconds": time.perf_counter() - t}


def job_train(dataset: str, video_frames: int, steps: int) -> dict:
    import torch

    from wldm.config import load_config
    from wldm.data import load_dataset
    from wldm.data.windows import WindowSpec
    from wldm.methods import build

    from omegaconf import OmegaConf

    torch.set_num_threads(1)
    torch.manual_seed(0)
    cfg = load_config("train", ["experiment=mw", "method=wldm", f"windows.video_frames={video_frames}"])
    t = time.perf_counter()
    data = load_dataset(dataset)
    load_s = time.perf_counter() - t
    parts, loss = build(cfg, data)
    optim = torch.optim.AdamW(loss.parameters(), lr=float(cfg.lr), weight_decay=float(cfg.weight_decay))
    spec = WindowSpec(frames="state", **OmegaConf.to_container(cfg.windows))
    sampler = data.train.sampler(int(cfg.batch_size), spec=spec, seed=0)
    it = iter(sampler)
    times = []
    for _ in range(steps + 1):  # the first step warms up (allocator, kernels)
        t = time.perf_counter()
        batch = next(it)
        losses = loss(batch)
        total = sum(v for k, v in losses.items() if k.startswith("loss_"))
        optim.zero_grad(set_to_none=True)
        total.backward()
        torch.nn.utils.clip_grad_norm_(loss.parameters(), float(cfg.grad_clip))
        optim.step()
        times.append(time.perf_counter() - t)
    step_s = sum(times[1:]) / max(len(times) - 1, 1)
    return {
        "load_s": load_s, "step_s": step_s, "steps_per_epoch": len(sampler), "epoch_s": step_s * len(sampler),
        "train_demos": len(data.train), "train_steps": int(data.train.episodes["length"].sum()),
        "params": sum(p.numel() for p in parts.modules().parameters()),
    }


def job_eval(dataset: str, steps: int) -> dict:
    import torch

    from wldm.data import load_dataset
    from wldm.eval import evaluate
    from wldm.modules import make_policy

    torch.set_num_threads(1)
    torch.manual_seed(0)
    data = load_dataset(dataset)
    parts = make_policy("gpt", data)  # default sizes: 6 x 6 x 120, window 20, 64-frame videos
    t = time.perf_counter()
    report = evaluate(parts.policy(), data, videos_per_combo=1, runs_per_video=1, max_episode_steps=steps,
                      video_frames=64, progress=False)
    frames = len(report.combos) * steps
    return {"seconds": time.perf_counter() - t, "loop_s": report.seconds, "steps_per_s": frames / report.seconds,
            "envs": len(report.combos)}


def child(argv: list[str]) -> None:
    import wldm  # noqa: F401  (headless GL before torchrl/mujoco)

    kind, *args = argv
    t = time.perf_counter()
    if kind == "collect":
        out = job_collect(int(args[0]), args[1])
    elif kind == "train":
        out = job_train(args[0], int(args[1]), int(args[2]))
    elif kind == "eval":
        out = job_eval(args[0], int(args[1]))
    else:
        raise SystemExit(f"unknown job {kind!r}")
    out["wall_s"] = time.perf_counter() - t
    out["peak_rss_mib"] = peak_rss_mib()
    print("RESULT " + json.dumps(out), flush=True)


def run_child(*args) -> dict:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", *map(str, args)]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    lines = [line for line in proc.stdout.splitlines() if line.startswith("RESULT ")]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f"{' '.join(map(str, args))} failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}")
    result = json.loads(lines[-1][len("RESULT "):])
    print(args[0], args[1:], result, flush=True)
    return result


# ------------------------------------------------------------------- the sweep
def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        return child(sys.argv[2:])
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", default="data/mw", help="the default-size dataset (training at video lengths, eval)")
    parser.add_argument("--work", default="/tmp/wldm-memory", help="where the scaling datasets are collected")
    parser.add_argument("--demos", type=int, nargs="*", default=[1, 2, 4])
    parser.add_argument("--video-frames", type=int, nargs="*", default=[16, 32, 64])
    parser.add_argument("--train-steps", type=int, default=4)
    parser.add_argument("--eval-steps", type=int, default=100)
    parser.add_argument("--out", default="bench/RESULTS-memory.md")
    args = parser.parse_args()
    import torch

    from bench_common import machine  # bench/ is on sys.path when run as a script

    torch.set_num_threads(1)  # as in every child job

    t0, load0 = time.perf_counter(), os.getloadavg()[0]
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    rows_data = []
    for n in args.demos:
        out = work / f"mw-{n}x"
        if (out / "meta.json").exists():
            import shutil

            shutil.rmtree(out)  # collection is timed: start from nothing
        c = run_child("collect", n, out)
        tr = run_child("train", out, 64, args.train_steps)
        rows_data.append((n, c, tr))
    rows_video = [(L, run_child("train", args.dataset, L, args.train_steps)) for L in args.video_frames]
    ev = run_child("eval", args.dataset, args.eval_steps)

    base = rows_data[0][2]
    lines = [
        "# Memory and scale",
        "",
        f"`python bench/memory_scale.py {' '.join(sys.argv[1:])}` on {machine()}, {time.strftime('%Y-%m-%d')}; "
        f"load average {load0:.1f} at the start, {os.getloadavg()[0]:.1f} at the end ({time.perf_counter() - t0:.0f} s). "
        "Each row is a fresh subprocess; peak RSS is its own (`getrusage`), worker processes counted apart.",
        "",
        "## Dataset size (3 combinations x N demos; training at the default size, 64-frame videos, batch 64)",
        "",
        "| demos per combo | collect s | collect peak RSS MiB | train demos | train steps (env) | load s | "
        "s / optimizer step | steps / epoch | s / epoch | epoch time vs 1x | train peak RSS MiB |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for n, c, tr in rows_data:
        lines.append(
            f"| {n} | {c['seconds']:.1f} | {c['peak_rss_mib']:.0f} | {tr['train_demos']} | {tr['train_steps']} | "
            f"{tr['load_s']:.2f} | {tr['step_s']:.3f} | {tr['steps_per_epoch']} | {tr['epoch_s']:.1f} | "
            f"{tr['epoch_s'] / base['epoch_s']:.2f} | {tr['peak_rss_mib']:.0f} |"
        )
    full = rows_video[-1][1]
    lines += [
        "",
        f"## Demo video length (training on `{args.dataset}`: {full['train_demos']} training demos, "
        f"{full['params'] / 1e6:.2f} M parameters)",
        "",
        "| video frames | s / optimizer step | vs 16 | steps / epoch | s / epoch | peak RSS MiB |",
        "|---|---|---|---|---|---|",
    ]
    for L, tr in rows_video:
        lines.append(
            f"| {L} | {tr['step_s']:.3f} | {tr['step_s'] / rows_video[0][1]['step_s']:.2f} | {tr['steps_per_epoch']} | "
            f"{tr['epoch_s']:.0f} | {tr['peak_rss_mib']:.0f} |"
        )
    lines += [
        "",
        "## Evaluation at the default size",
        "",
        f"`evaluate()` of a default-size gpt policy (6x6x120, 64-frame videos) on the {ev['envs']} held-out "
        f"combinations in one batched env, {args.eval_steps} steps each: {ev['steps_per_s']:.0f} env steps/s, "
        f"{ev['wall_s']:.1f} s in all (dataset load included), peak RSS {ev['peak_rss_mib']:.0f} MiB.",
        "",
    ]
    text = "\n".join(lines)
    print(text)
    Path(args.out).write_text(text)


if __name__ == "__main__":
    main()
