"""Training-step speed at the paper's Meta-World size, against a plain-PyTorch WL-DM (benchmark, not a test).

    .venv/bin/python bench/train_speed.py [--batch 64] [--rounds 5] [--steps 2] [--per-video 4 8]
        [--compile] [--bf16 [--batches 40]] [--methods wldm vbet ...] [--dataset data/mw] [--threads 1 --clock cpu]
        [--out bench/RESULTS-train.md]

On a machine shared with other jobs, ``--threads 1 --clock cpu`` (this process's CPU
time on one thread) gives ratios that other loads hardly move.

Tables, every number measured in this run:

1. *Methods*: for wldm, vbet, vdt, vima, vip (6 layers, 6 heads, hidden 120, window 20,
   64 video frames, future segment of up to 41 frames), forward + backward + AdamW of
   the TorchRL loss module: ms/step, samples/s, FLOPs of the step as executed (torch's
   ``FlopCounterMode``) and FLOP/s as a share of this machine's fp32 matmul peak,
   measured first; eager and (``--compile``) torch.compile.
2. *WL-DM against the plain reference* (``bench/plain_wldm.py``: the same networks and
   loss in plain tensors, every token through every block): the reference first
   checks that it computes the same loss as ``WLDMLoss`` for the same weights, batch
   and seed (asserted), then both train side by side, interleaved in rounds so the
   load of a shared machine hits both alike; the table gives the best and median
   round, and the speedup of each variant over the reference; their FLOP/s are the
   reference's FLOPs over each variant's time (work skipped is not counted as done).

3. (``--bf16``) *WL-DM on batches that change every step*: each round steps through
   ``--batches`` batches it has not seen before (shapes oneDNN has no kernel for yet, as
   in training), bfloat16 with and without ``Packing``'s row buckets, against one batch
   repeated and against float32.

The batch: windows like ``WindowSampler``'s (future length ``L ~ U[20, 40]``, skill
horizon ``M ~ U[1, 10]``), ``per_video`` windows per demonstration (``("demo", "id")``);
``--dataset`` draws them from a dataset on disk instead.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "bench")]  # this checkout's wldm, and plain_wldm

from plain_wldm import ModulesPlainLoss, PlainWLDM, plain_inputs  # noqa: E402
from tensordict import TensorDict  # noqa: E402

from bench_common import build_method  # noqa: E402
from wldm.data import ActionKMeans  # noqa: E402

METHODS = ["wldm", "vbet", "vdt", "vima", "vip"]  # configs/method/*.yaml
SIZE = dict(hidden=120, layers=6, heads=6)  # the plain reference's (bench_common.PAPER_SIZE)


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        names = [line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo") if line.startswith("model name")]
        cpu = f"{names[0]} ({len(names)} logical CPUs)"
    except (OSError, IndexError):
        pass
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return (f"{cpu}; torch {torch.__version__}, {torch.get_num_threads()} threads; "
            f"load average at start {load:.1f} (a shared machine: compare numbers of one run only)")


CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}
CLOCK = time.perf_counter


def matmul_peak(n: int = 2048, reps: int = 8, dtype: torch.dtype = torch.float32) -> float:
    """Best-of ``n x n`` matmul FLOP/s in ``dtype`` (timed by ``CLOCK``, as the steps)."""
    a, b = torch.randn(n, n, dtype=dtype), torch.randn(n, n, dtype=dtype)
    a @ b
    best = 0.0
    for _ in range(reps):
        t = CLOCK()
        a @ b
        best = max(best, 2 * n**3 / max(CLOCK() - t, 1e-9))
    return best


def synthetic_batch(B: int, per_video: int = 1, W: int = 20, Lv: int = 64, F: int = 41, M: int = 10, obs: int = 20,
                    act: int = 4, K: int = 32, seed: int = 0) -> TensorDict:
    """Windows shaped like the sampler's; ``per_video`` consecutive rows share a demonstration video."""
    g = torch.Generator().manual_seed(seed)
    video_id = torch.arange(B) // per_video
    video = torch.randn(int(video_id.max()) + 1, Lv, obs, generator=g)[video_id]
    L = torch.randint(20, F, (B,), generator=g)
    m = torch.randint(1, M + 1, (B,), generator=g)
    f_mask = torch.arange(F)[None] <= L[:, None]
    s_mask = torch.arange(M)[None] < m[:, None]
    return TensorDict(
        {
            "observation": torch.randn(B, W, obs, generator=g),
            "action": torch.rand(B, W, act, generator=g) * 2 - 1,
            "mask": torch.ones(B, W, dtype=torch.bool),
            "demo": {"video": video, "mask": torch.ones(B, Lv, dtype=torch.bool), "id": video_id},
            "future": {"video": torch.randn(B, F, obs, generator=g) * f_mask[..., None], "mask": f_mask},
            "skill": {"target": torch.randint(K, (B, M), generator=g).masked_fill(~s_mask, -100), "target_mask": s_mask},
            "meta": {"episode": video_id},
        },
        [B],
    )


