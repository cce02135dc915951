"""`wldm analyze`: per-task turn counts of evaluations, WL-DM's KL per dimension, and h_v probes."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from wldm.analyze import main as analyze
from wldm.analyze.orders import by_task_in_order, second_task_choices
from wldm.data.collect import CollectConfig, collect
from wldm.quickstart import PRETRAINED_DIR

ROOT = Path(__file__).resolve().parents[2]
EVALS = [ROOT / "results" / "runs" / "mw_standardise" / f"vbet_standardise_seed{s}-heldout-argmax.json" for s in (0, 1)]


@pytest.fixture(scope="module")
def tiny_mw(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("analyze") / "mw"
    return collect(CollectConfig(combos=["DOWB", "BODW", "ODWB"], demos_per_combo=1, workers=1, n_clusters=8), out,
                   progress=False)


def test_turns_counts_each_tasks_turns_over_the_seeds_files(capsys):
    assert analyze(["turns", "V-BET=" + ",".join(map(str, EVALS)), "--second"]) == 0
    line = capsys.readouterr().out.splitlines()[-1]
    saved = [json.loads(p.read_text()) for p in EVALS]
    episodes = [e for s in saved for e in s["episodes"]]
    ordered = [s["summary"]["ordered_mean"] for s in saved]
    assert line.startswith(f"| V-BET | {np.mean(ordered):.2f} ± {np.std(ordered):.2f} | {ordered[0]:.2f} / {ordered[1]:.2f} |")
    for task, tally in by_task_in_order(episodes).items():  # pooled over both seeds' episodes
        assert f"{task} {tally['done']}/{tally['attempts']}" in line
    c = second_task_choices(episodes)
    assert f"{c['first_done']}/{c['episodes']}: the demanded second {c['right_second']}," in line


def test_turns_refuses_a_row_without_files():
    with pytest.raises(SystemExit):
        analyze(["turns", "no-files"])


@pytest.fixture(scope="module")
def wldm_run(tiny_mw, tmp_path_factory) -> Path:
    """A WL-DM training checkpoint (its prior included, which an exported policy drops)."""
    from wldm.config import load_config
    from wldm.train import train

    out = tmp_path_factory.mktemp("analyze") / "wldm"
    train(load_config("train", ["experiment=mw", "method=wldm", f"dataset={tiny_mw}", f"out_dir={out}",
                                "model.hidden=32", "model.layers=1", "model.heads=2", "windows.video_frames=16",
                                "windows.future_max=24", "windows.skill_max=4", "batch_size=64", "max_steps=3",
                                "log.progress=false", "log.wandb=false", "ib_alphas.alpha1=1.0e-3"]))
    return out / "last.pt"


def test_kl_profiles_a_wldm_checkpoint_and_refuses_another(tiny_mw, wldm_run, capsys):
    assert analyze(["kl", str(tiny_mw), str(wldm_run), "--batches", "2"]) == 0
    row = capsys.readouterr().out.splitlines()[-1]
    total, dims = re.match(r"\| \S+ \| ([0-9.]+) \| (\d+) \|", row).groups()
    assert float(total) > 0 and int(dims) > 1
    with pytest.raises(ValueError, match="has no KL; expected a WL-DM one"):
        analyze(["kl", str(tiny_mw), str(PRETRAINED_DIR / "vbet.pt"), "--batches", "1"])


def test_probes_give_accuracies_from_hv_and_the_state(tiny_mw, capsys):
    assert analyze(["probes", str(tiny_mw), str(PRETRAINED_DIR / "vbet.pt"), "--split", "train"]) == 0
    row = capsys.readouterr().out.splitlines()[-1]
    accuracies = [float(x) for x in re.findall(r"(\d\.\d\d)", row)]
    assert len(accuracies) == 7 and all(0.0 <= a <= 1.0 for a in accuracies)


def test_analyze_names_its_analyses():
    with pytest.raises(ValueError, match="turns, kl, probes"):
        analyze(["nothing"])
