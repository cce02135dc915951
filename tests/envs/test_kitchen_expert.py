"""Franka Kitchen scripted expert: the closed-loop arm controller, the per-task phase machines, the
TorchRL policy and a tiny Kitchen dataset."""

import numpy as np
import pytest
import torch

from wldm.envs.kitchen_control import FRONT, KitchenKinematics, PoseController, orientation_error
from wldm.envs.kitchen_expert import KitchenExpert
from wldm.envs.kitchen_multi import KitchenMultiEnv
from wldm.envs.tasks import KITCHEN


@pytest.fixture(scope="module")
def env():
    e = KitchenMultiEnv("MKBT", max_episode_steps=1000)
    yield e
    e.close()


def test_kinematics_match_the_simulation(env):
    obs, _ = env.reset(seed=0)
    kin = KitchenKinematics()
    kin.update(obs)
    pos, _ = kin.ee_pose()
    # the observation is noisy (0.001 rad per joint), so agree to a few millimetres
    assert np.linalg.norm(pos - env.data.site("end_effector").xpos) < 0.005
    assert kin.jacobian().shape == (6, 7) and np.abs(kin.gravity()).max() > 1.0


def test_controller_holds_still_and_reaches(env):
    """A zero action lets the arm sag; the closed-loop controller holds it and reaches a point."""
    obs, _ = env.reset(seed=0)
    start = env.data.site("end_effector").xpos.copy()
    for _ in range(10):
        obs, *_ = env.step(np.zeros(9, dtype=np.float32))
    assert np.linalg.norm(env.data.site("end_effector").xpos - start) > 0.005  # the trap: zero does not hold

    obs, _ = env.reset(seed=0)
    kin, ctl = KitchenKinematics(), PoseController()
    kin.update(obs)
    hold, _ = kin.ee_pose()
    for _ in range(10):
        kin.update(obs)
        dq = ctl.joint_step(kin, hold, FRONT)
        obs, *_ = env.step(ctl.action(kin, dq, 1.0))
    assert np.linalg.norm(env.data.site("end_effector").xpos - hold) < 0.005

    target = hold + np.array([0.1, 0.15, 0.1])
    for _ in range(30):
        kin.update(obs)
        dq = ctl.joint_step(kin, target, FRONT)
        obs, *_ = env.step(ctl.action(kin, dq, 1.0))
    kin.update(obs)
    pos, rot = kin.ee_pose()
    assert np.linalg.norm(pos - target) < 0.01 and np.linalg.norm(orientation_error(rot, FRONT)) < 0.05


def _run_single_task(env, letter: str, seed: int, steps: int = 150) -> tuple[bool, int]:
    obs, info = env.reset(seed=seed)
    expert = KitchenExpert(letter, seed=seed)
    task = KITCHEN.letters.index(letter)
    for t in range(steps):
        obs, _, _, _, info = env.step(expert.act(obs, info["task_completed"]))
        if env.task_success()[task]:
            return True, t + 1
    return False, steps


@pytest.mark.parametrize("letter", list("MKBTLS"))
def test_expert_completes_each_task(env, letter):
    """Each task's phase machine completes it from different episode seeds, within 100 steps."""
    for seed in (0, 1):
        ok, steps = _run_single_task(env, letter, seed)
        assert ok and steps <= 100, (letter, seed, steps)


def test_the_light_switch_push_keeps_the_arm_moving_and_ends_soon_after_the_task_is_done(env):
    """A push whose lead shrank near its aim left the lever creeping ~0.003 rad per step for some 40 steps
    after the task was done, the arm nearly still: a push a learner copies where it moves nothing."""
    from wldm.envs.kitchen_expert import STALL_RAD

    light = KITCHEN.letters.index("L")
    for seed in (0, 1):
        obs, info = env.reset(seed=seed)
        expert = KitchenExpert("L", seed=seed)
        done_at, pushing, still = None, [], 0
        for t in range(150):
            action = expert.act(obs, info["task_completed"])
            if expert.phase == "articulate light_switch":
                pushing.append(t)
            elif pushing:
                break
            before = obs[:7].copy()
            obs, *_, info = env.step(action)
            if expert.phase == "articulate light_switch" and np.linalg.norm(obs[:7] - before) < STALL_RAD:
                still += 1
            if done_at is None and env.task_success()[light]:
                done_at = t
        assert done_at is not None and pushing, (seed, done_at, len(pushing))
        assert still == 0 and pushing[-1] - done_at <= 5, (seed, still, done_at, pushing[-1])


