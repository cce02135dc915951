"""Evaluation throughput (benchmark, not a test): the full success-count evaluation vs constant actions.

    .venv/bin/python bench/eval_speed.py [--dataset data/mw] [--envs 1 2 4 8] [--steps 300]
        [--repeats 3] [--backends batched serial] [--workers 1] [--out bench/RESULTS-eval.md]

For each env count ``N`` (one slot per combination: the held-out ones first, then
training ones), each env backend of :func:`wldm.eval.evaluate` and each worker count,
runs ``evaluate()`` twice per repeat, side by side: once with the small policy
(gpt 2 layers x 64, 32-frame videos, the ``check-wldm`` size) and once with a constant
zero action and no policy, through the same collector, envs and transforms. Each run is
``--batches`` collector batches of ``N x steps / batches`` frames; the table keeps the
best of ``--repeats`` (the machine is shared).

Two throughputs per run: *steady*, the env steps of batches 2..K over the time from the
first batch's arrival to the last one's (no process start-up, env construction, first
batch or shut-down: what a long evaluation runs at), and *total*, all steps over the
whole ``evaluate()`` call. With ``workers > 1`` the start-up (spawning the processes,
building their envs) is about a second, which lifts the total fraction of short runs
(both runs pay it), so the steady fraction is the figure to quote. The last columns split
a batch step: the constant-action stack's time (envs, transforms, collector) and one
call of the policy alone on a batch of ``N / workers`` (no env), so ``fraction`` ~
env / (env + policy); the policy caches the video per episode (``cache_video=True``,
the default), and the last column times the full forward of every call
(``cache_video=False``) for comparison.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout's wldm, not an installed one

import torch  # noqa: E402
from tensordict import TensorDictBase  # noqa: E402
from tensordict.nn import TensorDictModuleBase  # noqa: E402

import wldm  # noqa: E402,F401  (headless GL before torchrl/mujoco)
from bench_common import machine  # noqa: E402


class ConstantPolicy(TensorDictModuleBase):
    """Writes the same action (zeros by default) for every env: the no-policy baseline."""

    in_keys = ["observation"]
    out_keys = ["action"]

    def __init__(self, act_dim: int = 4, value: float = 0.0) -> None:
        super().__init__()
        self.act_dim, self.value = act_dim, value

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        tensordict.set("action", torch.full((*tensordict.batch_size, self.act_dim), self.value))
        return tensordict


def combos_for(n: int) -> list[str]:
    """The first ``n`` combinations (held-out ones first); more than 24 envs repeat them (see :func:`slots`)."""
    from wldm.envs.tasks import METAWORLD

    pool = list(METAWORLD.test_combos) + [c for c in METAWORLD.train_combos() if c not in METAWORLD.test_combos]
    return pool[: min(n, len(pool))]


def slots(n: int) -> tuple[list[str], int]:
    """``(combos, envs_per_combo)`` giving ``n`` envs: one per combination, several per combination past 24."""
    combos = combos_for(n)
    if n % len(combos):
        raise SystemExit(f"--envs {n}: more than {len(combos)} envs must be a multiple of {len(combos)}")
    return combos, n // len(combos)


def steps_per_s(policy, data, n: int, steps: int, backend: str, workers: int, batches: int) -> tuple[float, float]:
    """``(steady, total)`` env steps/s of one ``evaluate()`` of ``steps`` steps per slot (see the module doc)."""
    from wldm.eval import evaluate

    if batches < 2 or steps % batches:
        raise SystemExit(f"--steps {steps} must be a multiple of --batches {batches} (at least 2)")
    combos, per_combo = slots(n)
    per_batch = steps // batches
    report = evaluate(
        policy, data, combos=combos, videos_per_combo=1, runs_per_video=per_combo, envs_per_combo=per_combo,
        video_frames=32, max_episode_steps=steps, frames_per_batch=per_batch, backend=backend, workers=workers,
        progress=False,
    )
    arrivals = report.batch_seconds  # [batches]: one episode of `steps` per slot
    if len(arrivals) != batches:
        raise RuntimeError(f"expected {batches} collector batches, got {len(arrivals)}")
    steady = n * per_batch * (batches - 1) / (arrivals[-1] - arrivals[0])
    return steady, n * steps / report.seconds


def policy_ms(policy, n: int, calls: int = 200) -> float:
    """Milliseconds of one policy call on a batch of ``n`` (no env): the policy's own cost."""
    from tensordict import TensorDict

    td = TensorDict(
        {"observation": torch.randn(n, 20), "is_init": torch.zeros(n, 1, dtype=torch.bool),
         "demo": {"video": torch.randn(n, 32, 20), "mask": torch.ones(n, 32, dtype=torch.bool)}},
        [n],
    )
    with torch.inference_mode():
        for _ in range(20):
            policy(td)
        t = time.perf_counter()
        for _ in range(calls):
            policy(td)
    return (time.perf_counter() - t) / calls * 1e3


