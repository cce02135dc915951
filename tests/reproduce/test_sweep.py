"""``wldm train -m``: a sweep of training runs through Hydra's multirun (the basic launcher here), one run
directory per job named by the swept overrides, every job's config checked before any job starts."""

from pathlib import Path

import pytest

from wldm.checkpoint import load_checkpoint
from wldm.cli import main
from wldm.data.collect import CollectConfig, collect

SMALL = ["model.hidden=16", "model.layers=1", "model.heads=2", "windows.video_frames=16", "windows.future_max=24",
         "windows.skill_max=4", "batch_size=64", "log.progress=false", "log.wandb=false"]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    return collect(CollectConfig(combos=["DOWB", "ODWB"], demos_per_combo=1, workers=1, n_clusters=8),
                   tmp_path_factory.mktemp("tiny") / "mw", progress=False)


def test_a_sweep_trains_one_run_per_combination_in_its_own_directory(tiny, tmp_path):
    sweep = tmp_path / "sweep"
    assert main(["train", "-m", "experiment=mw", "method=wldm,vbet", "seed=0,1", f"dataset={tiny}", "max_steps=2",
                 *SMALL, f"hydra.sweep.dir={sweep}"]) == 0
    runs = sorted(p.name for p in sweep.iterdir() if p.is_dir())
    assert runs == ["method=vbet,seed=0", "method=vbet,seed=1", "method=wldm,seed=0", "method=wldm,seed=1"]
    for run in runs:
        state = load_checkpoint(sweep / run / "last.pt")
        method, seed = (part.split("=")[1] for part in run.split(","))
        assert (state["method"], state["seed"], state["step"]) == (method, int(seed), 2)
        assert state["config"]["out_dir"] == str(sweep / run)


def test_a_sweep_with_one_bad_job_is_refused_before_any_job_runs(tiny, tmp_path):
    sweep = tmp_path / "sweep"
    with pytest.raises(ValueError, match="max_steps must be null or an integer >= 1, got 0"):
        main(["train", "-m", "experiment=mw", "max_steps=2,0", f"dataset={tiny}", *SMALL, f"hydra.sweep.dir={sweep}"])
    with pytest.raises(Exception, match=r"'methd' \(did you mean 'method'\?\)"):
        main(["train", "-m", "experiment=mw", "+methd=vbet", "seed=0,1", f"dataset={tiny}", *SMALL,
              f"hydra.sweep.dir={sweep}"])
    assert not sweep.exists()