def test_expert_completes_a_four_task_chain(env):
    obs, info = env.reset(seed=0)
    expert = KitchenExpert("MBLS", seed=0)
    for _ in range(400):
        obs, _, terminated, _, info = env.step(expert.act(obs, info["task_completed"]))
    completion = info["task_completion_step"]
    steps = [completion[KITCHEN.letters.index(c)] for c in "MBLS"]
    assert all(s >= 0 for s in steps) and steps == sorted(steps), steps


def test_episodes_differ_by_seed(env):
    actions = []
    for seed in (0, 1):
        obs, info = env.reset(seed=0)
        expert = KitchenExpert("MKBT", seed=seed)
        actions.append(np.stack([expert.act(obs, info["task_completed"]) for _ in range(1)]))
        for _ in range(20):
            obs, _, _, _, info = env.step(expert.act(obs, info["task_completed"]))
        actions[-1] = obs[:7]
    assert np.abs(actions[0] - actions[1]).max() > 1e-3


def test_sub_sequences_parse_but_bad_letters_raise():
    assert KitchenExpert("S").tasks.tolist() == [5]
    with pytest.raises(ValueError, match="unknown"):
        KitchenExpert("MX")
    with pytest.raises(ValueError, match="canonical order"):
        KitchenExpert("KM")


def test_expert_policy_runs_in_a_collector():
    """The TensorDict expert drives the TorchRL env inside a Collector and labels the current task."""
    from torchrl.collectors import Collector

    from wldm.envs import make_env
    from wldm.envs.kitchen_expert import KitchenExpertPolicy

    env = make_env(suite="kitchen", tasks="KBTL", seed=0, max_episode_steps=60)
    collector = Collector(env, KitchenExpertPolicy(seed=0), frames_per_batch=60, total_frames=60)
    batch = next(iter(collector))
    collector.shutdown()
    assert batch["action"].shape == (60, 9) and batch["action"].abs().max() <= 1.0
    assert batch["current_task"][0] == KITCHEN.letters.index("K")
    assert batch["next", "task_completed"][-1, KITCHEN.letters.index("K")]  # the kettle is placed within 60 steps


@pytest.fixture(scope="module")
def tiny_kitchen(tmp_path_factory):
    """One training and one held-out combination, one demonstration each."""
    from wldm.data.collect import CollectConfig, collect

    cfg = CollectConfig(suite="kitchen", combos=["KBTL", KITCHEN.test_combos[0]], demos_per_combo=1, workers=1)
    assert cfg.max_episode_steps == 500 and cfg.camera is None  # the suite's defaults
    return collect(cfg, tmp_path_factory.mktemp("data") / "kitchen", progress=False)


def test_tiny_kitchen_dataset_collects_and_loads(tiny_kitchen):
    from wldm.data import load_dataset

    data = load_dataset(tiny_kitchen)
    assert data.suite == "kitchen" and len(data.train) == 1 and len(data.test) == 1
    episode = data.train.episode(0)
    assert episode["action"].shape[-1] == 9 and episode["observation"].shape[-1] == 59
    assert int(episode["next", "success_count"][-1]) == 4
    # ground-truth current task: K, then B, T, L in order
    changes = episode["current_task"].unique_consecutive().tolist()
    assert changes == [KITCHEN.letters.index(c) for c in "KBTL"]


