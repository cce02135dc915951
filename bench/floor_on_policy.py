"""Where and why does the Kitchen floor leave the expert? ``python bench/floor_on_policy.py DATA COMBO... [--episodes N]``.

Trains the state-only floor (:mod:`wldm.floor`, the Table 1 budget: 23,020 x 64 at lr 1e-3; cached in
``--cache``), runs it closed loop on each combination, and feeds its states, in order, to a fresh scripted
expert (DAgger-style relabelling: the expert's phase machine follows the states it is shown). For every
step it records the expert's phase, the floor's squared action error against the expert's label (arm
dims, mean), and how far the state is from the data: the distance of the standardised arm joints
(dims 0-6) to the nearest training state of the same combination, against the same distance of held-back
expert states (each training demonstration against the others: what "in the data" looks like).

For each task, once its turn came, it prints these per phase for the attempts that completed it and those
that did not. An attempt that fails with a small label error but a large distance left the data
(coverage); one that fails near the data with a large error mislearnt what the data shows (fit, or labels
the state does not determine).
"""

from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch

ARM = slice(0, 7)


def trained_floor(data_dir: Path, cache: Path, seed: int):
    """The floor policy of ``data_dir`` at the Table 1 budget, trained once and cached."""
    from wldm.data import load_dataset
    from wldm.floor import FloorConfig, build_floor, train_floor
    from wldm.modules.state_bc import StateBCPolicy

    dataset = load_dataset(data_dir)
    cfg = FloorConfig(steps=23020, batch_size=64, lr=1e-3, seed=seed)
    if cache.exists():
        net, head = build_floor(dataset, cfg)
        state = torch.load(cache)
        net.load_state_dict(state["net"])
        head.load_state_dict(state["head"])
        return dataset, StateBCPolicy(net.eval(), head.eval())
    policy, fit = train_floor(dataset, cfg)
    print(f"floor trained: {fit['final']}")
    torch.save({"net": policy.net.state_dict(), "head": policy.action_head.state_dict()}, cache)
    return dataset, policy


def demo_states(split, combo: str) -> list[np.ndarray]:
    """The observations ``[T, 59]`` of each demonstration of ``combo`` in ``split``."""
    return [frames.numpy() for frames, _ in split.demo_videos(frames="state", combo=combo)]


def nearest(query: np.ndarray, bank: np.ndarray) -> np.ndarray:
    """``[Q]`` distance of each query row to its nearest bank row."""
    q, b = torch.as_tensor(query, dtype=torch.float32), torch.as_tensor(bank, dtype=torch.float32)
    return torch.cdist(q, b).min(1).values.numpy()


def rollout(policy, combo: str, seed: int, budget: int = 500) -> dict:
    """One closed-loop episode of the floor with a relabelling expert beside it."""
    from tensordict import TensorDict

    from wldm.envs.kitchen_expert import KitchenExpert
    from wldm.envs.kitchen_multi import KitchenMultiEnv
    from wldm.envs.tasks import KITCHEN

    env = KitchenMultiEnv(max_episode_steps=budget)
    obs, info = env.reset(seed=seed, options={"tasks": combo})
    expert = KitchenExpert(combo, seed=10_000 + seed)
    order = torch.tensor(KITCHEN.parse(combo))[None]
    policy.reset()
    rec = defaultdict(list)
    done = False
    while not done:
        td = TensorDict({"observation": torch.as_tensor(obs, dtype=torch.float32)[None], "task_order": order,
                         "is_init": torch.tensor([[len(rec["obs"]) == 0]])}, batch_size=[1])
        action = policy(td)["action"][0].numpy()
        expert.act(obs, info["task_completed"])
        rec["obs"].append(obs)
        rec["err"].append(float(((action[ARM] - expert.label[ARM]) ** 2).mean()))
        rec["phase"].append(expert.phase.split(" ")[0])
        rec["task"].append(expert.current_task)
        rec["hand"].append(expert.kin.ee_pose()[0].copy())
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    env.close()
    return {k: np.array(v) for k, v in rec.items()} | {"completed": np.asarray(info["task_completed"]).copy(),
                                                     "ordered": env.ordered_success_count(),
                                                     "order": np.array(KITCHEN.parse(combo))}


