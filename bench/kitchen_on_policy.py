"""Where does a Kitchen policy leave the expert? ``python bench/kitchen_on_policy.py DATA COMBO STEPS CKPT... [--split train]``.

Runs each checkpoint's policy (argmax bins) for ``STEPS`` steps on ``COMBO``, conditioned on the
first demonstration of it in ``DATA``'s held-out split (``--split train``: its training split), then feeds its states, in order, to a fresh
scripted expert of the same combination (DAgger-style relabelling: the expert's phase machine
follows the states it is shown) and prints the policy's squared action error against those labels
(mean over dimensions), averaged over blocks of 10 steps. An error that grows while the expert is
still in its first phase says the policy drifted off the states the data covers.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch


def on_policy_errors(checkpoint: Path, data_dir: Path, combo: str, steps: int, split: str = "test") -> np.ndarray:
    """``[T]`` squared action error of the policy against the expert's labels of its own states."""
    from wldm.checkpoint import load_checkpoint, parts_from_checkpoint
    from wldm.data import load_dataset
    from wldm.envs import make_env
    from wldm.envs.kitchen_expert import KitchenExpert
    from wldm.envs.tasks import KITCHEN

    data = load_dataset(data_dir)
    split = data.test if split == "test" else data.train
    index = next((i for i in range(len(split)) if KITCHEN.format(split.episodes["tasks"][i].tolist()) == combo), None)
    if index is None:
        raise ValueError(f"no demonstration of {combo} in the {split.name!r} split of {data_dir} "
                         f"(its combinations: {', '.join(split.combos)})")
    parts = parts_from_checkpoint(load_checkpoint(checkpoint))
    env = make_env(suite="kitchen", tasks=combo, seed=0, demos=[split.demo_videos(frames="state")[index]],
                   demo_frames=parts.config.video_frames, max_episode_steps=steps)
    policy = parts.policy()
    policy.reset()
    rollout = env.rollout(steps, policy, break_when_any_done=True)
    env.close()
    obs, act = rollout["observation"].numpy(), rollout["action"].numpy()  # [T, 59], [T, 9]
    completed = rollout["task_completed"].numpy()  # [T, 7]
    expert = KitchenExpert(combo, seed=0)
    errors = []
    for t in range(len(obs)):
        expert.act(obs[t], completed[t])
        errors.append(float(((act[t] - expert.label) ** 2).mean()))
    return np.array(errors)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data", type=Path)
    parser.add_argument("combo")
    parser.add_argument("steps", type=int)
    parser.add_argument("checkpoints", type=Path, nargs="+")
    parser.add_argument("--split", choices=("test", "train"), default="test", help="the split whose first demonstration of COMBO is shown")
    args = parser.parse_args()
    torch.set_num_threads(1)
    for ckpt in args.checkpoints:
        err = on_policy_errors(ckpt, args.data, args.combo, args.steps, args.split)
        blocks = err[: len(err) // 10 * 10].reshape(-1, 10).mean(1)
        print(f"{ckpt}: {' '.join(f'{e:.3f}' for e in blocks)}")


if __name__ == "__main__":
    main()