def test_reproduce_runs_on_kitchen(tiny_kitchen, tmp_path):
    """``wldm reproduce --suite kitchen`` trains with the Kitchen experiment configs and evaluates."""
    from omegaconf import OmegaConf

    from wldm.config import load_config
    from wldm.reproduce import reproduce

    combo = KITCHEN.test_combos[0]
    cfg = load_config("reproduce", ["suite=kitchen", f"dataset={tiny_kitchen}", f"out_dir={tmp_path}",
                                    f"results_dir={tmp_path / 'results'}",
                                    "eval.max_episode_steps=20", f"eval.combos=[{combo}]"])
    OmegaConf.set_struct(cfg, False)
    cfg.quick.train = ["max_steps=2", "model.hidden=32", "model.layers=1", "model.heads=2", "windows.video_frames=16",
                       "windows.skill_max=4", "log.wandb=false", "log.progress=false"]
    cfg.quick.eval = {"videos_per_combo": 1, "runs_per_video": 1}
    cfg.tables.tiny = ["wldm"]
    text = reproduce("tiny", cfg, quick=True).read_text()
    assert f"| {combo} |" in text.splitlines()[2] and "| wldm (ordered) |" in text  # (after the bins and seeds)
    run_config = (tmp_path / "runs" / "kitchen-quick" / "wldm" / "config.yaml").read_text()
    assert "alpha2: 0.1" in run_config  # the Kitchen experiment's alpha2


def test_reproduce_rejects_a_dataset_of_the_other_suite(tiny_kitchen, tmp_path):
    from wldm.config import load_config
    from wldm.reproduce import reproduce

    with pytest.raises(ValueError, match="expected suite 'metaworld'"):  # (out_dir: nothing left in the repository)
        reproduce("table1", load_config("reproduce", [f"dataset={tiny_kitchen}", f"out_dir={tmp_path}"]))


def test_reproduce_refuses_rows_whose_alpha_never_switches_on_before_collecting(tmp_path):
    """table8's alpha1 is delayed to epoch 10 of Meta-World's 30; a 10-epoch Kitchen run would never use it."""
    from omegaconf import OmegaConf

    from wldm.config import load_config
    from wldm.reproduce import reproduce

    data = tmp_path / "kitchen-data"
    cfg = load_config("reproduce", ["suite=kitchen", f"dataset={data}", f"out_dir={tmp_path / 'out'}",
                                    f"results_dir={tmp_path / 'results'}"])
    with pytest.raises(ValueError, match=r"row 'wldm a1=0.1 a2=0.1': alpha1 \(delayed, on from epoch 10\) never "
                                         r"switches on in a 10-epoch kitchen run"):
        reproduce("table8", cfg)
    with pytest.raises(ValueError, match="never switches on in a 3-epoch"):  # --quick keeps the schedule's share
        reproduce("table8", cfg, quick=True)
    OmegaConf.set_struct(cfg, False)
    cfg.tables.typo = ["wldm", "wldmm"]
    with pytest.raises(ValueError, match=r"row 'wldmm': unknown method 'wldmm' for suite 'kitchen'; expected one of"):
        reproduce("typo", cfg)
    assert not data.exists() and not (tmp_path / "out").exists()  # refused before collecting or writing


@pytest.fixture(scope="module")
def perturbed_kitchen(tmp_path_factory):
    """One training combination, one demonstration, collected with DART perturbations (by the command line)."""
    from wldm.cli import main

    out = tmp_path_factory.mktemp("data") / "kitchen_dart"
    assert main(["collect", "--suite", "kitchen", "--out", str(out), "--combos", "KBTL", "--demos-per-combo", "1",
                 "--workers", "1", "--no-progress", "expert.dart_std=0.02"]) == 0
    return out


def test_labels_are_the_clean_expert_actions_and_the_executed_ones_carry_the_perturbation(perturbed_kitchen):
    """The stored ``action`` is the expert's clean action of each recorded state, ``executed_action`` what the
    env ran: a fresh expert of the episode's seed, fed the recorded states, gives both again."""
    from wldm.data import load_dataset
    from wldm.envs.kitchen_expert import KitchenExpert, KitchenExpertConfig

    data = load_dataset(perturbed_kitchen)
    assert data.meta["expert"]["dart_std"] == 0.02 and data.meta["expert"]["clean_labels"] is True
    episode = data.train.episode(0)
    seed = int(data.train.episodes["seed"][0])
    expert = KitchenExpert("KBTL", seed=np.random.SeedSequence([0, seed]), config=KitchenExpertConfig(dart_std=0.02))
    obs, done = episode["observation"].double().numpy(), episode["next", "task_completed"].numpy()
    executed, labels = [], []
    for t in range(len(obs)):
        executed.append(expert.act(obs[t], done[t - 1] if t else np.zeros(7, dtype=bool)))
        labels.append(expert.label)
    np.testing.assert_allclose(np.array(labels), episode["action"].numpy(), atol=1e-6)
    np.testing.assert_allclose(np.array(executed), episode["executed_action"].numpy(), atol=1e-6)
    gap = (episode["executed_action"] - episode["action"]).abs()
    # the arm's free-space moves were perturbed (mean gap 0.14; 0.01 from the transit noise alone) ...
    assert gap[:, :7].mean() > 0.05
    assert (gap[:, :7].amax(-1) == 0).float().mean() > 0.2  # ... not its grasps and articulations (46% of steps)
    assert gap[:, 7:].max() == 0  # ... and never the gripper