def dataset_batch(path: str, B: int, per_video: int, seed: int = 0, n: int = 1):
    """The first batch of an epoch of ``path``'s sampler and the k-means (``n > 1``: a list of its first ``n``)."""
    from itertools import islice

    from wldm.data import load_dataset

    data = load_dataset(path)
    batches = list(islice(data.train.sampler(B, seed=seed, per_video=per_video).iter_epoch(0), n))
    return (batches[0] if n == 1 else batches), data.kmeans


def build(method: str, kmeans: ActionKMeans, obs_dim: int = 20):
    """``(loss, parts)`` of ``method`` as ``wldm train`` builds it (``bench_common.build_method``)."""
    parts, loss = build_method(method, kmeans, obs_dim)
    return loss, parts


def loss_step(fn, params, batch, fused: bool = False, bf16: bool = False, bucket: int | None = None):
    """One optimizer step of ``fn``; ``bf16``: its forward under bfloat16 autocast (as ``wldm train precision=bf16``).

    ``batch``: a TensorDict, or a list of them taken in turn (shapes change from step to step, as in
    training); ``bucket``: :data:`wldm.modules.attention.PACK_BUCKET` during the step (``None``: as it is)."""
    from itertools import cycle

    from wldm.modules import attention

    opt = torch.optim.AdamW(params, lr=3e-4, fused=fused)
    batches = cycle(batch if isinstance(batch, list) else [batch])

    def step():
        default = attention.PACK_BUCKET
        attention.PACK_BUCKET = default if bucket is None else bucket
        try:
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
                out = fn(next(batches))
        finally:
            attention.PACK_BUCKET = default
        total = sum(v for k, v in out.items() if k.startswith("loss_"))
        opt.zero_grad(set_to_none=True)
        total.backward()
        opt.step()

    return step


def future_rows(batch: TensorDict) -> int:
    """Valid future-segment tokens of ``batch``: the rows the prior's per-token layers run on."""
    return int(batch["future", "mask"].sum())


def plain_step(model: PlainWLDM, batch, alpha1: float, alpha2: float):
    opt = torch.optim.AdamW(model.parameters(), lr=3e-4)
    inputs = plain_inputs(batch)

    def step():
        out = model(*inputs, alpha1=alpha1, alpha2=alpha2)
        total = sum(out.values())
        opt.zero_grad(set_to_none=True)
        total.backward()
        opt.step()

    return step


def count_flops(step) -> float:
    from torch.utils.flop_counter import FlopCounterMode

    with FlopCounterMode(display=False) as counter:
        step()
    return counter.get_total_flops()


def race(steps: dict, rounds: int, n: int, warmup: int = 2) -> dict[str, list[float]]:
    """Seconds per step of each callable (by ``CLOCK``), interleaved: ``rounds`` rounds of ``n`` steps each,
    after ``warmup`` steps of each (and compiling)."""
    for f in steps.values():
        for _ in range(warmup):
            f()
    times = {name: [] for name in steps}
    for _ in range(rounds):
        for name, f in steps.items():
            t = CLOCK()
            for _ in range(n):
                f()
            times[name].append((CLOCK() - t) / n)
    return times


