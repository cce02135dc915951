"""MultiTaskBatchEnv: same keys, specs and trajectories as per-scene GymWrapper envs in a SerialEnv."""

import pytest
import torch
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import SerialEnv
from torchrl.envs.utils import check_env_specs

from wldm.envs import make_env
from wldm.envs.batched import MultiTaskBatchEnv, make_batched_env

DEMOS = [(torch.randn(50, 20), torch.tensor([0, 1, 2, 3])), (torch.randn(70, 20), torch.tensor([1, 0, 2, 3]))]
SLOTS = [
    dict(tasks="DOBW", episode_plan=[("DOBW", 5), ("ODWB", 6)], demos=DEMOS),
    dict(tasks="BDWO", episode_plan=[("BDWO", 7)], demos=DEMOS[::-1]),
]


class Replay(TensorDictModuleBase):
    """Replays a fixed action sequence ``[T, n, 4]``."""

    in_keys = ["observation"]
    out_keys = ["action"]

    def __init__(self, actions: torch.Tensor) -> None:
        super().__init__()
        self.actions, self.t = actions, 0

    def forward(self, td):
        td.set("action", self.actions[self.t % len(self.actions)])
        self.t += 1
        return td


@pytest.mark.parametrize("pixels", [False, True])
def test_batched_env_matches_serial_gym_wrappers_through_partial_resets(pixels):
    kw = dict(max_episode_steps=7, demo_frames=8, demo_sequential=True, pixels=pixels, image_size=24)
    batched = make_batched_env(SLOTS, **kw)
    serial = SerialEnv(2, [lambda e=e: make_env(**e, **kw) for e in SLOTS])
    check_env_specs(batched)
    assert batched.batch_size == (2,) and isinstance(batched.base_env, MultiTaskBatchEnv)
    assert batched.full_observation_spec == serial.full_observation_spec
    assert batched.full_action_spec == serial.full_action_spec
    assert batched.full_done_spec == serial.full_done_spec
    batched.close()
    batched = make_batched_env(SLOTS, **kw)  # fresh plans: check_env_specs consumed episodes
    actions = torch.rand(20, 2, 4, generator=torch.Generator().manual_seed(0)) * 2 - 1
    steps = 10 if pixels else 20  # episodes of 7 steps: both slots reset (auto, partial) on the way
    a = batched.rollout(steps, Replay(actions), break_when_any_done=False)
    b = serial.rollout(steps, Replay(actions), break_when_any_done=False)
    assert set(a.keys(True, True)) == set(b.keys(True, True))
    for key in b.keys(True, True):
        assert a[key].dtype == b[key].dtype and torch.equal(a[key], b[key]), key
    # slot 0 cycles its plan and its demos; slot 1 repeats its single episode
    assert a["next", "episode_seed"][0].unique().tolist() == [5, 6]
    assert a["demo", "tasks"][0, :, 0].unique().tolist() == [0, 1]
    batched.close()
    serial.close()


def test_batched_env_set_seed_and_errors():
    env = make_batched_env([dict(tasks="DOBW"), dict(tasks="ODWB")], max_episode_steps=5, seed=3)
    td = env.reset()
    assert td["observation"].shape == (2, 20) and td["observation"].dtype == torch.float32
    assert td["task_order"].tolist() == [[0, 1, 2, 3], [1, 0, 3, 2]]
    assert "success_count" in td.keys() and td["success_count"].tolist() == [0, 0]
    one = make_env(tasks="DOBW", max_episode_steps=5, seed=3).reset()
    assert torch.equal(td["observation"][0], one["observation"])  # slot i is seeded with seed + i
    with pytest.raises(ValueError, match="every slot or to none"):
        make_batched_env([dict(tasks="DOBW", demos=DEMOS), dict(tasks="ODWB")])
    with pytest.raises(ValueError, match="at least one"):
        make_batched_env([])


def test_batched_env_runs_the_kitchen_suite():
    env = make_batched_env([dict(tasks="MBTH"), dict(tasks="KBLS")], suite="kitchen", max_episode_steps=5)
    check_env_specs(env)
    td = env.rollout(3)
    assert td["next", "task_order"][:, -1].tolist() == [[0, 2, 3, 6], [1, 2, 4, 5]]
    assert td["next", "task_completed"].shape == (2, 3, 7)
