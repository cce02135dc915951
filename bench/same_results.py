"""Do two source trees train and act bit-identically? ``python bench/same_results.py OLD NEW``.

Each tree (a checkout, e.g. a ``git worktree`` at another commit) collects the same tiny dataset,
trains a small WL-DM for 40 steps and rolls the policy of OLD's checkpoint for 60 steps with
argmax and sampled bins, each in a process of its own with that tree first on ``PYTHONPATH``.
Prints whether the dataset hashes, the trained weights, the optimizer state and the actions are
equal to the bit. ``--old-args`` / ``--new-args``: the train overrides that name the method in
each tree (they changed: ``experiment=mw/wldm`` before, ``experiment=mw method=wldm`` after).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

TRAIN = """
import sys, torch
from pathlib import Path
from wldm.config import load_config
from wldm.data.collect import CollectConfig, collect
from wldm.train import train
out = Path(sys.argv[1])
torch.set_num_threads(1)
data = collect(CollectConfig(combos=["DOWB", "BODW", "ODWB"], demos_per_combo=1, workers=1, n_clusters=8),
               out / "data", progress=False)
train(load_config("train", [*sys.argv[2:], f"dataset={data}", f"out_dir={out / 'run'}", "model.hidden=32",
                            "model.layers=2", "model.heads=2", "windows.video_frames=16", "max_steps=40",
                            "log.wandb=false", "log.progress=false", "batch_size=32"]))
"""

ACT = """
import sys, torch
import wldm
from wldm.data import load_dataset
from wldm.envs import make_env
from wldm.train import load_checkpoint, parts_from_checkpoint
ckpt, data_dir, out = sys.argv[1:4]
torch.set_num_threads(1)
parts = parts_from_checkpoint(load_checkpoint(ckpt))
video = load_dataset(data_dir).test.demo_videos(frames="state", combo="ODWB")[0]
actions = {}
for sample in (False, True):
    env = make_env(tasks="ODWB", seed=3, demos=[video], demo_frames=16, max_episode_steps=60)
    torch.manual_seed(0)
    actions[sample] = env.rollout(60, parts.policy(sample=sample, seed=1))["action"]
torch.save(actions, out)
"""


def run(tree: Path, code: str, *args: str) -> None:
    env = os.environ | {"PYTHONPATH": str(tree)}
    subprocess.run([sys.executable, "-c", code, *args], env=env, check=True, cwd=tree)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("old", type=Path)
    parser.add_argument("new", type=Path)
    parser.add_argument("--old-args", default="experiment=mw method=wldm")
    parser.add_argument("--new-args", default="experiment=mw method=wldm")
    args = parser.parse_args()
    import torch

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        run(args.old.resolve(), TRAIN, str(tmp / "old"), *args.old_args.split())
        run(args.new.resolve(), TRAIN, str(tmp / "new"), *args.new_args.split())
        for name, tree in (("old", args.old), ("new", args.new)):  # the same checkpoint acted by each
            run(tree.resolve(), ACT, str(tmp / "old" / "run" / "last.pt"), str(tmp / name / "data"),
                str(tmp / f"{name}-actions.pt"))
        a, b = (torch.load(tmp / n / "run" / "last.pt", weights_only=True) for n in ("old", "new"))
        acts = [torch.load(tmp / f"{n}-actions.pt") for n in ("old", "new")]
        checks = {
            "dataset hash": a["dataset_hash"] == b["dataset_hash"],
            "weights after 40 steps": a["model"].keys() == b["model"].keys()
            and all(torch.equal(a["model"][k], b["model"][k]) for k in a["model"]),
            "optimizer state": all(torch.equal(x["exp_avg"], y["exp_avg"]) and torch.equal(x["exp_avg_sq"], y["exp_avg_sq"])
                                   for x, y in zip(a["optimizer"]["state"].values(), b["optimizer"]["state"].values())),
            "argmax actions (60 steps)": torch.equal(acts[0][False], acts[1][False]),
            "sampled actions (60 steps)": torch.equal(acts[0][True], acts[1][True]),
        }
    for what, same in checks.items():
        print(f"{what}: {'bit-identical' if same else 'DIFFERENT'}")
    return 0 if all(checks.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