def test_a_collected_episode_replays_from_its_seed_to_the_same_states(perturbed_kitchen):
    """Resetting the env with the episode's seed and executing the stored ``executed_action`` reproduces
    every recorded observation and the task completions."""
    from wldm.data import load_dataset
    from wldm.envs import make_env

    data = load_dataset(perturbed_kitchen)
    episode = data.train.episode(0)
    seed = int(data.train.episodes["seed"][0])
    env = make_env(suite="kitchen", tasks="KBTL", episode_plan=[("KBTL", seed)], max_episode_steps=500)
    td = env.reset()
    for t in range(episode.shape[0]):
        assert torch.equal(td["observation"], episode["observation"][t]), f"step {t} differs"
        td["action"] = episode["executed_action"][t]
        td = env.step(td)
        assert torch.equal(td["next", "task_completed"], episode["next", "task_completed"][t])
        td = td["next"]
    env.close()
    # the labels alone do not replay: the perturbation changed the states
    env_labels = make_env(suite="kitchen", tasks="KBTL", episode_plan=[("KBTL", seed)], max_episode_steps=500)
    td = env_labels.reset()
    for t in range(50):
        td["action"] = episode["action"][t]
        td = env_labels.step(td)["next"]
    assert not torch.equal(td["observation"], episode["observation"][50])
    env_labels.close()


def test_unknown_expert_settings_are_refused_with_the_known_ones():
    from wldm.data.collect import CollectConfig
    from wldm.envs import expert_policy

    with pytest.raises(ValueError, match=r"\['dart_sdt'\] are not settings of the kitchen expert.*'dart_std'"):
        expert_policy("kitchen", config={"dart_sdt": 0.1})
    with pytest.raises(ValueError, match="not settings of the kitchen expert"):
        CollectConfig(suite="kitchen", expert={"dart_sdt": 0.1}).validate()
    with pytest.raises(ValueError, match="dart_scope must be 'free' or 'all'"):
        expert_policy("kitchen", config={"dart_scope": "some"})
    assert expert_policy("kitchen", config={"speed_range": [0.9, 1.0]}).config.speed_range == (0.9, 1.0)


def test_the_door_approaches_leave_no_still_arm_reach_steps():
    """Farther than 7 cm from the microwave's handle the arm meets its joint limits short of the pre-grasp,
    and within 1 cm of the hinge cabinet's handle the hand creeps: the expert then pushes on with a still
    arm until a no-progress count runs out, a wait that the observation does not show. The defaults
    leave no such step; the earlier distances (8-11 cm, 6 mm) bring the waits back."""
    from wldm.envs.check import run_expert_episode

    env = KitchenMultiEnv("MKSH")
    try:
        now = run_expert_episode(env, "MKSH", 0)
        before = run_expert_episode(env, "MKSH", 0, expert={"microwave_pregrasp": [0.08, 0.11],
                                                           "hinge_grasp_tol": 0.006})
    finally:
        env.close()
    assert now.ordered == before.ordered == 4
    assert now.stalled_steps.tolist() == [0, 0, 0, 0]
    assert before.stalled_steps[0] >= 5 and before.stalled_steps[3] >= 5, before.stalled_steps  # M, H


def test_door_settings_out_of_range_are_refused():
    from wldm.envs import expert_policy

    with pytest.raises(ValueError, match="microwave_pregrasp must be"):
        expert_policy("kitchen", config={"microwave_pregrasp": [0.07, 0.05]})
    with pytest.raises(ValueError, match="hinge_grasp_tol must be > 0"):
        expert_policy("kitchen", config={"hinge_grasp_tol": 0.0})
    with pytest.raises(ValueError, match=r"light_aim must be in \[-0.7, -0.45\]"):
        expert_policy("kitchen", config={"light_aim": -0.3})


