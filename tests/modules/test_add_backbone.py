"""The README's "Add a backbone" section, run as written: its trunk module and method YAML written to a
user's folder, its two commands run through the CLI (with a tiny dataset and model appended)."""

import json
import shlex
import sys
from pathlib import Path

import pytest

from readme_blocks import enter_user_folder, write_section
from wldm.cli import main
from wldm.data.collect import CollectConfig, collect

README = Path(__file__).resolve().parents[2] / "README.md"
SMALL = ["model.hidden=32", "model.layers=1", "model.heads=2", "windows.video_frames=16", "windows.future_max=24",
         "windows.skill_max=4", "batch_size=64", "log.progress=false", "log.wandb=false"]


@pytest.fixture
def user_folder(tmp_path, monkeypatch):
    """A working directory with the section's files at the paths their first lines name."""
    commands, exports = write_section(README, "Add a backbone", tmp_path)
    enter_user_folder(monkeypatch, tmp_path, exports)
    yield tmp_path, commands
    sys.modules.pop("my_pkg.my_trunk", None)
    sys.modules.pop("my_pkg", None)
    from wldm.modules.trunks import TRUNKS

    TRUNKS.pop("meanpool", None)


def test_the_readmes_backbone_trains_and_evaluates_from_outside_wldm(user_folder, tmp_path_factory):
    folder, commands = user_folder
    data = collect(CollectConfig(combos=["DOWB", "ODWB"], demos_per_combo=1, workers=1, n_clusters=8),
                   tmp_path_factory.mktemp("data") / "mw", progress=False)
    assert [c.split()[:2] for c in commands] == [["wldm", "train"], ["wldm", "eval"]]
    train_args = shlex.split(commands[0])[1:]
    assert "max_steps=300" in train_args
    train_args[train_args.index("max_steps=300")] = "max_steps=3"
    assert main([*train_args, f"dataset={data}", *SMALL]) == 0
    state = json.loads((folder / "runs" / "meanpool" / "progress.json").read_text())
    assert state["step"] == 3
    from wldm.checkpoint import load_checkpoint

    ckpt = load_checkpoint(folder / "runs" / "meanpool" / "last.pt")
    assert ckpt["policy_config"]["backbone"] == "meanpool" and ckpt["config"]["imports"] == ["my_pkg.my_trunk"]
    # evaluation in a fresh state: the trunk unregistered, its module not imported; the user names it again
    sys.modules.pop("my_pkg.my_trunk")
    from wldm.modules.trunks import TRUNKS

    TRUNKS.pop("meanpool")
    eval_args = shlex.split(commands[1])[1:]
    assert "imports=[my_pkg.my_trunk]" in eval_args  # (without, the checkpoint's own imports are refused)
    assert main([*eval_args, "combos=[ODWB]", "videos_per_combo=1", "runs_per_video=1", "max_episode_steps=15",
                 "progress=false"]) == 0
    results = json.loads((folder / "runs" / "meanpool" / "eval" / "results.json").read_text())
    assert [e["steps"] for e in results["episodes"]] == [15] and "meanpool" in TRUNKS
    # a table row of it, beside none of wldm's (the section's reproduce command, on the tiny data)
    sys.modules.pop("my_pkg.my_trunk")
    TRUNKS.pop("meanpool")
    quick = "[" + ",".join(f"'{o}'" for o in ["max_steps=2", *SMALL]) + "]"
    assert main(["reproduce", "mine", "--config-dir", "my_configs", "--quick", "imports=[my_pkg.my_trunk]",
                 "+tables.mine=[my_backbone]", f"dataset={data}", "out_dir=outputs", "results_dir=null",
                 f"quick.train={quick}", "quick.eval={videos_per_combo: 1, runs_per_video: 1}",
                 "eval.max_episode_steps=15", "eval.combos=[ODWB]", "eval.bins=[argmax]"]) == 0
    table = (folder / "outputs" / "mine-mw-quick" / "table.md").read_text()
    assert "| my_backbone (ordered) |" in table
    assert load_checkpoint(folder / "outputs" / "runs" / "mw-quick" / "my_backbone" / "last.pt")[
        "policy_config"]["backbone"] == "meanpool"


def test_a_trunk_with_only_forward_acts_as_its_forward_over_the_window(user_folder):
    """The fallback execution (no ``video_cache``/``step`` of its own) gives the full forward's last step."""
    import torch

    from wldm.config import import_modules
    from wldm.modules.trunks import make_trunk

    import_modules(["my_pkg.my_trunk"])
    trunk = make_trunk("meanpool", hidden=16, layers=1, heads=2).eval()
    video, valid = torch.randn(3, 8, 16), torch.rand(3, 8) > 0.3
    obs, obs_mask = torch.randn(3, 5, 16), torch.ones(3, 5, dtype=torch.bool)
    cache = trunk.video_cache(video, valid, batch=3, window=5)
    assert torch.allclose(trunk.step(cache, obs, obs_mask), trunk(video, valid, obs, obs_mask)[:, -1])
    # the video matters: another video gives other features
    assert not torch.allclose(trunk.step(trunk.video_cache(torch.randn(3, 8, 16), valid, 3, 5), obs, obs_mask),
                              trunk.step(cache, obs, obs_mask))


def test_imports_and_config_dirs_fail_clearly(user_folder):
    from wldm.config import add_config_dir, import_modules

    with pytest.raises(ModuleNotFoundError, match=r"imports: cannot import 'my_pkg.nothing_here'"):
        import_modules(["my_pkg.nothing_here"])
    with pytest.raises(FileNotFoundError, match=r"--config-dir .*no_such_folder: no such folder"):
        add_config_dir("no_such_folder")
