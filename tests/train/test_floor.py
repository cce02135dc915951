"""The state-only BC floor: its training windows, its executed policy, and the run that writes floor.json."""

import json

import pytest
import torch

from wldm.envs.tasks import KITCHEN


@pytest.fixture(scope="module")
def tiny_train_kitchen(tmp_path_factory):
    """One training combination, one demonstration."""
    from wldm.data.collect import CollectConfig, collect

    cfg = CollectConfig(suite="kitchen", combos=["KBTL"], demos_per_combo=1, workers=1)
    return collect(cfg, tmp_path_factory.mktemp("data") / "kitchen", progress=False)


def test_history_windows_hold_the_last_observations_clamped_at_the_episode_start(tiny_train_kitchen):
    from wldm.data import load_dataset
    from wldm.floor import history_windows

    data = load_dataset(tiny_train_kitchen)
    obs, order, action = history_windows(data.train, history=4)
    episode = data.train.episode(0)
    T = episode.shape[0]
    assert obs.shape == (T, 4, 59) and order.shape == (T, 4) and action.shape == (T, 9)
    assert torch.equal(obs[10], episode["observation"][7:11])  # o_7 .. o_10, the newest last
    assert torch.equal(obs[1], episode["observation"][[0, 0, 0, 1]])  # before the start: the first one repeated
    assert torch.equal(action[10], episode["action"][10])
    assert order[0].tolist() == [KITCHEN.letters.index(c) for c in "KBTL"]


def test_the_executed_policy_sees_the_training_windows(tiny_train_kitchen):
    """Acting step by step over a demonstration, the policy's actions are those of the net on the training
    windows of the same steps: its history is the training input (restarted where ``is_init`` is set)."""
    from tensordict import TensorDict

    from wldm.data import load_dataset
    from wldm.floor import FloorConfig, build_floor, history_windows
    from wldm.modules.state_bc import StateBCPolicy

    data = load_dataset(tiny_train_kitchen)
    torch.manual_seed(0)
    net, head = build_floor(data, FloorConfig(history=3, hidden=32))
    obs, order, _ = history_windows(data.train, history=3)
    expected = head.act(net(obs, order))  # [T, 9]
    policy = StateBCPolicy(net, head)
    episode = data.train.episode(0)
    acted = []
    for start in (True, False):  # a second episode after the first: the history restarts at is_init
        for t in range(30):
            td = TensorDict({"observation": episode["observation"][t][None], "task_order": order[t][None],
                             "is_init": torch.tensor([t == 0])}, batch_size=[1])
            acted.append(policy(td)["action"][0])
    acted = torch.stack(acted)
    torch.testing.assert_close(acted[:30], expected[:30].clamp(-1, 1))
    torch.testing.assert_close(acted[30:], expected[:30].clamp(-1, 1))


def test_run_floor_fits_and_writes_its_record(tiny_train_kitchen, tmp_path):
    """A short fit of one demonstration lowers the loss several-fold; the closed-loop run on the training
    combination writes floor.json with the success counts, the first-task rate and the fit."""
    from wldm.floor import FloorConfig, run_floor

    cfg = FloorConfig(steps=300, batch_size=128, hidden=64, runs_per_video=1, max_episode_steps=30)
    record = run_floor(tiny_train_kitchen, tmp_path, cfg, progress=False)
    saved = json.loads((tmp_path / "floor.json").read_text())
    assert saved["summary"] == record["summary"] and list(saved["per_combo"]) == ["KBTL"]
    assert len(saved["episodes"]) == 1 and saved["episodes"][0]["steps"] == 30
    assert 0.0 <= saved["first_task_rate"] <= 1.0 and saved["dataset_hash"]
    curve = saved["fit"]["curve"]
    assert curve[0]["step"] == 1 and curve[-1]["step"] == 300
    assert curve[-1]["loss_bc"] < 0.3 * curve[0]["loss_bc"], curve


def test_the_command_runs_on_the_threads_it_is_given_and_refuses_none(tiny_train_kitchen, tmp_path, capsys):
    from wldm.floor import main

    before = torch.get_num_threads()
    try:
        assert main(["--data", str(tiny_train_kitchen), "--out", str(tmp_path), "--no-progress", "--threads", "1",
                     "--steps", "5", "--hidden", "16", "--runs-per-video", "1", "--max-episode-steps", "5"]) == 0
        assert torch.get_num_threads() == 1 and (tmp_path / "floor.json").exists()
    finally:
        torch.set_num_threads(before)
    with pytest.raises(SystemExit):
        main(["--data", str(tiny_train_kitchen), "--out", str(tmp_path / "no"), "--threads", "0"])
    assert "--threads must be >= 1, got 0" in capsys.readouterr().err and not (tmp_path / "no").exists()


