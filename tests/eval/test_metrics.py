"""Episode metrics are plug-in functions: a user's metric shows in the report and in results.json."""

from __future__ import annotations

import json

import numpy as np
import pytest

from wldm.analyze.orders import done_in_turn
from wldm.data import load_dataset
from wldm.data.collect import CollectConfig, collect
from wldm.eval import EvalReport, evaluate, register_metric, unregister_metric
from wldm.quickstart import PRETRAINED_DIR


@pytest.fixture
def in_turn_metric():
    """A metric registered from outside wldm, as a user's module would: the longest correct prefix."""
    @register_metric("in_turn")
    def in_turn(episode):
        return done_in_turn(episode["combo"], episode["completed"])

    yield in_turn
    unregister_metric("in_turn")


def test_a_registered_metric_is_averaged_in_the_report_and_saved(in_turn_metric, tmp_path):
    from wldm.checkpoint import load_checkpoint, parts_from_checkpoint

    data = load_dataset(collect(CollectConfig(combos=["ODWB", "DOBW"], demos_per_combo=1, workers=1, n_clusters=8),
                                tmp_path / "mw", progress=False))
    parts = parts_from_checkpoint(load_checkpoint(PRETRAINED_DIR / "wldm.pt"))
    report = evaluate(parts.policy(), data, videos_per_combo=1, runs_per_video=2, max_episode_steps=300,
                      video_frames=parts.config.video_frames, progress=False)
    report.save(tmp_path / "eval")
    saved = json.loads((tmp_path / "eval" / "results.json").read_text())
    for combo, values in saved["per_combo"].items():
        episodes = [e for e in saved["episodes"] if e["combo"] == combo]
        assert values["in_turn"] == pytest.approx(np.mean([in_turn_metric(e) for e in episodes]))
        assert values["in_turn"] <= values["ordered"]  # a prefix done in turn is at most the ordered count
    means = [v["in_turn"] for v in saved["per_combo"].values()]
    assert saved["summary"]["in_turn_mean"] == pytest.approx(np.mean(means))
    assert saved["summary"]["in_turn_std"] == pytest.approx(np.std(means))
    assert EvalReport.from_saved(saved).summary() == saved["summary"]  # read back, the same


def test_metrics_refuse_a_second_registration_and_keep_the_built_ins(in_turn_metric):
    with pytest.raises(ValueError, match="already registered"):
        register_metric("in_turn")(lambda e: 0.0)
    with pytest.raises(ValueError, match="built-in"):
        unregister_metric("ordered")
    with pytest.raises(ValueError, match="identifier"):
        register_metric("in turn")
