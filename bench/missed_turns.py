"""Why a policy misses a task's turn: how far it moved the task's object, and whether its arm still moved.

    .venv/bin/python bench/missed_turns.py CKPT DATA [--combos train|test] [--videos 1] [--runs 2] [--seed 0]
                                           [--results RESULTS.json]

Replays episodes of the evaluation protocol (the same episode seeds and demonstrations as ``wldm eval``
with ``seed``, argmax bins, the training window as history), one env at a time, on either suite, and keeps
every step's observation. For each turn a task was not done in (:func:`wldm.eval.orders.done_in_turn`), from
the step its turn came (the previous demanded task done) to the episode's end:

- *progress*: the best share of the way from where the task's object stood when its turn came to the
  env's success test (Kitchen: object joints within 0.3, L2, of their goal; Meta-World: the task joint past
  its calibrated threshold): 0, never moved toward it;
- *reach* (Meta-World): the hand's closest distance to the task's handle (the observation carries both),
  against the expert's at the step the object first moves in the training demonstrations;
- *still*: the arm moving less than a stall per step on average over the episode's last ``STILL_WINDOW``
  steps (Kitchen: the 7 joints' norm below the expert's ``STALL_RAD``; Meta-World: the hand below 1 mm).

Prints, per task, the missed turns, the median progress, how many got half the way, how many ended with a
still arm, the steps left when the turn came, and what the episode did next
(:func:`wldm.eval.orders.missed_turns`). ``--results`` (the evaluation's ``results.json`` of the same
checkpoint and protocol) also counts the replayed episodes whose completion order matches the
evaluation's (the batched evaluation may round differently).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

STILL_WINDOW = 50  # steps at an episode's end over which the arm's motion is measured
KITCHEN_ROBOT_QPOS = 9  # Kitchen's observation: robot qpos 9, robot qvel 9, then the objects' qpos
KITCHEN_THRESHOLD = 0.3  # Kitchen's success test: object joints within this distance (L2) of their goal
MW_STILL_M = 1e-3  # Meta-World: hand motion per step (metres) below which the arm counts as still


def kitchen_progress(obs: np.ndarray) -> np.ndarray:
    """``[T, 7]`` each Kitchen task's share of the way to success from the first step of ``obs`` ``[T, 59]``."""
    from gymnasium_robotics.envs.franka_kitchen.kitchen_env import (
        OBS_ELEMENT_GOALS,
        OBS_ELEMENT_INDICES,
    )

    from wldm.envs.tasks import KITCHEN

    # a qpos index i of an object sits at observation index i + 9 (after the robot's 9 qvel)
    dist = np.stack([np.linalg.norm(obs[:, np.asarray(OBS_ELEMENT_INDICES[n]) + KITCHEN_ROBOT_QPOS]
                                    - OBS_ELEMENT_GOALS[n], axis=-1) for n in KITCHEN.task_names], axis=-1)
    return (dist[0] - dist) / np.maximum(dist[0] - KITCHEN_THRESHOLD, 1e-9)


def metaworld_progress(obs: np.ndarray, thresholds: np.ndarray) -> np.ndarray:
    """``[T, 4]`` each Meta-World task's share of the way to its threshold from the first step of ``obs`` ``[T, 20]``
    (per task: handle position 3, joint value 1, after the hand 3 and the gripper 1)."""
    q = obs[:, 7::4]  # [T, 4] drawer, door, button, window joints
    return (q - q[0]) / np.where(np.abs(thresholds - q[0]) > 1e-9, thresholds - q[0], 1e-9)


def metaworld_reach(obs: np.ndarray, task: int) -> np.ndarray:
    """``[T]`` the hand's distance to ``task``'s handle."""
    return np.linalg.norm(obs[:, 0:3] - obs[:, 4 + 4 * task:7 + 4 * task], axis=-1)


def expert_engage_distance(data_dir: Path) -> np.ndarray:
    """``[4]`` per Meta-World task, the median over the training demonstrations of the hand's distance to the
    task's handle at the step its joint first moves (by more than 0.02 from its start): where the expert engages."""
    from wldm.data import load_dataset

    split = load_dataset(data_dir).train
    out = []
    for task in range(4):
        at_start = []
        for i in range(len(split)):
            obs = split.episode(i)["observation"].numpy()  # [T, 20]
            q = obs[:, 7 + 4 * task]
            moved = np.nonzero(np.abs(q - q[0]) > 0.02)[0]
            if len(moved):
                at_start.append(metaworld_reach(obs[moved[:1]], task)[0])
        out.append(float(np.median(at_start)) if at_start else float("nan"))
    return np.array(out)


