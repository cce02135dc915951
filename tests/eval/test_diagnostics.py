"""`wldm eval diagnostics=true`: h_v probes, the video dependence of the first action, the bottleneck's noise."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from tiny_runs import small_cfg
from wldm.config import load_config
from wldm.data import load_dataset
from wldm.data.collect import CollectConfig, collect
from wldm.train import load_checkpoint, parts_from_checkpoint, train


def test_eval_diagnostics_write_the_probes_the_video_dependence_and_the_bottleneck_noise(tmp_path):
    """``wldm eval diagnostics=true`` on a held-out split of two first tasks (ODWB, DOBW) writes every
    diagnostic, each over the held-out demonstrations."""
    from wldm.eval.run import evaluate_checkpoint

    data = collect(CollectConfig(combos=["DOWB", "ODWB", "DOBW"], demos_per_combo=1, workers=1, n_clusters=8),
                   tmp_path / "mw", progress=False)
    run = train(small_cfg(data, tmp_path / "r", "max_steps=2"))
    evaluate_checkpoint(load_config("eval", [f"checkpoint={run}/last.pt", "combos=[ODWB]", "videos_per_combo=1",
                                             "runs_per_video=1", "max_episode_steps=5", "progress=false",
                                             "diagnostics=true", f"out_dir={tmp_path / 'eval'}"]))
    out = tmp_path / "eval"
    assert {"hv_diagnostics.json", "hv_pca.png", "video_dependence.json", "bottleneck_noise.json"} <= {p.name for p in out.iterdir()}
    assert set(json.loads((out / "video_dependence.json").read_text())) == {"O", "D"}
    noise = json.loads((out / "bottleneck_noise.json").read_text())
    assert set(noise) == {"0", "20", "40"} and all(v["demos"] == 2 and v["scale"] > 0 for v in noise.values())


def test_hv_diagnostics_probe_and_plot(tiny, tmp_path):
    from wldm.eval.diagnostics import hv_diagnostics, probe

    run = train(small_cfg(tiny, tmp_path / "r", "max_steps=2"))
    parts = parts_from_checkpoint(load_checkpoint(Path(run) / "last.pt"))
    data = load_dataset(tiny)
    result = hv_diagnostics(parts, data, tmp_path / "diag")
    assert set(result) == {"current", "next", "previous"}
    assert {"accuracy", "state_only_accuracy", "fit_on_train_accuracy", "state_fit_on_train_accuracy"} <= set(
        result["current"])
    assert (tmp_path / "diag" / "hv_pca.png").stat().st_size > 1000
    # a probe reads a label that h_v encodes perfectly
    rng = np.random.default_rng(0)

    def encoded(code: np.ndarray) -> dict:
        labels = rng.integers(0, 4, 400)
        return {"h": code[labels] + 0.01 * rng.normal(size=(400, 4)), "current": labels,
                "episode": np.repeat(np.arange(8), 50)}

    reps = encoded(np.eye(4))
    assert probe(reps, "current")["accuracy"] == 1.0
    # fitted on other demonstrations: found where they encode it, not where they encode another label
    assert probe(reps, "current", fit=encoded(np.eye(4)))["accuracy"] == 1.0
    assert probe(reps, "current", fit=encoded(np.eye(4)[[1, 2, 3, 0]]))["accuracy"] == 0.0
    # per true class: a new demonstration that encodes only class 3 as the fitted ones encode class 0
    one_short = probe(encoded(np.eye(4)[[0, 1, 2, 0]]), "current", fit=encoded(np.eye(4)))
    assert one_short["per_class"] == {0: 1.0, 1: 1.0, 2: 1.0, 3: 0.0}
    assert one_short["read_as"][3] == {0: 1.0} and one_short["read_as"][1] == {1: 1.0}  # its misses read as class 0


def test_probed_demonstrations_are_spread_over_the_splits_orders():
    from types import SimpleNamespace

    from wldm.eval.diagnostics import spread_demos

    # stored order by order, as a collected split is
    split = SimpleNamespace(episodes={"tasks": torch.tensor([[0, 1]] * 3 + [[1, 0]] * 2 + [[2, 0]] * 1)})
    assert spread_demos(split, 4) == [0, 3, 5, 1]
    assert sorted(spread_demos(split)) == list(range(6))


def test_video_dependence_tells_a_policy_that_reads_its_video_from_one_that_cannot(tiny):
    """make run's committed V-BET acts on its video from the first step (all episodes start from one pose);
    the same weights with the video tokens left out cannot, and the measure says so."""
    import copy

    from wldm.eval.diagnostics import video_dependence
    from wldm.quickstart import PRETRAINED_DIR

    parts = parts_from_checkpoint(load_checkpoint(PRETRAINED_DIR / "vbet.pt"))
    train = load_dataset(tiny).train  # DOWB and BODW: two first tasks
    seen = video_dependence(parts, train, steps=(0, 30))
    assert set(seen) == {"D", "B"} and all(v[t]["demos"] == 1 for v in seen.values() for t in (0, 30))
    assert all(task[0]["change"] > 1e-2 for task in seen.values()), seen
    assert seen["D"][0]["own_mse"] < seen["D"][0]["swapped_mse"]  # shown DOWB, it starts on the drawer
    blind = copy.deepcopy(parts)
    blind.encoder.module.sees_video = False
    for task in video_dependence(blind, train, steps=(0, 30)).values():
        assert task[0]["change"] == task[30]["change"] == 0.0 and task[0]["own_mse"] == task[0]["swapped_mse"]


def test_opening_error_is_the_own_video_error_of_each_orders_demonstrations(tiny):
    """Per order, the mean over steps of what video_dependence measures per first task (the tiny split's two
    orders start with different tasks); without the video tokens the errors change."""
    import copy

    from wldm.eval.diagnostics import opening_error, video_dependence
    from wldm.quickstart import PRETRAINED_DIR

    parts = parts_from_checkpoint(load_checkpoint(PRETRAINED_DIR / "vbet.pt"))
    train = load_dataset(tiny).train  # DOWB and BODW
    opening = opening_error(parts, train, steps=(0, 30))
    seen = video_dependence(parts, train, steps=(0, 30))
    assert set(opening) == {"DOWB", "BODW"} and all(v["demos"] == 1 for v in opening.values())
    assert all(v["scale"] == 0 and v["mse_sampled"] == v["mse"] for v in opening.values())  # V-BET: deterministic
    wldm = opening_error(parts_from_checkpoint(load_checkpoint(PRETRAINED_DIR / "wldm.pt")), train, steps=(0, 30))
    assert all(v["scale"] > 1e-3 and v["mse_sampled"] != v["mse"] for v in wldm.values()), wldm
    for order, first in (("DOWB", "D"), ("BODW", "B")):
        assert opening[order]["mse"] == pytest.approx((seen[first][0]["own_mse"] + seen[first][30]["own_mse"]) / 2)
    blind = copy.deepcopy(parts)
    blind.encoder.module.sees_video = False
    assert opening_error(blind, train, steps=(0, 30)) != opening

    # a head sure of one bin k: both bin measures are the share of the labels whose k-means bin is k
    sure = copy.deepcopy(parts)
    last = sure.action_head.mlp[-1]
    K = sure.action_head.n_bins
    labels = {order: torch.stack([train.episode(e)["action"][t] for t in (0, 30)])  # [2, A]
              for order, e in (("DOWB", 0), ("BODW", 1))}
    assert train.episodes["tasks"].tolist() == [[0, 1, 3, 2], [2, 1, 0, 3]]  # DOWB, BODW (letters DOBW)
    k = int(sure.action_head.kmeans(labels["DOWB"][:1])[0])
    with torch.no_grad():
        last.weight[:K].zero_()
        last.bias[:K] = -50.0
        last.bias[k] = 50.0
    measured = opening_error(sure, train, steps=(0, 30))
    for order, label in labels.items():
        share = float((sure.action_head.kmeans(label)[0] == k).float().mean())
        assert measured[order]["bin_probability"] == pytest.approx(share, abs=1e-6)
        assert measured[order]["bin_accuracy"] == share
    assert measured["DOWB"]["bin_accuracy"] > 0
    assert 0 < opening["DOWB"]["bin_probability"] < 1 and opening["DOWB"]["bin_probability"] != measured["DOWB"]["bin_probability"]


def test_bottleneck_noise_separates_the_noise_from_what_the_video_says(tiny):
    """make run's committed WL-DM trains its head under noise, V-BET has none; the first tasks' distance
    is small for a policy that cannot see its video, and a split of one first task is refused."""
    import copy

    from wldm.eval.diagnostics import bottleneck_noise
    from wldm.quickstart import PRETRAINED_DIR

    train = load_dataset(tiny).train  # DOWB and BODW: one demonstration per first task
    wldm = bottleneck_noise(parts_from_checkpoint(load_checkpoint(PRETRAINED_DIR / "wldm.pt")), train, steps=(0, 30))
    vbet_parts = parts_from_checkpoint(load_checkpoint(PRETRAINED_DIR / "vbet.pt"))
    vbet = bottleneck_noise(vbet_parts, train, steps=(0, 30))
    for t in (0, 30):
        assert wldm[t]["demos"] == vbet[t]["demos"] == 2
        assert wldm[t]["scale"] > 1e-3 and wldm[t]["mse_sampled"] != wldm[t]["mse_mean"], wldm
        assert vbet[t]["scale"] == 0.0 and vbet[t]["mse_sampled"] == vbet[t]["mse_mean"], vbet
        assert wldm[t]["within"] == vbet[t]["within"] == 0.0  # one demonstration per first task
        assert wldm[t]["between"] > 1e-2 and vbet[t]["between"] > 1e-2
    blind = copy.deepcopy(vbet_parts)
    blind.encoder.module.sees_video = False
    # the arm starts from one pose and the objects nearly so: without the video the first tasks barely differ
    assert bottleneck_noise(blind, train, steps=(0,))[0]["between"] < 0.25 * vbet[0]["between"]
    one_first_task = copy.copy(train)
    one_first_task.episodes = train.episodes[:1]
    with pytest.raises(ValueError, match="at least two first tasks"):
        bottleneck_noise(vbet_parts, one_first_task)
