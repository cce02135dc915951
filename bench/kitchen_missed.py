"""Why a Kitchen policy misses a task's turn: did it move the task's object at all, and was its arm still moving?

    .venv/bin/python bench/kitchen_missed.py CKPT DATA [--combos train|test] [--videos 1] [--runs 2] [--seed 0]
                                             [--results RESULTS.json]

Replays episodes of the evaluation protocol (the same episode seeds and demonstrations as ``wldm eval``
with ``seed``, argmax bins, the training window as history), one env at a time, and keeps every step's
observation. For each turn a task was not done in (:func:`wldm.eval.orders.done_in_turn`), from the step
its turn came (the previous demanded task done) to the episode's end, it measures the task object's
distance to its goal (the env's success test: below 0.3, on the object joints the observation carries):

- *progress*: ``1 - min distance / distance when the turn came`` (0: never moved toward the goal);
- *near*: the closest it got, as a share of the way to the success threshold;
- *still*: the arm's 7 joints moving less than the expert's stall test (``STALL_RAD`` per step, norm over the
  joints) on average over the episode's last ``STILL_WINDOW`` steps.

Prints, per task, the missed turns, the median progress, how many came within half the way to the
threshold, how many ended with a still arm, and what the episode did next (:func:`wldm.eval.orders.missed_turns`).
``--results`` (the evaluation's ``results.json`` of the same checkpoint and protocol) also counts the
replayed episodes whose completion order matches the evaluation's (the batched evaluation may round
differently).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

STILL_WINDOW = 50  # steps at an episode's end over which the arm's motion is measured
ROBOT_QPOS = 9  # the observation's first 9 entries are the robot's qpos, the next 9 its qvel, then the objects' qpos
THRESHOLD = 0.3  # the env's success test: object joints within this distance (L2) of their goal


def task_distances(obs: np.ndarray) -> np.ndarray:
    """``[T, 7]`` each Kitchen task's object-joint distance to its goal, from ``[T, 59]`` observations."""
    from gymnasium_robotics.envs.franka_kitchen.kitchen_env import (
        OBS_ELEMENT_GOALS,
        OBS_ELEMENT_INDICES,
    )

    from wldm.envs.tasks import KITCHEN

    # a qpos index i of an object sits at observation index i + 9 (after the robot's 9 qvel)
    return np.stack([np.linalg.norm(obs[:, np.asarray(OBS_ELEMENT_INDICES[n]) + ROBOT_QPOS] - OBS_ELEMENT_GOALS[n],
                                    axis=-1) for n in KITCHEN.task_names], axis=-1)


def replay(checkpoint: Path, data_dir: Path, combos: str, videos: int, runs: int, seed: int) -> list[dict]:
    """Episodes as in ``results.json`` plus ``"obs"`` ``[T+1, 59]`` (the first observation and every next one)."""
    from wldm.checkpoint import load_checkpoint, parts_from_checkpoint
    from wldm.data import load_dataset
    from wldm.envs import make_env
    from wldm.envs.tasks import KITCHEN
    from wldm.eval.evaluate import completion_order, episode_seed

    data = load_dataset(data_dir)
    if data.suite != "kitchen":
        raise ValueError(f"{data_dir} is a {data.suite!r} dataset; this replays Kitchen episodes")
    split = data.test if combos == "test" else data.train
    names = list(split.combos)
    if combos == "test":  # the order `evaluate` numbers them in (the episode seeds depend on it)
        listed = KITCHEN.split_test_combos(data.split_name) if data.split_name else KITCHEN.test_combos
        names.sort(key=lambda c: listed.index(c) if c in listed else len(listed))
    budget = int(data.meta["config"]["max_episode_steps"])  # `wldm eval`'s default: the collection budget
    parts = parts_from_checkpoint(load_checkpoint(checkpoint))
    policy = parts.policy()
    episodes = []
    for ci, combo in enumerate(names):
        demos = split.demo_videos(frames="state", combo=combo)
        for v in range(videos):
            for r in range(runs):
                env = make_env(suite="kitchen", tasks=combo, max_episode_steps=budget,
                               demo_frames=parts.config.video_frames, demo_sequential=True,
                               episode_plan=[(combo, episode_seed(seed, ci, v, r))], demos=[demos[v]])
                policy.reset()
                with torch.inference_mode():
                    rollout = env.rollout(10_000, policy, break_when_any_done=True)
                env.close()
                obs = torch.cat([rollout["observation"][:1], rollout["next", "observation"]]).numpy()
                completion = rollout["next", "task_completion_step"][-1]
                episodes.append({"combo": combo, "video": v, "run": r, "steps": int(rollout.shape[0]),
                                 "ordered": int(rollout["next", "success_count"][-1]),
                                 "completed": completion_order(completion, KITCHEN), "obs": obs,
                                 "completion_step": completion.tolist()})
    return episodes


