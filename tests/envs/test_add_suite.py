"""The README's "Add a suite" section, run as written: its suite module and experiment YAML written to a
user's folder, its four commands run through the CLI (with fewer demonstrations, episodes and steps)."""

import json
import shlex
import sys
from pathlib import Path

import numpy as np
import pytest

from readme_blocks import enter_user_folder, write_section
from wldm.cli import main

README = Path(__file__).resolve().parents[2] / "README.md"
SMALL = ["model.hidden=32", "model.layers=1", "model.heads=2", "windows.video_frames=16", "windows.future_max=24",
         "windows.skill_max=4", "batch_size=64", "log.progress=false", "log.wandb=false"]


def forget_suite() -> None:
    """This process as a fresh one: the suite unregistered, its module not imported."""
    from wldm.envs import unregister_suite

    unregister_suite("drawer_button")
    sys.modules.pop("my_pkg.drawer_button", None)
    sys.modules.pop("my_pkg", None)


@pytest.fixture
def user_folder(tmp_path, monkeypatch):
    commands, exports = write_section(README, "Add a suite", tmp_path)
    enter_user_folder(monkeypatch, tmp_path, exports)  # (collection's worker processes find my_pkg through it)
    yield tmp_path, commands
    forget_suite()


def test_the_readmes_suite_is_collected_checked_trained_and_evaluated_from_outside_wldm(user_folder, capsys):
    folder, commands = user_folder
    assert [c.split()[:2] for c in commands] == [["wldm", "collect"], ["wldm", "check"], ["wldm", "train"],
                                                 ["wldm", "eval"]]
    collect_args = shlex.split(commands[0])[1:]
    assert main([*collect_args, "--demos-per-combo", "1", "--no-progress", "n_clusters=8"]) == 0
    meta = json.loads((folder / "data" / "drawer_button" / "meta.json").read_text())
    # two worker processes (the default), each given the suite by unpickling its definition
    assert meta["suite"] == "drawer_button" and meta["config"]["workers"] == 2
    assert meta["split"] == {"train": ["DB"], "test": ["BD"]}
    from wldm.data import load_dataset

    data = load_dataset(folder / "data" / "drawer_button")
    for split, combo in ((data.train, "DB"), (data.test, "BD")):
        steps = split.episode(0)
        # the expert did both tasks, in the combination's order, in the suite's task ids
        assert steps["next", "success_count"][-1].item() == 2
        first = steps["current_task"][0].item()
        assert first == "DB".index(combo[0]) and steps["current_task"][-1].item() == 1 - first

    forget_suite()
    check_args = shlex.split(commands[1])[1:]
    assert "--episodes" in check_args
    check_args[check_args.index("--episodes") + 1] = "2"
    capsys.readouterr()
    assert main([*check_args, "--render-episodes", "0"]) == 0
    out = capsys.readouterr().out
    assert "all orders: 4/4 episodes (100.0%) completed all 2 tasks in order" in out and "PASS" in out

    forget_suite()
    train_args = shlex.split(commands[2])[1:]
    train_args[train_args.index("max_steps=300")] = "max_steps=3"
    assert main([*train_args, *SMALL]) == 0
    from wldm.checkpoint import load_checkpoint

    ckpt = load_checkpoint(folder / "runs" / "drawer_button" / "last.pt")
    assert ckpt["config"]["env"]["suite"] == "drawer_button" and ckpt["config"]["imports"] == ["my_pkg.drawer_button"]

    forget_suite()
    eval_args = shlex.split(commands[3])[1:]
    assert main([*eval_args, "videos_per_combo=1", "runs_per_video=1", "max_episode_steps=15", "progress=false"]) == 0
    results = json.loads((folder / "runs" / "drawer_button" / "eval" / "results.json").read_text())
    assert [(e["combo"], e["steps"]) for e in results["episodes"]] == [("BD", 15)]


def test_a_suite_is_registered_once_and_an_unknown_one_is_refused_by_name():
    from wldm.envs import KITCHEN, SuiteDefinition, register_suite, suite_definition

    mw = suite_definition("metaworld")
    assert register_suite(mw) is mw  # the same definition again: a module imported twice
    other = SuiteDefinition(tasks=mw.tasks, scene=KITCHEN.name, expert=mw.expert, max_episode_steps=10,
                            demos_per_combo=1, experiment="mw")
    with pytest.raises(ValueError, match="suite 'metaworld' is already registered"):
        register_suite(other)
    with pytest.raises(ValueError, match=r"unknown suite 'nosuch'; expected one of \['kitchen', 'metaworld'\]"):
        suite_definition("nosuch")
    with pytest.raises(ValueError, match="max_episode_steps must be positive"):
        SuiteDefinition(tasks=mw.tasks, scene=mw.scene, expert=mw.expert, max_episode_steps=0, demos_per_combo=1,
                        experiment="mw")
    with pytest.raises(ValueError, match=r"required is a share in \[0, 1\]"):
        SuiteDefinition(tasks=mw.tasks, scene=mw.scene, expert=mw.expert, max_episode_steps=1, demos_per_combo=1,
                        experiment="mw", required=90)


def test_the_builtin_suites_carry_what_collection_and_the_check_used_to_hard_code():
    """The numbers the registry replaced (the collection defaults, the check's thresholds, the data paths)."""
    from wldm.envs import suite_definition

    mw, kitchen = suite_definition("metaworld"), suite_definition("kitchen")
    assert (mw.max_episode_steps, mw.demos_per_combo, mw.max_passes, mw.camera) == (1000, 20, 4, "wldm_front")
    assert (kitchen.max_episode_steps, kitchen.demos_per_combo, kitchen.max_passes, kitchen.camera) == (500, 24, 10, None)
    assert (mw.required, mw.required_per_combo, kitchen.required, kitchen.required_per_combo) == (0.97, 0.9, 0.9, 0.7)
    assert (mw.default_dataset, kitchen.default_dataset) == ("data/mw", "data/kitchen")
    assert mw.scene_class().__name__ == "MetaWorldMultiEnv" and kitchen.expert_class().__name__ == "KitchenExpertPolicy"
    assert np.array_equal(mw.expert_class()(seed=0).make_expert(np.array([2, 0]), 0).tasks, [2, 0])