def sweep(data, env_counts, backends, workers_list, steps: int, repeats: int, batches: int) -> list[str]:
    from wldm.modules import make_policy

    torch.manual_seed(0)
    parts = make_policy("gpt", data, hidden=64, layers=2, heads=4, video_frames=32)
    lines = [
        "| backend | workers | envs | constant action steps/s, steady | policy (gpt 2x64) steps/s, steady "
        "| fraction, steady | fraction, total | ms / batch step, constant | ms / policy call alone "
        "| ms / policy call alone, full forward |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for backend in backends:
        for workers in workers_list:
            for n in env_counts:
                if workers > n:
                    continue
                const, pol, alone, alone_full = [], [], [], []
                for _ in range(repeats):  # interleaved, so both see the same machine load
                    const.append(steps_per_s(ConstantPolicy(), data, n, steps, backend, workers, batches))
                    pol.append(steps_per_s(parts.policy(), data, n, steps, backend, workers, batches))
                    alone.append(policy_ms(parts.policy(), n // workers))
                    alone_full.append(policy_ms(parts.policy(cache_video=False), n // workers))
                (c, c_total), (p, p_total) = (max(r[0] for r in const), max(r[1] for r in const)), (
                    max(r[0] for r in pol), max(r[1] for r in pol))
                line = (f"| {backend} | {workers} | {n} | {c:.0f} | {p:.0f} | {p / c:.2f} | {p_total / c_total:.2f} "
                        f"| {1e3 * n / c:.2f} | {min(alone):.2f} | {min(alone_full):.2f} |")
                print(line, flush=True)
                lines.append(line)
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", default="data/mw")
    parser.add_argument("--envs", type=int, nargs="*", default=[1, 2, 4, 8])
    parser.add_argument("--steps", type=int, default=1000, help="env steps per slot and run (one episode)")
    parser.add_argument("--batches", type=int, default=5, help="collector batches per run (steady: batches 2..K)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--backends", nargs="*", default=["batched", "serial"])
    parser.add_argument("--workers", type=int, nargs="*", default=[1])
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads (the policy's)")
    parser.add_argument("--out", default="bench/RESULTS-eval.md")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    from wldm.data import load_dataset

    data = load_dataset(args.dataset)
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    lines = sweep(data, args.envs, args.backends, args.workers, args.steps, args.repeats, args.batches)
    command = "python bench/eval_speed.py " + " ".join(sys.argv[1:])
    text = "\n".join(
        [
            "# Evaluation throughput",
            "",
            f"`{command}` on {machine()}, {time.strftime('%Y-%m-%d')}; "
            f"load average {load0:.1f} at the start, {os.getloadavg()[0]:.1f} at the end "
            f"({time.perf_counter() - t0:.0f} s; other jobs shared the machine, so the best of "
            f"{args.repeats} interleaved repeats is shown).",
            "",
            "Full `evaluate()` (collector, envs, transforms, success counts) with the policy vs the same",
            "stack with a constant zero action and no policy. `batched`: one `MultiTaskBatchEnv` (default);",
            "`serial`: `SerialEnv` of per-scene `GymWrapper` envs (the previous stack).",
            "Steady: batches 2..K of each run (no start-up, first batch, shut-down); total: the whole",
            "`evaluate()` call. The last columns split one batch step of a worker (N / workers envs): the",
            "constant-action stack's time, and one policy call alone on that batch (no env):",
            "fraction ~ env / (env + policy). The policy encodes the",
            "video once per episode (`cache_video=True`, the default); the last column is the full forward",
            "of window and video at every call (`cache_video=False`), for comparison.",
            "",
            *lines,
        ]
    ) + "\n"
    print(text)
    Path(args.out).write_text(text)


if __name__ == "__main__":
    main()