def missed_turn_measures(episode: dict) -> dict | None:
    """The missed turn of ``episode`` (``None`` if it did every demanded task in turn): its task letter,
    progress, nearness and whether the arm ended still."""
    from wldm.envs.kitchen_expert import STALL_RAD
    from wldm.envs.tasks import KITCHEN
    from wldm.eval.orders import done_in_turn

    combo = episode["combo"]
    n = done_in_turn(combo, episode["completed"])
    if n == len(combo):
        return None
    task = KITCHEN.letters.index(combo[n])
    start = 0 if n == 0 else int(episode["completion_step"][KITCHEN.letters.index(combo[n - 1])])
    dist = task_distances(episode["obs"])[start:, task]  # [T - start + 1]
    motion = np.linalg.norm(np.diff(episode["obs"][-STILL_WINDOW - 1:, :7], axis=0), axis=-1).mean()
    return {"task": combo[n], "turn_start": start, "progress": float(1 - dist.min() / dist[0]),
            "near": float(min(1.0, (dist[0] - dist.min()) / max(dist[0] - THRESHOLD, 1e-9))),
            "still": bool(motion < STALL_RAD), "steps_left": len(dist) - 1}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint", type=Path)
    parser.add_argument("data", type=Path)
    parser.add_argument("--combos", choices=("train", "test"), default="train")
    parser.add_argument("--videos", type=int, default=1)
    parser.add_argument("--runs", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0, help="the evaluation's seed (its episode seeds)")
    parser.add_argument("--results", type=Path, help="the evaluation's results.json, to check the replay against")
    args = parser.parse_args()
    torch.set_num_threads(1)
    from wldm.eval.orders import missed_turns

    episodes = replay(args.checkpoint, args.data, args.combos, args.videos, args.runs, args.seed)
    if args.results:
        with open(args.results) as f:
            evaluated = {(e["combo"], e["video"], e["run"]): e["completed"] for e in json.load(f)["episodes"]}
        same = sum(evaluated.get((e["combo"], e["video"], e["run"])) == e["completed"] for e in episodes)
        print(f"replayed episodes whose completion order matches {args.results}: {same}/{len(episodes)}")
    ordered = np.mean([e["ordered"] for e in episodes])
    print(f"{len(episodes)} episodes ({args.combos} combinations, {args.videos} video(s) x {args.runs} run(s)): "
          f"ordered {ordered:.2f}")
    measures = [m for m in map(missed_turn_measures, episodes) if m is not None]
    next_done = missed_turns([{"combo": e["combo"], "completed": e["completed"]} for e in episodes])
    print("| task | missed turns | median progress toward the goal | within half the way to success | arm still "
          "at the end | steps left when the turn came (median) | next: another demanded / outside / nothing |")
    print("|---|---|---|---|---|---|---|")
    for letter in dict.fromkeys(m["task"] for m in measures):
        ms = [m for m in measures if m["task"] == letter]
        c = next_done[letter]
        print(f"| {letter} | {len(ms)} | {np.median([m['progress'] for m in ms]):.2f} "
              f"| {sum(m['near'] >= 0.5 for m in ms)} | {sum(m['still'] for m in ms)} "
              f"| {int(np.median([m['steps_left'] for m in ms]))} "
              f"| {c['other_demanded']}/{c['outside']}/{c['nothing']} |")


if __name__ == "__main__":
    main()
