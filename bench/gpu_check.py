"""Everything a GPU user runs first, in one command that prints one table (a check, and the timed step).

    .venv/bin/python bench/gpu_check.py [--device cuda] [--methods wldm vbet ...] [--steps 20] [--dataset DIR]

For every method, in fp32 and in bf16 (``precision=bf16``, autocast): ``wldm train`` for ``--steps``
optimizer steps on ``--device`` at the paper's Meta-World model size (its steps per second, from the
run's ``progress.json``); the checkpoint it saved there loaded back on the CPU, with its weights
compared to the device's; and one evaluation episode of the policy on the device (the evaluation
loop's placement of envs, storage and policy) and one on the CPU. A row that fails shows its error
and the others still run; the exit status is 1 if any failed. Without ``--dataset`` a tiny Meta-World
collection (2 orders x 1 demonstration) is made first. ``--device cpu`` runs the same on the CPU.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
import traceback
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_common import PAPER_SIZE, machine  # noqa: E402

METHODS = ["wldm", "vbet", "vdt", "vima", "vip"]


def train_row(method: str, precision: str, device: str, data: Path, out: Path, steps: int) -> dict:
    """Trains ``steps`` steps; returns its speed and the run directory."""
    from wldm.config import load_config
    from wldm.train import train

    cfg = load_config("train", ["experiment=mw", f"method={method}", f"dataset={data}", f"out_dir={out}",
                                f"device={device}", f"precision={precision}", f"max_steps={steps}", *PAPER_SIZE,
                                "batch_size=32", "log.progress=false", "log.wandb=false", "threads=1"])
    run = train(cfg)
    progress = json.loads((run / "progress.json").read_text())
    return {"run": run, "steps_per_s": progress["steps_per_s"]}


def reload_on_cpu(run: Path, device: str) -> bool:
    """The device's checkpoint read on the CPU: every weight equal to the device's own copy."""
    import torch

    from wldm.checkpoint import load_checkpoint, parts_from_checkpoint

    state = load_checkpoint(run / "last.pt")  # map_location="cpu"
    parts = parts_from_checkpoint(state)
    on_device = parts_from_checkpoint(state).modules().to(device)
    return all(torch.equal(a.detach().cpu(), b.detach().cpu())
               for a, b in zip(parts.modules().state_dict().values(), on_device.state_dict().values()))


def one_episode(run: Path, data, device: str) -> tuple[float, float]:
    """One held-out episode of the checkpoint's policy on ``device``: its ordered count and seconds."""
    from wldm.checkpoint import load_checkpoint, parts_from_checkpoint
    from wldm.eval import evaluate

    parts = parts_from_checkpoint(load_checkpoint(run / "last.pt"))
    parts.modules().to(device)
    start = time.perf_counter()
    report = evaluate(parts.policy(), data, combos=data.test.combos[:1], videos_per_combo=1, runs_per_video=1,
                      max_episode_steps=50,
                      video_frames=parts.config.video_frames, progress=False)
    return report.summary()["ordered_mean"], time.perf_counter() - start


def tiny_dataset(root: Path) -> Path:
    from wldm.data.collect import CollectConfig, collect

    return collect(CollectConfig(combos=["ODWB", "DOWB"], demos_per_combo=1, workers=1, n_clusters=8),
                   root / "mw", progress=False)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cuda")
    parser.add_argument("--methods", nargs="+", default=METHODS)
    parser.add_argument("--precisions", nargs="+", default=["fp32", "bf16"])
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--dataset", type=Path, default=None)
    args = parser.parse_args(argv)
    import torch

    import wldm  # noqa: F401  (headless GL before mujoco)
    from wldm.data import load_dataset

    if args.device.startswith("cuda") and not torch.cuda.is_available():
        print(f"no CUDA device here (torch {torch.__version__}); run with --device cpu to check the same on the CPU")
        return 1
    name = torch.cuda.get_device_name() if args.device.startswith("cuda") else "CPU"
    print(f"{machine()}; device {args.device} ({name}); {args.steps} steps per row at the paper's size, batch 32\n")
    print("| method | precision | steps/s | checkpoint on the CPU | episode on the device | episode on the CPU | error |")
    print("|---|---|---|---|---|---|---|")
    failed = False
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        data_dir = args.dataset or tiny_dataset(root)
        data = load_dataset(data_dir)
        for method in args.methods:
            for precision in args.precisions:
                cells = ["", "", "", ""]
                error = ""
                try:
                    row = train_row(method, precision, args.device, data_dir, root / f"{method}-{precision}", args.steps)
                    cells[0] = f"{row['steps_per_s']:.1f}"
                    cells[1] = "same weights" if reload_on_cpu(row["run"], args.device) else "DIFFERENT"
                    for k, device in ((2, args.device), (3, "cpu")):
                        ordered, seconds = one_episode(row["run"], data, device)
                        cells[k] = f"ok ({ordered:.0f} tasks, {seconds:.1f} s)"
                except Exception as e:  # each row is its own check: report it and go on
                    failed = True
                    error = f"{type(e).__name__}: {str(e).splitlines()[0][:120]}"
                    traceback.print_exc(file=sys.stderr)
                failed |= cells[1] == "DIFFERENT"
                print(f"| {method} | {precision} | " + " | ".join(cells) + f" | {error} |", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
