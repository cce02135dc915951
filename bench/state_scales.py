"""How large is each task's change in the raw state, next to the state's spread? ``python bench/state_scales.py DATA [--top K]``.

A state video frame is the raw observation unless ``model.standardise_obs=true``. A task whose object moves its
state dimensions by little next to the others' (Meta-World's button against the door) barely changes a raw
frame. Per task of the suite this prints, over the training demonstrations' segments where that task is the
current one, the ``--top`` dimensions that move most (median over segments of |last - first|, raw) with each one's
std over all training steps, and the task's own dimension (the one it moves most against the most any other task
moves it: its object) with that move raw and in standardised units (move / std).
"""

from __future__ import annotations

import argparse

import numpy as np
import torch


def segment_moves(split, task: int) -> np.ndarray:
    """[segments, obs_dim]: |observation at a segment's last step - at its first| for every segment of ``task`` in ``split``."""
    moves = []
    for i in range(len(split)):
        episode = split.episode(i)
        in_task = (episode["current_task"] == task).numpy().astype(np.int8)  # [T]
        edges = np.flatnonzero(np.diff(np.concatenate([[0], in_task, [0]])))  # each segment's start and end
        obs = episode["observation"]  # [T, obs_dim]
        moves += [(obs[stop - 1] - obs[start]).abs().numpy() for start, stop in zip(edges[::2], edges[1::2])]
    return np.stack(moves) if moves else np.zeros((0, split.steps["observation"].shape[1]), dtype=np.float32)


def main() -> None:
    from wldm.data.dataset import load_dataset
    from wldm.envs.tasks import get_suite

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data")
    parser.add_argument("--top", type=int, default=3)
    args = parser.parse_args()
    split = load_dataset(args.data, verify=False).train
    suite = get_suite(split.suite_name)
    _, std = split.observation_statistics()  # [obs_dim]
    std = std.numpy()
    print(f"{args.data}: {len(split)} training demonstrations, obs_dim {std.shape[0]}; "
          f"std over training steps: median {np.median(std):.3f}, min {std.min():.4f}, max {std.max():.3f}")
    medians = {}  # task letter -> [obs_dim]: median over its segments of each dimension's move
    for task, letter in enumerate(suite.letters):
        moves = segment_moves(split, task)
        if len(moves):
            medians[letter] = np.median(moves, axis=0)
    for letter, median in medians.items():
        top = np.argsort(-median)[: args.top]
        cells = ", ".join(f"dim {d} {median[d]:.3f} (std {std[d]:.3f})" for d in top)
        others = np.max([m for other, m in medians.items() if other != letter], axis=0)  # [obs_dim]
        own = int(np.argmax(median / (others + 1e-3)))  # the dimension that moves in this task and in no other
        print(f"{letter}: most moved {cells} | own dim {own}: {median[own]:.3f} raw, {median[own] / max(std[own], 1e-8):.1f} std "
              f"(other tasks move it {others[own]:.3f})")

if __name__ == "__main__":
    torch.set_num_threads(1)
    main()