def check_reference(kmeans: ActionKMeans, batch: TensorDict) -> tuple[float, float]:
    """Same weights, batch and seed: the plain reference's loss equals ``WLDMLoss``'s (asserted)."""
    loss, parts = build("wldm", kmeans, batch["observation"].shape[-1])
    ref = PlainWLDM(kmeans.centers, obs_dim=batch["observation"].shape[-1], **SIZE)
    ref.load_from_parts(parts.modules().state_dict())
    torch.manual_seed(0)
    a = loss(batch)
    torch.manual_seed(0)
    b = ref(*plain_inputs(batch), alpha1=loss.alpha1, alpha2=loss.alpha2)
    ta = sum(v for k, v in a.items() if k.startswith("loss_"))
    tb = sum(b.values())
    for k in b:
        torch.testing.assert_close(a[k], b[k], rtol=1e-4, atol=1e-5, msg=k)
    return ta.item(), tb.item()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--per-video", type=int, nargs="+", default=[4, 8],
                        help="windows per demonstration in the fast WL-DM rows (the first also compiled)")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--steps", type=int, default=2, help="steps per round")
    parser.add_argument("--compile", action="store_true", help="also torch.compile (slow to compile on CPU)")
    parser.add_argument("--bf16", action="store_true", help="also bfloat16 autocast (`wldm train precision=bf16`)")
    parser.add_argument("--methods", nargs="*", default=METHODS, help=f"subset of {METHODS}")
    parser.add_argument("--batches", type=int, default=40,
                        help="with --bf16: steps per round of the changing-shapes table, each on a batch of its own")
    parser.add_argument("--dataset", default=None, help="draw the batch from this dataset instead of synthetic windows")
    parser.add_argument("--out", default=None, help="write the report (markdown) here too")
    parser.add_argument("--threads", type=int, default=None, help="torch intra-op threads (default: torch's)")
    parser.add_argument("--clock", choices=list(CLOCKS), default="wall",
                        help="wall time, or this process's CPU time (with --threads 1: robust to other loads)")
    args = parser.parse_args()
    global CLOCK
    CLOCK = CLOCKS[args.clock]
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    lines: list[str] = []

    def say(text: str = "") -> None:
        print(text, flush=True)
        lines.append(text)

    peak = matmul_peak()
    say("# Training speed (`bench/train_speed.py`)")
    say()
    peak_bf16 = f"; bf16: {matmul_peak(dtype=torch.bfloat16) / 1e9:.0f} GFLOP/s" if args.bf16 else ""
    say(f"Machine: {machine()}. fp32 matmul peak (2048^3, best of 8): **{peak / 1e9:.0f} GFLOP/s**{peak_bf16}.")
    cmd = "python bench/train_speed.py " + " ".join(sys.argv[1:])
    say(f"Command: `{cmd.strip()}`; batch {args.batch}, {args.rounds} rounds x {args.steps} steps, interleaved; "
        f"times are {'process CPU' if args.clock == 'cpu' else 'wall-clock'} seconds.")
    say()

    def make(per_video: int):
        if args.dataset:
            return dataset_batch(args.dataset, args.batch, per_video)
        return synthetic_batch(args.batch, per_video), ActionKMeans(torch.rand(32, 4, generator=torch.Generator().manual_seed(0)) * 2 - 1)

    plain_batch, kmeans = make(1)
    fast_batches = {k: make(k)[0] for k in args.per_video}
    K0 = args.per_video[0]
    fast_batch = fast_batches[K0]
    obs_dim = plain_batch["observation"].shape[-1]

    # -- 1. methods ---------------------------------------------------------------
    source = f"windows drawn from {args.dataset}" if args.dataset else "synthetic windows"
    say(f"## Methods (TorchRL loss modules; {source}, one window per demonstration)")
    say()
    say(f"| method | mode | ms/step (best) | ms/step (median) | samples/s | GFLOP/step | GFLOP/s | % of peak | "
        f"GFLOP/step, per_video={K0} (as `wldm train`) |")
    say("|---|---|---|---|---|---|---|---|---|")
    for method in args.methods:
        batch = plain_batch.exclude(("demo", "id"))
        steps, flops = {}, None
        for mode in ["eager"] + (["compile"] if args.compile else []) + (["bf16 autocast"] if args.bf16 else []):
            loss, _ = build(method, kmeans, obs_dim)
            fn = torch.compile(loss) if mode == "compile" else loss
            steps[mode] = loss_step(fn, loss.parameters(), batch, bf16=mode == "bf16 autocast")
            if flops is None:
                flops = count_flops(steps[mode])
                # the FLOPs of a training step as executed: windows grouped per video share its encoding
                flops_grouped = count_flops(loss_step(loss, loss.parameters(), fast_batch))
        times = race(steps, args.rounds, args.steps)
        for mode, ts in times.items():
            best, med = min(ts), statistics.median(ts)
            say(f"| {method} | {mode} | {best * 1e3:.0f} | {med * 1e3:.0f} | {args.batch / best:.0f} | {flops / 1e9:.1f} | "
                f"{flops / best / 1e9:.0f} | {100 * flops / best / peak:.0f}% | {flops_grouped / 1e9:.1f} |")
    say()

    # -- 2. WL-DM vs the plain reference -----------------------------------------------
    a, b = check_reference(kmeans, plain_batch)
    c, d = check_reference(kmeans, fast_batch)
    say("## WL-DM: TorchRL `WLDMLoss` vs the plain-PyTorch reference (`bench/plain_wldm.py`)")
    say()
    say(f"Same weights, batch, seed: total loss {a:.6f} (WLDMLoss) vs {b:.6f} (plain); with {K0} windows "
        f"per video {c:.6f} vs {d:.6f} (asserted equal per term).")
    say()
    loss, parts = build("wldm", kmeans, obs_dim)
    ref = PlainWLDM(kmeans.centers, obs_dim=obs_dim, **SIZE)
    ref.load_from_parts(parts.modules().state_dict())
    flops = count_flops(plain_step(ref, plain_batch, loss.alpha1, loss.alpha2))
    variants = {
        "plain reference, eager": plain_step(ref, plain_batch, loss.alpha1, loss.alpha2),
        "library modules on plain tensors, eager, per_video=1": plain_step(ModulesPlainLoss(parts), plain_batch,
                                                                           loss.alpha1, loss.alpha2),
        "WLDMLoss eager, per_video=1": loss_step(loss, loss.parameters(), plain_batch.exclude(("demo", "id"))),
        f"WLDMLoss eager, per_video={K0}": loss_step(loss, loss.parameters(), fast_batch),
    }
    for k, batch in fast_batches.items():
        variants[f"WLDMLoss eager, per_video={k}, fused AdamW (as `wldm train`)"] = loss_step(
            loss, loss.parameters(), batch, fused=True)
    if args.bf16:
        variants[f"WLDMLoss eager, per_video={K0}, fused AdamW, bf16 autocast (`precision=bf16`)"] = loss_step(
            loss, loss.parameters(), fast_batch, fused=True, bf16=True)
    if args.compile:
        compiled = torch.compile(loss)
        variants[f"WLDMLoss compiled, per_video={K0}, fused AdamW"] = loss_step(
            compiled, loss.parameters(), fast_batch, fused=True)
        ref_c = torch.compile(ref)
        variants["plain reference, compiled"] = plain_step(ref_c, plain_batch, loss.alpha1, loss.alpha2)
    times = race(variants, args.rounds, args.steps)
    base = min(times["plain reference, eager"])
    say("| variant | ms/step (best) | ms/step (median) | samples/s | speedup vs reference | reference GFLOP/s equivalent |")
    say("|---|---|---|---|---|---|")
    for name, ts in times.items():
        best, med = min(ts), statistics.median(ts)
        say(f"| {name} | {best * 1e3:.0f} | {med * 1e3:.0f} | {args.batch / best:.0f} | {base / best:.2f}x | "
            f"{flops / best / 1e9:.0f} ({100 * flops / best / peak:.0f}% of peak) |")
    say()
    over = min(times["WLDMLoss eager, per_video=1"]) / min(times["library modules on plain tensors, eager, per_video=1"]) - 1
    say(f"Reference step: {flops / 1e9:.1f} GFLOP (FlopCounterMode). Framework overhead (TensorDict batch, key "
        f"routing, LossModule; `WLDMLoss` vs the same modules driven with plain tensors): **{100 * over:+.1f}%**. "
        "The library's modules vs the reference: exact savings that need no batch change (the last block skips "
        "the video tokens' queries, padded future frames skip the per-token layers, additive attention biases); "
        "`per_video=K` adds one encoding per distinct demonstration video.")
    if args.bf16:  # -- 3. batches whose shapes change every step ---------------------------------
        n = args.batches * (args.rounds + 1)  # warm-up and every round take batches of their own
        if args.dataset:
            varying, _ = dataset_batch(args.dataset, args.batch, K0, n=n)
        else:
            varying = [synthetic_batch(args.batch, K0, seed=s) for s in range(n)]
        rows = {future_rows(b) for b in varying}
        say()
        say(f"## WL-DM on batches that change every step (as in training; `--batches {args.batches}`)")
        say()
        say(f"WLDMLoss, per_video={K0}, fused AdamW. Every variant steps through the same {n} batches in turn, each "
            f"round through {args.batches} it has not seen before, as in training; their future segments hold "
            f"{min(rows)}-{max(rows)} valid tokens in all ({len(rows)} distinct counts): the packed rows of the "
            "prior's per-token layers change from step to step. oneDNN builds a "
            "bfloat16 matmul kernel per shape and keeps only so many; `Packing` rounds the rows up to a multiple "
            "of `PACK_BUCKET` in low precision on CPU.")
        say()
        from wldm.modules.attention import PACK_BUCKET

        variants = {
            "bf16, one batch repeated": loss_step(loss, loss.parameters(), fast_batch, fused=True, bf16=True),
            "bf16, a new batch each step, rows as they come (bucket 1)": loss_step(
                loss, loss.parameters(), varying, fused=True, bf16=True, bucket=1),
            f"bf16, a new batch each step, rows bucketed ({PACK_BUCKET}, the default)": loss_step(
                loss, loss.parameters(), varying, fused=True, bf16=True),
            "fp32, a new batch each step (no bucketing in fp32)": loss_step(loss, loss.parameters(), varying, fused=True),
        }
        times = race(variants, args.rounds, args.batches, warmup=args.batches)
        say("| variant | ms/step (best) | ms/step (median) | samples/s |")
        say("|---|---|---|---|")
        for name, ts in times.items():
            best, med = min(ts), statistics.median(ts)
            say(f"| {name} | {best * 1e3:.0f} | {med * 1e3:.0f} | {args.batch / best:.0f} |")
    if args.out:
        Path(args.out).write_text("\n".join(lines) + "\n")
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
