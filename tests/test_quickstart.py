"""``make run``'s main job: the committed quick-profile policies, checked at load, evaluated beside the brief runs."""

import json
import shutil

import pytest
import torch

from wldm.checkpoint import export_policy, load_checkpoint, parts_from_checkpoint
from wldm.config import load_config
from wldm.quickstart import PRETRAINED_DIR, load_pretrained, run


def test_the_committed_policies_are_the_files_their_manifest_names():
    manifest = json.loads((PRETRAINED_DIR / "manifest.json").read_text())
    assert "wldm reproduce table1 --quick" in manifest["made_by"] and set(manifest["policies"]) == {"wldm", "vbet"}
    for method in ("wldm", "vbet"):
        state = load_pretrained(method)
        assert state["method"] == method and state["step"] == manifest["policies"][method]["step"] > 0
        parts = parts_from_checkpoint(state)
        assert parts.prior is None and parts.skill_head is None  # execution only


def test_a_committed_policy_that_differs_from_its_manifest_is_refused(tmp_path):
    copy = tmp_path / "quickstart"
    shutil.copytree(PRETRAINED_DIR, copy)
    data = bytearray((copy / "vbet.pt").read_bytes())
    data[-100] ^= 0xFF
    (copy / "vbet.pt").write_bytes(bytes(data))
    with pytest.raises(ValueError, match=r"vbet.pt is not the file its manifest names \(SHA-256 differs\)"):
        load_pretrained("vbet", copy)
    shutil.copy(PRETRAINED_DIR / "vbet.pt", copy / "vbet.pt")
    manifest = json.loads((copy / "manifest.json").read_text())
    manifest["policies"]["vbet"]["dataset_hash"] = "0" * 64  # the file is right, but it trained on other data
    (copy / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ValueError, match=r"its dataset_hash c26db4306e81 is not its manifest's 000000000000"):
        load_pretrained("vbet", copy)
    with pytest.raises(ValueError, match=r"no committed 'vdt' policy"):
        load_pretrained("vdt", copy)


def test_an_exported_policy_acts_as_the_checkpoint_it_came_from(tmp_path):
    from tiny_runs import small_cfg

    from wldm.data.collect import CollectConfig, collect
    from wldm.envs import make_env
    from wldm.train import train

    data = collect(CollectConfig(combos=["DOWB", "ODWB"], demos_per_combo=1, workers=1, n_clusters=8),
                   tmp_path / "mw", progress=False)
    run_dir = train(small_cfg(data, tmp_path / "run", "max_steps=3"))
    export_policy(run_dir / "last.pt", tmp_path / "policy.pt")
    assert (tmp_path / "policy.pt").stat().st_size < (run_dir / "last.pt").stat().st_size / 3
    demo = (torch.randn(40, 20), torch.tensor([1, 0, 3, 2]))
    actions = []
    for path in (run_dir / "last.pt", tmp_path / "policy.pt"):
        env = make_env(tasks="ODWB", seed=0, demos=[demo], demo_frames=16, max_episode_steps=20)
        actions.append(env.rollout(20, parts_from_checkpoint(load_checkpoint(path)).policy())["action"])
    assert actions[0].abs().sum() > 0 and torch.equal(actions[0], actions[1])


def test_the_main_job_evaluates_the_committed_policies_and_writes_a_rollout_gif(tmp_path, capsys):
    cfg = load_config("quickstart", [f"out_dir={tmp_path}", "collect.combos=[DOWB,ODWB]", "collect.demos_per_combo=1",
                                     "collect.workers=1", "methods=[]", "pretrained.methods=[vbet]",
                                     "eval.max_episode_steps=40", "pretrained.runs_per_video=1"])
    reports = run(cfg)
    out = capsys.readouterr().out
    assert "| vbet (committed, 7896 steps) (ordered) | " in out and "| expert (ordered) | " in out
    assert "on the 1 training orders, 1 episode each" in out and "| vbet (committed, 7896 steps) | " in out
    gif = tmp_path / "videos" / "ODWB.gif"
    assert gif.is_file() and f"rollout of the committed vbet beside its demonstration: {gif}" in out
    assert set(reports) == {"vbet (committed, 7896 steps)", "expert", "vbet (committed, 7896 steps) (training orders)",
                            "expert (training orders)"}
