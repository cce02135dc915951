"""Simulator-side speed (benchmark, not a test): composed scene vs single-task Meta-World, rendering, evaluation.

    .venv/bin/python bench/env_speed.py [--steps 2000] [--envs 1 2 4 8] [--out bench/RESULTS-env.md]

1. Composed drawer+door+button+window scene vs Meta-World's own ``drawer-close-v3``:
   env steps/s with a constant action, no rendering, side by side; and 64x64 frames/s.
2. Evaluation throughput: env steps/s of the success-count evaluation (policy + envs +
   transforms, batched over N envs in a SerialEnv) vs the same envs stepped with a
   constant action and no policy, for N in --envs (a bare env.step loop on the per-scene
   SerialEnv stack; bench/eval_speed.py measures the full evaluate() on every env backend).
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout's wldm, not an installed one

import numpy as np
import torch

import wldm  # noqa: F401


def gym_steps_per_s(env, steps: int) -> float:
    env.reset(seed=0)
    action = np.zeros(4, dtype=np.float32)
    t = time.perf_counter()
    n = 0
    while n < steps:
        _, _, term, trunc, _ = env.step(action)
        n += 1
        if term or trunc:
            env.reset()
    return n / (time.perf_counter() - t)


def scene_vs_single_task(steps: int) -> list[str]:
    import gymnasium as gym
    import metaworld  # noqa: F401

    from wldm.envs.metaworld_multi import MetaWorldMultiEnv

    warnings.filterwarnings("ignore")
    # both reset every 500 steps (Meta-World's episode length), resets included in the timing
    single = gym.make("Meta-World/MT1", env_name="drawer-close-v3", seed=0)
    multi = MetaWorldMultiEnv(max_episode_steps=500)
    s, m = gym_steps_per_s(single, steps), gym_steps_per_s(multi, steps)
    multi.reset(seed=0)
    multi.render_frame(None, 64, 64)
    t = time.perf_counter()
    for _ in range(200):
        multi.render_frame(None, 64, 64)
    fps = 200 / (time.perf_counter() - t)
    multi.close()
    return [
        "| env | steps/s (no rendering) |",
        "|---|---|",
        f"| Meta-World drawer-close-v3 | {s:.0f} |",
        f"| wldm composed scene (4 objects) | {m:.0f} |",
        f"| ratio composed / single | {m / s:.2f} |",
        "",
        f"RenderPixels-equivalent frames/s at 64x64 (camera wldm_front): {fps:.0f}",
    ]


def eval_throughput(env_counts: list[int], steps: int) -> list[str]:
    from torchrl.envs import SerialEnv

    from wldm.data import ActionKMeans
    from wldm.envs import make_env
    from wldm.modules import make_policy

    demo = (torch.randn(400, 20), torch.tensor([0, 1, 2, 3]))
    parts = make_policy("gpt", kmeans=ActionKMeans(torch.rand(32, 4) * 2 - 1), hidden=64, layers=2, heads=4,
                        video_frames=32)
    lines = ["| envs | constant action steps/s | policy (gpt 2x64) steps/s | fraction |", "|---|---|---|---|"]
    for n in env_counts:
        def make():
            return SerialEnv(n, [lambda: make_env(tasks="DOBW", demos=[demo], demo_frames=32, max_episode_steps=10**6)] * n)

        env = make()
        td = env.reset()
        td["action"] = torch.zeros(n, 4)
        t = time.perf_counter()
        for _ in range(steps // n):
            td = env.step(td)["next"]
            td["action"] = torch.zeros(n, 4)
        const = (steps // n) * n / (time.perf_counter() - t)
        env.close()
        env = make()
        policy = parts.policy()
        td = env.reset()
        t = time.perf_counter()
        for _ in range(steps // n):
            td = env.step(policy(td))["next"]
        pol = (steps // n) * n / (time.perf_counter() - t)
        env.close()
        lines.append(f"| {n} | {const:.0f} | {pol:.0f} | {pol / const:.2f} |")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--envs", type=int, nargs="*", default=[1, 2, 4, 8])
    parser.add_argument("--out", default="bench/RESULTS-env.md")
    args = parser.parse_args()
    torch.set_num_threads(1)
    head = [
        "# Simulator-side speed",
        "",
        f"`python bench/env_speed.py --steps {args.steps}` on {platform.machine()}, {torch.get_num_threads()} torch thread, "
        f"{len(__import__('os').sched_getaffinity(0))} cores, torch {torch.__version__}, {time.strftime('%Y-%m-%d')}.",
        "",
    ]
    body = scene_vs_single_task(args.steps) + [""] + eval_throughput(args.envs, args.steps)
    text = "\n".join(head + body) + "\n"
    print(text)
    with open(args.out, "w") as f:
        f.write(text)


if __name__ == "__main__":
    main()