def test_without_the_door_settle_the_hand_turns_in_to_the_microwave_sooner_and_still_completes_the_chain():
    from wldm.envs import expert_config
    from wldm.envs.check import run_expert_episode

    env = KitchenMultiEnv("MKSH")
    try:
        steps_to_grasp = {}
        for settle in (True, False):
            obs, info = env.reset(seed=0, options={"tasks": "MKSH"})
            expert = KitchenExpert("MKSH", seed=10_000, config=expert_config("kitchen", {"door_settle": settle}))
            for t in range(80):
                action = expert.act(obs, info["task_completed"])
                if action[7] < 0:  # the fingers close on the handle
                    break
                obs, *_, info = env.step(action)
            steps_to_grasp[settle] = t
        unsettled = run_expert_episode(env, "MKSH", 0, expert={"door_settle": False})
    finally:
        env.close()
    assert steps_to_grasp[False] <= steps_to_grasp[True] - 5, steps_to_grasp  # 29 against 42 steps
    assert unsettled.ordered == 4 and unsettled.stalled_steps[0] == unsettled.stalled_steps[3] == 0  # M, H


def test_the_posture_perturbation_moves_the_elbow_not_the_hand_and_leaves_the_labels_clean(env):
    """With ``posture_dart_std`` the executed arm step differs from the label by a step in the null space of
    the hand's Jacobian: the joints move, the hand (to first order) does not, the gripper not at all; the
    label is what an unperturbed expert of the same seed gives for the same state."""
    from wldm.envs.kitchen_control import _SERVO_RESPONSE, ACTION_SCALE
    from wldm.envs.kitchen_expert import KitchenExpertConfig

    perturbed = KitchenExpert("KBTL", seed=3, config=KitchenExpertConfig(posture_dart_std=0.05))
    twin = KitchenExpert("KBTL", seed=3)
    obs, info = env.reset(seed=3, options={"tasks": "KBTL"})
    kin, hand_moves, joint_moves, unprojected = KitchenKinematics(), [], [], []
    rng = np.random.default_rng(0)
    for _ in range(120):
        executed = perturbed.act(obs, info["task_completed"])
        unperturbed = twin.act(obs, info["task_completed"])
        np.testing.assert_array_equal(perturbed.label, twin.label)
        np.testing.assert_array_equal(executed[7:], unperturbed[7:])
        kin.update(obs)
        dq = (executed[:7] - unperturbed[:7]) * ACTION_SCALE * _SERVO_RESPONSE  # [7] the perturbation's joint step
        if np.all(np.abs(executed[:7]) < 1) and np.all(np.abs(unperturbed[:7]) < 1):  # neither clipped
            joint_moves.append(np.linalg.norm(dq))
            hand_moves.append(np.linalg.norm(kin.jacobian()[:3] @ dq))  # m
            raw = rng.normal(size=7)  # a joint step of another direction, for scale
            unprojected.append(np.linalg.norm(kin.jacobian()[:3] @ raw) / np.linalg.norm(raw))
        obs, _, terminated, truncated, info = env.step(executed)
        if terminated or truncated:
            break
    joint_moves, hand_moves = np.array(joint_moves), np.array(hand_moves)
    assert len(joint_moves) > 60 and np.median(joint_moves) > 0.01  # rad per step: the elbow is pushed ...
    # ... and the hand barely: a tenth of what a step of a random direction moves it (m per rad)
    assert np.median(hand_moves / joint_moves) < 0.1 * np.median(unprojected)


def test_posture_perturbation_settings_out_of_range_are_refused():
    from wldm.envs import expert_policy

    with pytest.raises(ValueError, match="posture_dart_std must be >= 0"):
        expert_policy("kitchen", config={"posture_dart_std": -0.1})
    with pytest.raises(ValueError, match=r"posture_dart_corr in \[0, 1\)"):
        expert_policy("kitchen", config={"posture_dart_std": 0.1, "posture_dart_corr": 1.0})
