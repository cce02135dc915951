import numpy as np
import torch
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


@pytest.fixture(scope="module")
def clean_label_data(tmp_path_factory):
    """One training order, one demonstration, labelled with the expert's action before its noise."""
    from wldm.cli import main

    out = tmp_path_factory.mktemp("data") / "mw_clean"
    assert main(["collect", "--suite", "metaworld", "--out", str(out), "--combos", "DOWB", "--demos-per-combo", "1",
                 "--workers", "1", "--no-progress", "expert.clean_labels=true"]) == 0
    return out


def test_clean_labels_are_the_actions_before_the_noise_and_the_executed_ones_replay(clean_label_data):
    """``action`` is the expert's noiseless action of each recorded state, ``executed_action`` what the env ran:
    a fresh expert of the episode's seed gives both again, and the executed actions replay the episode."""
    from wldm.data import load_dataset
    from wldm.envs import make_env
    from wldm.envs.metaworld_expert import ExpertConfig

    data = load_dataset(clean_label_data)
    assert data.meta["expert"]["clean_labels"] is True
    episode = data.train.episode(0)
    seed = int(data.train.episodes["seed"][0])
    expert = MetaWorldExpert("DOWB", seed=np.random.SeedSequence([0, seed]), config=ExpertConfig(clean_labels=True))
    obs, done = episode["observation"].double().numpy(), episode["next", "task_completed"].numpy()
    executed, labels = [], []
    for t in range(len(obs)):
        executed.append(expert.act(obs[t], done[t - 1] if t else np.zeros(4, dtype=bool)))
        labels.append(expert.label)
    np.testing.assert_array_equal(np.array(labels), episode["action"].numpy())
    np.testing.assert_array_equal(np.array(executed), episode["executed_action"].numpy())
    gap = (episode["executed_action"] - episode["action"]).abs()
    assert 0.03 < gap[:, :3].mean() < 0.15  # the AR(1) noise of std 0.1, where the clip leaves it
    assert gap[:, 3].max() == 0  # never on the gripper
    # the noise is what the previous executed action predicts and the label does not carry
    noise = (episode["executed_action"] - episode["action"])[:, :3]
    corr = torch.corrcoef(torch.stack([noise[1:].flatten(), noise[:-1].flatten()]))[0, 1]
    assert corr > 0.5

    env = make_env(suite="metaworld", tasks="DOWB", episode_plan=[("DOWB", seed)])
    td = env.reset()
    for t in range(episode.shape[0]):
        assert torch.equal(td["observation"], episode["observation"][t]), f"step {t} differs"
        td["action"] = episode["executed_action"][t]
        td = env.step(td)["next"]
    assert int(td["success_count"]) == 4
    env.close()


def test_default_labels_are_the_executed_actions(env):
    """Without clean labels the label is what ran (no ``executed_action`` beside it)."""
    from wldm.envs import expert_policy

    assert "expert_action" not in expert_policy("metaworld", seed=0).out_keys
    assert "expert_action" in expert_policy("metaworld", seed=0, config={"clean_labels": True}).out_keys
    obs, info = env.reset(seed=0, options={"tasks": "ODWB"})
    expert = MetaWorldExpert("ODWB", seed=3)
    a = expert.act(obs, info["task_completed"])
    np.testing.assert_array_equal(a, expert.label)


def test_a_trunk_reads_the_executed_actions_as_its_history_when_the_method_says_so(clean_label_data):
    """``past_actions: executed``: V-DT's action history is what the expert executed, its targets the clean
    labels; the default reads the labels, and data without executed actions is refused by name."""
    from wldm.config import load_config
    from wldm.data import WindowSpec, load_dataset
    from wldm.methods import build

    data = load_dataset(clean_label_data)
    small = ["model.hidden=16", "model.layers=1", "model.heads=2", "windows.video_frames=16"]
    spec = WindowSpec(window=8, video_frames=16, future_min=6, future_max=12, skill_max=4)
    batch = next(iter(data.train.sampler(8, spec=spec, seed=0)))
    assert not torch.equal(batch["executed_action"], batch["action"])
    losses = {}
    for past in ("label", "executed"):
        cfg = load_config("train", ["experiment=mw", "method=vdt", f"dataset={clean_label_data}", *small,
                                    "windows.window=8", "windows.future_min=6", "windows.future_max=12",
                                    "windows.skill_max=4",
                                    f"+method.past_actions={past}"])
        torch.manual_seed(0)
        _, loss = build(cfg, data)
        loss.eval()
        other = batch.clone()
        other["executed_action"] = torch.zeros_like(other["executed_action"])
        losses[past] = (loss(batch)["loss_bc"].item(), loss(other)["loss_bc"].item())
    assert losses["label"][0] == losses["label"][1]  # the labels are its history: the executed ones unread
    assert losses["executed"][0] != losses["executed"][1]  # the executed ones are
    from wldm.data.collect import CollectConfig, collect

    # data whose labels are the executed actions has no executed_action

    plain = collect(CollectConfig(combos=["DOWB"], demos_per_combo=1, workers=1, n_clusters=8),
                    clean_label_data.parent / "plain", progress=False)
    cfg = load_config("train", ["experiment=mw", "method=vdt", f"dataset={plain}", *small,
                                "+method.past_actions=executed"])
    with pytest.raises(ValueError, match=r"reads the executed actions \(past_actions: executed\), and .*plain has "
                                         r"none"):
        build(cfg, load_dataset(plain))