def test_hidden_observation_dims_do_not_reach_the_floor(tiny_train_kitchen):
    from wldm.data import load_dataset
    from wldm.floor import FloorConfig, build_floor, history_windows

    data = load_dataset(tiny_train_kitchen)
    obs, order, _ = history_windows(data.train, history=4)
    obs = obs[:16]
    changed = obs.clone()
    changed[..., 9:18] += torch.randn_like(changed[..., 9:18]) * 5
    for hide, same in (("9:18,39:59", True), ("", False)):
        torch.manual_seed(0)
        net, _ = build_floor(data, FloorConfig(hide_dims=hide))
        assert torch.equal(net(obs, order[:16]), net(changed, order[:16])) is same
    with pytest.raises(ValueError, match="outside the 59 observation dims"):
        build_floor(data, FloorConfig(hide_dims="50:60"))
    with pytest.raises(ValueError, match="expected ranges 'a:b'"):
        build_floor(data, FloorConfig(hide_dims="9-18"))


def test_label_consistency_sees_labels_that_nearby_states_do_not_predict(tmp_path_factory):
    """Two demonstrations of one combination: as collected their close states carry close labels; with one
    demonstration's arm actions negated, the same close pairs carry labels far apart."""
    from dataclasses import replace

    from wldm.data import load_dataset
    from wldm.data.collect import CollectConfig, collect
    from wldm.floor import label_consistency

    path = collect(CollectConfig(suite="kitchen", combos=["KBTL"], demos_per_combo=2, workers=1),
                   tmp_path_factory.mktemp("data") / "kitchen2", progress=False)
    split = load_dataset(path).train
    clean = label_consistency(split, queries_per_combo=100)
    steps = split.steps.clone()
    second = slice(int(split.episodes["start"][1]), int(split.episodes["start"][1] + split.episodes["length"][1]))
    steps["action"][second, :7] = -steps["action"][second, :7]
    flipped = label_consistency(replace(split, steps=steps), queries_per_combo=100)
    assert clean["pairs"] == flipped["pairs"] == 100
    assert clean["median_obs_distance"] == flipped["median_obs_distance"]  # the same pairs: only labels changed
    assert clean["close_label_jump_rate"] < 0.2, clean
    assert flipped["close_action_distance"] > 3 * clean["close_action_distance"], (clean, flipped)


def test_input_noise_perturbs_the_training_observations_and_spares_hidden_dims(tiny_train_kitchen):
    """Same seed, same batches: noise on the observations changes what the floor learns; a hidden dim
    (std set to infinity) gets none, so the loss stays finite; a negative std is refused."""
    from dataclasses import replace

    from wldm.data import load_dataset
    from wldm.floor import FloorConfig, train_floor

    data = load_dataset(tiny_train_kitchen)
    cfg = FloorConfig(steps=20, batch_size=16, hidden=32, hide_dims="9:18")
    clean, _ = train_floor(data, cfg, log_every=5)
    again, _ = train_floor(data, cfg, log_every=5)
    noisy, fit = train_floor(data, replace(cfg, input_noise=0.5), log_every=5)
    first = "mlp.0.weight"
    assert torch.equal(clean.net.state_dict()[first], again.net.state_dict()[first])
    assert not torch.allclose(clean.net.state_dict()[first], noisy.net.state_dict()[first])
    assert all(torch.isfinite(torch.tensor(point["loss_bc"])) for point in fit["curve"])
    with pytest.raises(ValueError, match="input_noise must be >= 0"):
        FloorConfig(input_noise=-0.1)


def test_the_floor_trains_on_a_cosine_or_a_constant_learning_rate(tiny_train_kitchen):
    """Same seed, same batches: the schedule alone changes the fit; an unknown schedule is refused."""
    from dataclasses import replace

    from wldm.data import load_dataset
    from wldm.floor import FloorConfig, train_floor

    data = load_dataset(tiny_train_kitchen)
    cfg = FloorConfig(steps=20, batch_size=16, hidden=32)
    cosine, _ = train_floor(data, cfg, log_every=5)
    constant, _ = train_floor(data, replace(cfg, lr_schedule="constant"), log_every=5)
    first = "mlp.0.weight"
    assert not torch.allclose(cosine.net.state_dict()[first], constant.net.state_dict()[first])
    with pytest.raises(ValueError, match=r"lr_schedule must be one of \['constant', 'cosine'\]"):
        FloorConfig(lr_schedule="linear")
