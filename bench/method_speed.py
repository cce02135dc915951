"""Training-step speed of each backbone at the paper's Meta-World size (benchmark, not a test).

    .venv/bin/python bench/method_speed.py [--batch 64] [--steps 5] [--compile]

For each method it times forward + backward + AdamW on a batch of windows (window 20,
64 state video frames, future segment of 41 frames), counts the step's FLOPs with
torch's FlopCounterMode, and reports samples/s and achieved FLOP/s as a fraction of
this machine's fp32 matmul peak, which it measures first.
"""

from __future__ import annotations

import argparse
import platform
import time

import torch

import wldm  # noqa: F401
from bench_common import build_method
from wldm.data import ActionKMeans


def matmul_peak(n: int = 2048, reps: int = 10) -> float:
    a, b = torch.randn(n, n), torch.randn(n, n)
    a @ b
    t = time.perf_counter()
    for _ in range(reps):
        a @ b
    return 2 * n**3 * reps / (time.perf_counter() - t)


def batch(B: int, W: int = 20, L: int = 64, F: int = 41, M: int = 10, obs: int = 20, act: int = 4, K: int = 32):
    from tensordict import TensorDict

    return TensorDict(
        {
            "observation": torch.randn(B, W, obs),
            "action": torch.rand(B, W, act) * 2 - 1,
            "mask": torch.ones(B, W, dtype=torch.bool),
            "demo": {"video": torch.randn(B, L, obs), "mask": torch.ones(B, L, dtype=torch.bool)},
            "future": {"video": torch.randn(B, F, obs), "mask": torch.ones(B, F, dtype=torch.bool)},
            "skill": {"target": torch.randint(K, (B, M)), "target_mask": torch.ones(B, M, dtype=torch.bool)},
            "meta": {"episode": torch.arange(B)},
        },
        [B],
    )


METHODS = ["wldm", "vbet", "vdt", "vima", "vip"]  # configs/method/*.yaml, each as `wldm train` builds it


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--steps", type=int, default=5)
    parser.add_argument("--compile", action="store_true", help="also time torch.compile'd losses")
    parser.add_argument("--methods", nargs="*", default=None, help=f"subset of {list(METHODS)}")
    args = parser.parse_args()
    torch.manual_seed(0)
    peak = matmul_peak()
    print(f"machine: {platform.processor() or platform.machine()}, {torch.get_num_threads()} threads, "
          f"torch {torch.__version__}; fp32 matmul peak {peak / 1e9:.0f} GFLOP/s")
    kmeans = ActionKMeans(torch.rand(32, 4) * 2 - 1)
    data = batch(args.batch)
    print("| method | mode | ms/step | samples/s | GFLOP/step | GFLOP/s | % of peak |")
    print("|---|---|---|---|---|---|---|")
    from torch.utils.flop_counter import FlopCounterMode

    for name in METHODS:
        if args.methods and not any(m in name for m in args.methods):
            continue
        modes = ["eager"] + (["compile"] if args.compile else [])
        for mode in modes:
            _, loss = build_method(name, kmeans)
            opt = torch.optim.AdamW(loss.parameters(), lr=3e-4)
            fn = torch.compile(loss) if mode == "compile" else loss

            def step():
                out = fn(data)
                total = sum(v for k, v in out.items() if k.startswith("loss_"))
                opt.zero_grad(set_to_none=True)
                total.backward()
                opt.step()

            step()
            step()
            with FlopCounterMode(display=False) as counter:
                step()
            flops = counter.get_total_flops()
            t = time.perf_counter()
            for _ in range(args.steps):
                step()
            dt = (time.perf_counter() - t) / args.steps
            print(f"| {name} | {mode} | {dt * 1e3:.0f} | {args.batch / dt:.0f} | {flops / 1e9:.1f} | "
                  f"{flops / dt / 1e9:.0f} | {100 * flops / dt / peak:.0f}% |")


if __name__ == "__main__":
    main()
