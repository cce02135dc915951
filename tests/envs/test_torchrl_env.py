import pytest
import torch
from torchrl.collectors import Collector
from torchrl.envs import SerialEnv
from torchrl.envs.utils import check_env_specs

from wldm.envs import make_env
from wldm.envs.metaworld_expert import MetaWorldExpertPolicy
from wldm.video import subsample_indices, video_from_frames


def test_check_env_specs_plain_and_with_pixels_and_demo():
    check_env_specs(make_env(tasks="DOBW", seed=0))
    demo = (torch.randint(0, 255, (50, 3, 32, 32), dtype=torch.uint8), torch.tensor([0, 1, 2, 3]))
    env = make_env(tasks="ODWB", pixels=True, image_size=32, seed=0, demos=[demo], demo_frames=16)
    check_env_specs(env)
    env.close()


def test_keys_shapes_and_dtypes():
    env = make_env(tasks="ODWB", pixels=True, image_size=48, seed=1)
    td = env.reset()
    assert td["observation"].shape == (20,) and td["observation"].dtype == torch.float32
    assert td["pixels"].shape == (3, 48, 48) and td["pixels"].dtype == torch.uint8
    assert td["pixels"].float().std() > 10
    assert td["task_completed"].dtype == torch.bool and td["task_completed"].shape == (4,)
    assert td["task_order"].tolist() == [1, 0, 3, 2]
    assert td["success_count"].item() == 0 and td["is_init"].item()
    td = env.rand_step(td)
    assert td["next", "pixels"].shape == (3, 48, 48)
    assert td["next", "task_completed"].shape == (4,)
    env.close()


@pytest.mark.parametrize("tasks", ["DOBX", "DDBW", "DOB"])
def test_bad_tasks_raise_value_error(tasks):
    with pytest.raises(ValueError):
        make_env(tasks=tasks)


def test_unknown_suite_raises():
    with pytest.raises(ValueError, match="unknown suite"):
        make_env(suite="atari", tasks="DOBW")


def test_seeded_resets_agree():
    a = make_env(tasks="DOBW", seed=3).reset()["observation"]
    b = make_env(tasks="DOBW", seed=3).reset()["observation"]
    c = make_env(tasks="DOBW", seed=4).reset()["observation"]
    assert torch.equal(a, b) and not torch.equal(a, c)


def test_video_subsampling_and_padding():
    assert subsample_indices(100, 5).tolist() == [0, 25, 50, 74, 99]
    frames = torch.arange(3 * 2, dtype=torch.float32).reshape(3, 2)
    video, mask = video_from_frames(frames, 5)
    assert video.shape == (5, 2) and mask.tolist() == [True, True, True, False, False]
    assert torch.equal(video[:3], frames) and not video[3:].any()


def test_demo_video_is_attached_at_reset_and_kept():
    demos = [(torch.full((40, 20), float(i)), torch.tensor([i % 4, (i + 1) % 4, (i + 2) % 4, (i + 3) % 4])) for i in range(3)]
    env = make_env(tasks="DOBW", seed=0, demos=demos, demo_frames=8, demo_seed=0)
    td = env.reset()
    k = int(td["demo", "video"][0, 0].item())
    assert td["demo", "video"].shape == (8, 20) and td["demo", "mask"].all()
    assert td["demo", "tasks"].tolist() == demos[k][1].tolist()
    ro = env.rollout(5, auto_reset=False, tensordict=td)
    assert (ro["next", "demo", "video"] == float(k)).all()
    env.close()


def test_expert_policy_in_env_and_success_counts_follow_the_demo():
    """The expert does ODBW; scored against a DOBW demo, D came after O: ordered count 1, set count 4."""
    demo = (torch.zeros(10, 20), torch.tensor([0, 1, 2, 3]))  # DOBW
    env = make_env(tasks="ODBW", seed=0, demos=[demo], demo_frames=4)
    ro = env.rollout(1000, MetaWorldExpertPolicy(seed=0), break_when_any_done=True)
    assert ro["next", "terminated"][-1].item()
    assert ro["next", "set_count"][-1].item() == 4
    assert ro["next", "success_count"][-1].item() == 1
    assert set(ro["current_task"].tolist()) == {0, 1, 2, 3}
    env.close()
    env = make_env(tasks="ODBW", seed=0)  # scored against its own order
    ro = env.rollout(1000, MetaWorldExpertPolicy(seed=0), break_when_any_done=True)
    assert ro["next", "success_count"][-1].item() == 4
    assert torch.equal(ro["next", "reward"].sum(), torch.tensor(4.0))
    env.close()


def test_collector_runs_the_expert_over_batched_envs():
    combos = ["DBWO", "WBOD"]
    env = SerialEnv(2, [lambda c=c: make_env(tasks=c) for c in combos])
    env.set_seed(0)
    collector = Collector(env, MetaWorldExpertPolicy(seed=0), frames_per_batch=2 * 150, total_frames=2 * 150)
    batch = next(iter(collector))
    assert batch.batch_size == torch.Size([2, 150])
    assert batch["action"].shape == (2, 150, 4) and batch["current_task"].shape == (2, 150)
    # both experts started with the first task of their own order
    assert batch["current_task"][:, 0].tolist() == [0, 3]
    collector.shutdown()


def test_episode_plan_and_seed_reproduce_a_demonstration():
    plan = [("BWDO", 123), ("ODWB", 456)]
    env = make_env(tasks="DOBW", episode_plan=plan)
    ro1 = env.rollout(1000, MetaWorldExpertPolicy(seed=5), break_when_any_done=True)
    ro2 = env.rollout(1000, MetaWorldExpertPolicy(seed=5), break_when_any_done=True)
    assert ro1["episode_seed"][0].item() == 123 and ro1["task_order"][0].tolist() == [2, 3, 0, 1]
    assert ro2["episode_seed"][0].item() == 456 and ro2["task_order"][0].tolist() == [1, 0, 3, 2]
    again = make_env(tasks="DOBW", episode_plan=[("BWDO", 123)])
    ro3 = again.rollout(1000, MetaWorldExpertPolicy(seed=5), break_when_any_done=True)
    assert torch.equal(ro1["action"], ro3["action"]) and torch.equal(ro1["observation"], ro3["observation"])