def hands(obs: np.ndarray) -> np.ndarray:
    """``[T, 3]`` hand positions of the observations ``[T, 59]``."""
    from wldm.envs.kitchen_control import KitchenKinematics

    kin = KitchenKinematics()
    out = np.empty((len(obs), 3))
    for t, o in enumerate(obs):
        kin.update(np.asarray(o, dtype=np.float64))
        out[t] = kin.ee_pose()[0]
    return out


def first_failure_trace(r: dict, joint_dist: np.ndarray, hand_dist: np.ndarray, every: int = 5, span: int = 120) -> str:
    """The first failed task's attempt, from the step its turn came: every ``every`` steps the relabelling
    expert's phase, the joint-space and the hand's distance to the data."""
    from wldm.envs.tasks import KITCHEN

    position = r["ordered"]
    if position >= len(r["order"]):
        return ""
    task = int(r["order"][position])
    steps = np.flatnonzero(r["task"] == task)
    if len(steps) == 0:
        return ""
    start = steps[0]
    cells = [f"{r['phase'][t][:3]} {joint_dist[t]:.2f}/{100 * hand_dist[t]:.0f}"
             for t in range(start, min(start + span, len(r["obs"])), every)]
    return f"  {KITCHEN.task_names[task]} from step {start}: " + ", ".join(cells)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data", type=Path)
    parser.add_argument("combos", nargs="+")
    parser.add_argument("--episodes", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0, help="the floor's training seed")
    parser.add_argument("--cache", type=Path, default=Path("/tmp/floor_on_policy.pt"))
    args = parser.parse_args()
    torch.set_num_threads(1)
    from wldm.envs.tasks import KITCHEN

    dataset, policy = trained_floor(args.data, args.cache, args.seed)
    scale = dataset.train.observation_statistics()[1][ARM].numpy()  # [7] the joints' std
    demos = {combo: demo_states(dataset.train, combo) for combo in args.combos}
    # what "in the data" looks like: each demonstration's states against the other demonstrations of its combination
    inside = []
    for combo in args.combos:
        runs = [run[:, ARM] for run in demos[combo]]
        for i, run in enumerate(runs[:4]):
            others = np.concatenate([r for j, r in enumerate(runs) if j != i])
            inside.append(nearest(run / scale, others / scale))
    inside = np.concatenate(inside)
    print(f"expert states to the other demonstrations of their combination (standardised arm): median "
          f"{np.median(inside):.3f}, p90 {np.quantile(inside, 0.9):.3f}")
    # per (task, outcome, phase): label errors and distances
    cells = defaultdict(lambda: ([], []))
    scores = []
    for combo in args.combos:
        states = np.concatenate(demos[combo])  # [S, 59]
        bank, hand_bank = states[:, ARM] / scale, hands(states)
        for ep in range(args.episodes):
            r = rollout(policy, combo, seed=1000 + ep)
            scores.append(r["ordered"])
            dist = nearest(r["obs"][:, ARM] / scale, bank)
            hand_dist = nearest(r["hand"], hand_bank)
            for t in np.unique(r["task"]):
                outcome = "done" if r["completed"][t] else "failed"
                for phase in np.unique(r["phase"][r["task"] == t]):
                    m = (r["task"] == t) & (r["phase"] == phase)
                    cells[(KITCHEN.task_names[t], outcome, phase)][0].extend(r["err"][m])
                    cells[(KITCHEN.task_names[t], outcome, phase)][1].extend(dist[m])
            print(f"{combo} episode {ep}: ordered {r['ordered']}, {len(r['obs'])} steps")
            trace = first_failure_trace(r, dist, hand_dist)
            if trace:
                print(trace)
    print(f"ordered mean {np.mean(scores):.2f} over {len(scores)} episodes\n")
    print("| task | outcome | phase | steps | label error (arm) | distance to data: median | p90 |")
    print("|---|---|---|---|---|---|---|")
    for (task, outcome, phase), (err, dist) in sorted(cells.items()):
        print(f"| {task} | {outcome} | {phase} | {len(err)} | {np.mean(err):.4f} | {np.median(dist):.3f} | "
              f"{np.quantile(dist, 0.9):.3f} |")


if __name__ == "__main__":
    main()