def replay(checkpoint: Path, data_dir: Path, combos: str, videos: int, runs: int, seed: int) -> tuple[list[dict], str]:
    """Episodes as in ``results.json`` plus ``"obs"`` ``[T+1, obs_dim]`` (the first observation and every next one)
    and ``"completion_step"``; and the suite's name."""
    from wldm.checkpoint import load_checkpoint, parts_from_checkpoint
    from wldm.data import load_dataset
    from wldm.envs import make_env
    from wldm.envs.tasks import get_suite
    from wldm.eval.evaluate import completion_order, episode_seed, split_combos

    data = load_dataset(data_dir)
    spec = get_suite(data.suite)
    split = data.test if combos == "test" else data.train
    names = split_combos(data, combos)  # numbered as `evaluate` numbers them: the episode seeds depend on it
    budget = int(data.meta["config"]["max_episode_steps"])  # `wldm eval`'s default: the collection budget
    parts = parts_from_checkpoint(load_checkpoint(checkpoint))
    policy = parts.policy()
    episodes = []
    for ci, combo in enumerate(names):
        demos = split.demo_videos(frames="state", combo=combo)
        for v in range(videos):
            for r in range(runs):
                env = make_env(suite=data.suite, tasks=combo, max_episode_steps=budget,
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
                                 "completed": completion_order(completion, spec), "obs": obs,
                                 "completion_step": completion.tolist()})
    return episodes, data.suite


def missed_turn_measures(episode: dict, suite: str, thresholds: np.ndarray | None = None) -> dict | None:
    """The missed turn of ``episode`` (``None`` if it did every demanded task in turn): its task letter, the
    step its turn came, progress, reach (Meta-World; ``thresholds``: the scene's success thresholds), whether the
    arm ended still, and the steps it had left."""
    from wldm.envs.kitchen_expert import STALL_RAD
    from wldm.envs.tasks import get_suite
    from wldm.eval.orders import done_in_turn

    spec, combo, obs = get_suite(suite), episode["combo"], episode["obs"]
    n = done_in_turn(combo, episode["completed"])
    if n == len(combo):
        return None
    task = spec.letters.index(combo[n])
    start = 0 if n == 0 else int(episode["completion_step"][spec.letters.index(combo[n - 1])])
    turn = obs[start:]  # [T - start + 1, obs_dim] from the step the turn came
    if suite == "kitchen":
        progress, reach = kitchen_progress(turn)[:, task], None
        still = np.linalg.norm(np.diff(obs[-STILL_WINDOW - 1:, :7], axis=0), axis=-1).mean() < STALL_RAD
    else:
        progress, reach = metaworld_progress(turn, thresholds)[:, task], float(metaworld_reach(turn, task).min())
        still = np.linalg.norm(np.diff(obs[-STILL_WINDOW - 1:, 0:3], axis=0), axis=-1).mean() < MW_STILL_M
    return {"task": combo[n], "turn_start": start, "progress": float(np.clip(progress.max(), 0.0, 1.0)),
            "reach": reach, "still": bool(still), "steps_left": len(turn) - 1}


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

    episodes, suite = replay(args.checkpoint, args.data, args.combos, args.videos, args.runs, args.seed)
    thresholds = None
    if suite == "metaworld":
        from wldm.envs.metaworld_multi import MetaWorldMultiEnv

        thresholds = MetaWorldMultiEnv().success_thresholds
        engage = expert_engage_distance(args.data)
        print("the expert's hand-to-handle distance as each task's object starts to move (median over the training "
              "demonstrations): " + ", ".join(f"{letter} {v:.3f} m" for letter, v in zip("DOBW", engage)))
    if args.results:
        with open(args.results) as f:
            evaluated = {(e["combo"], e["video"], e["run"]): e["completed"] for e in json.load(f)["episodes"]}
        same = sum(evaluated.get((e["combo"], e["video"], e["run"])) == e["completed"] for e in episodes)
        print(f"replayed episodes whose completion order matches {args.results}: {same}/{len(episodes)}")
    ordered = np.mean([e["ordered"] for e in episodes])
    print(f"{len(episodes)} episodes ({args.combos} combinations, {args.videos} video(s) x {args.runs} run(s)): "
          f"ordered {ordered:.2f}")
    measures = [m for m in (missed_turn_measures(e, suite, thresholds) for e in episodes) if m is not None]
    next_done = missed_turns([{"combo": e["combo"], "completed": e["completed"]} for e in episodes])
    print("| task | missed turns | median progress toward success | half the way or more | hand's closest to the "
          "handle (median, m) | arm still at the end | steps left when the turn came (median) "
          "| next: another demanded / outside / nothing |")
    print("|---|---|---|---|---|---|---|---|")
    for letter in dict.fromkeys(m["task"] for m in measures):
        ms = [m for m in measures if m["task"] == letter]
        c = next_done[letter]
        reach = f"{np.median([m['reach'] for m in ms]):.3f}" if suite == "metaworld" else "-"
        cells = [letter, len(ms), f"{np.median([m['progress'] for m in ms]):.2f}",
                 sum(m["progress"] >= 0.5 for m in ms), reach, sum(m["still"] for m in ms),
                 int(np.median([m["steps_left"] for m in ms])), f"{c['other_demanded']}/{c['outside']}/{c['nothing']}"]
        print("| " + " | ".join(map(str, cells)) + " |")

if __name__ == "__main__":
    main()
