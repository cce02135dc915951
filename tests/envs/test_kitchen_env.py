"""Franka Kitchen multi-task env (the scene side of the Kitchen issue; its expert comes later)."""

import numpy as np
import pytest
from torchrl.envs.utils import check_env_specs

from wldm.envs import make_env
from wldm.envs.kitchen_multi import KitchenMultiEnv
from wldm.envs.tasks import KITCHEN


@pytest.fixture(scope="module")
def env():
    e = KitchenMultiEnv("MKBT")
    yield e
    e.close()


@pytest.mark.parametrize("tasks, message", [("KMBT", "canonical order"), ("MKBX", "unknown"), ("MKBB", "repeats"),
                                            ("MKB", "has 3 tasks")])
def test_bad_combinations_raise(tasks, message):
    with pytest.raises(ValueError, match=message):
        KitchenMultiEnv(tasks)


def test_reset_state_and_info(env):
    obs, info = env.reset(seed=0)
    assert obs.shape == (59,) and np.isfinite(obs).all()
    assert info["task_completed"].shape == (7,) and not info["task_completed"].any()
    assert info["task_order"].tolist() == [0, 1, 2, 3]


def test_flags_flip_at_the_threshold_and_latch(env):
    env.reset(seed=0)
    q = env.data.qpos
    task = KITCHEN.letters.index("S")  # slide cabinet: one joint, goal 0.37, counts within 0.3
    idx = env._indices[task][0]
    q[idx] = 0.37 - 0.3 + 1e-3
    assert env.task_success()[task]
    q[idx] = 0.37 - 0.3 - 1e-3
    assert not env.task_success()[task]
    q[idx] = 0.2
    _, reward, terminated, _, info = env.step(np.zeros(9))
    assert info["task_completed"][task] and info["task_completion_step"][task] == 1
    assert reward == 0.0 and not terminated  # S is not part of MKBT


def test_terminates_when_the_demanded_tasks_are_done():
    env = KitchenMultiEnv("MKBT")
    env.reset(seed=1)
    for letter in "MKBT":
        t = KITCHEN.letters.index(letter)
        env.data.qpos[env._indices[t]] = env._goals[t]
    _, reward, terminated, truncated, info = env.step(np.zeros(9))
    assert terminated and not truncated and reward == 4.0
    env.close()


def test_torchrl_env_passes_spec_checks_and_renders():
    env = make_env(suite="kitchen", tasks="KBTS", pixels=True, image_size=32, seed=0)
    check_env_specs(env)
    td = env.reset()
    assert td["observation"].shape == (59,) and td["pixels"].shape == (3, 32, 32)
    assert td["pixels"].float().std() > 10 and td["task_completed"].shape == (7,)
    td = env.rand_step(td)
    assert td["next", "success_count"].item() == 0
    env.close()


def test_gym_registration():
    import gymnasium as gym

    env = gym.make("wldm/KitchenMulti-v0", tasks="MBTH")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (59,) and env.unwrapped.task_ids.tolist() == [0, 2, 3, 6]
    env.close()
