import numpy as np
import pytest

from wldm.envs.metaworld_expert import MetaWorldExpert, single_task_observation
from wldm.envs.metaworld_multi import MetaWorldMultiEnv


def run(env, combo, seed, expert_seed):
    obs, info = env.reset(seed=seed, options={"tasks": combo})
    expert = MetaWorldExpert(combo, seed=expert_seed)
    actions, labels = [], []
    while True:
        a = expert.act(obs, info["task_completed"])
        labels.append(expert.current_task)
        actions.append(a)
        obs, _, terminated, truncated, info = env.step(a)
        if terminated or truncated:
            return env.ordered_success_count(), info, np.array(actions), np.array(labels), terminated


@pytest.fixture(scope="module")
def env():
    e = MetaWorldMultiEnv()
    yield e
    e.close()


@pytest.mark.parametrize("combo, seed", [("ODWB", 0), ("WBOD", 1), ("BDOW", 2), ("DOBW", 3)])
def test_expert_completes_orders_in_order(env, combo, seed):
    count, info, actions, labels, terminated = run(env, combo, seed, 100 + seed)
    assert terminated and count == 4
    steps = info["task_completion_step"][[ "DOBW".index(c) for c in combo]]
    assert np.all(np.diff(steps) > 0), "tasks completed out of order"
    assert np.all(np.abs(actions) <= 1.0) and actions.dtype == np.float32
    # the ground-truth label follows the demanded order, each task a contiguous segment
    letters = ["DOBW"[t] for t in labels]
    segments = [letters[0]] + [b for a, b in zip(letters, letters[1:]) if a != b]
    assert "".join(segments) == combo


def test_expert_randomness_is_seeded(env):
    _, _, a1, _, _ = run(env, "BWDO", 0, 7)
    _, _, a2, _, _ = run(env, "BWDO", 0, 7)
    _, _, a3, _, _ = run(env, "BWDO", 0, 8)
    assert np.array_equal(a1, a2)
    n = min(len(a1), len(a3))
    assert not np.allclose(a1[:n], a3[:n]), "different expert seeds gave the same demonstration"


def test_single_task_observation_feeds_metaworld_policy_layout():
    obs = np.arange(20, dtype=np.float64)
    mw = single_task_observation(obs, task=2)
    assert mw.shape == (39,)
    assert mw[:4].tolist() == [0, 1, 2, 3] and mw[4:7].tolist() == [12, 13, 14]
    assert not mw[7:].any()
