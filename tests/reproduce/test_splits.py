"""Other held-out sets of a suite (the paper's Table 3) and per-row datasets of a table (Table 4)."""

import re
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict

from wldm.config import load_config
from wldm.data import load_dataset
from wldm.data.collect import CollectConfig, collect
from wldm.envs.tasks import KITCHEN, METAWORLD

HELD_OUT_20 = ["ODWB", "DOBW", "DBWO", "WBOD"]  # split train20: 4 held out


@pytest.fixture(scope="module")
def five(tmp_path_factory) -> Path:
    """A training combination, one held out by the paper's split but not by train20 (BDOW), and train20's
    four held-out ones; one demonstration each."""
    out = tmp_path_factory.mktemp("five") / "mw"
    cfg = CollectConfig(combos=["DOWB", "BDOW", *HELD_OUT_20], demos_per_combo=1, workers=1, n_clusters=8)
    return collect(cfg, out, progress=False)


def test_suite_splits_are_named_held_out_sets_and_unknown_ones_are_refused():
    assert METAWORLD.split_test_combos("train20") == tuple(HELD_OUT_20)
    nine = METAWORLD.split_test_combos("train15")
    assert len(nine) == 9 and set(METAWORLD.test_combos) < set(nine) and len(METAWORLD.all_combos()) - 9 == 15
    with pytest.raises(ValueError, match=r"metaworld has no split 'train7'; expected one of \['train15', 'train20'\]"):
        METAWORLD.split_test_combos("train7")
    with pytest.raises(ValueError, match=r"kitchen has no split 'train15'; expected one of \[\]"):
        KITCHEN.split_test_combos("train15")


def test_resplit_moves_combinations_refits_kmeans_in_memory_and_names_the_split_in_the_hash(five):
    base = load_dataset(five)
    assert base.train.combos == ["DOWB"] and base.test.combos == ["BDOW", *HELD_OUT_20]
    stored = base.steps["skill", "cluster"].clone()
    ds = load_dataset(five, split="train20")
    assert ds.split_name == "train20" and base.split_name is None
    assert ds.train.combos == ["DOWB", "BDOW"] and ds.test.combos == HELD_OUT_20
    tasks = lambda split: {METAWORLD.format(t.tolist()) for t in split.episodes["tasks"]}  # noqa: E731
    assert tasks(ds.train) == {"BDOW", "DOWB"} and tasks(ds.test) == set(HELD_OUT_20)
    # the k-means is refitted on the new training actions only, and every step relabelled with it
    train_steps = ~ds.episodes["is_test"][ds.steps["episode"]]
    assert int(train_steps.sum()) == ds.train.n_steps
    assert not torch.allclose(ds.kmeans.centers, base.kmeans.centers)
    assert torch.equal(ds.steps["skill", "cluster"], ds.kmeans.assign(ds.steps["action"]))
    # nothing on disk changed: the stored labels are the collected split's
    assert torch.equal(TensorDict.load_memmap(five / "steps")["skill", "cluster"], stored)
    assert torch.equal(load_dataset(five).steps["skill", "cluster"], stored)
    # the hash names files and split: a checkpoint of one split is not one of another
    assert ds.hash != base.hash and ds.meta["base_hash"] == base.hash
    assert load_dataset(five, split="train20").hash == ds.hash
    batch = ds.train.sampler(4, seed=0).sample()
    assert set(batch["skill", "cluster"][batch["mask"]].tolist()) <= set(range(8))
    assert "split train20 of" in ds.summary()


def test_a_split_whose_held_out_combinations_the_dataset_lacks_is_refused(five):
    with pytest.raises(ValueError, match=r"split 'train15' holds out .* no demonstrations of \['BDWO', 'BWDO', 'OBWD', "
                                         r"'WDOB'\]; expected a dataset of every combination"):
        load_dataset(five, split="train15")
    with pytest.raises(ValueError, match=r"has no split 'nope'"):
        load_dataset(five, split="nope")


def small_train(dataset, out_dir, *extra):
    return load_config("train", ["experiment=mw", "method=vbet", f"dataset={dataset}", f"out_dir={out_dir}", "max_steps=2",
                                 "model.hidden=32", "model.layers=1", "model.heads=2", "windows.video_frames=16",
                                 "batch_size=32", "log.progress=false", "log.wandb=false", *extra])


def test_training_on_a_split_records_it_and_eval_holds_out_its_combinations(five, tmp_path):
    from wldm.eval.run import evaluate_checkpoint
    from wldm.train import load_checkpoint, train

    run = train(small_train(five, tmp_path / "run", "split=train20"))
    state = load_checkpoint(run / "last.pt")
    assert state["config"]["split"] == "train20"
    assert state["dataset_hash"] == load_dataset(five, split="train20").hash
    torch.testing.assert_close(state["kmeans_centers"], load_dataset(five, split="train20").kmeans.centers)
    report = evaluate_checkpoint(load_config("eval", [f"checkpoint={run / 'last.pt'}", "videos_per_combo=1",
                                                      "runs_per_video=1", "max_episode_steps=10", "progress=false",
                                                      f"out_dir={tmp_path / 'eval'}"]))
    assert report.combos == HELD_OUT_20  # the split's held-out set, in the suite's order
    # a run of the collected split evaluates on the collected held-out combinations (BDOW too)
    plain = train(small_train(five, tmp_path / "plain"))
    assert load_checkpoint(plain / "last.pt")["config"]["split"] is None
    assert load_checkpoint(plain / "last.pt")["dataset_hash"] == load_dataset(five).hash
    report = evaluate_checkpoint(load_config("eval", [f"checkpoint={plain / 'last.pt'}", "videos_per_combo=1",
                                                      "runs_per_video=1", "max_episode_steps=10", "progress=false",
                                                      f"out_dir={tmp_path / 'eval-plain'}"]))
    assert report.combos == [*HELD_OUT_20, "BDOW"]


def test_reproduce_rows_on_other_splits_and_datasets_tabulate_per_held_out_set(five, tmp_path):
    from wldm.reproduce import reproduce

    cfg = load_config("reproduce", [f"dataset={five}", f"out_dir={tmp_path}",
                                    f"results_dir={tmp_path / 'results'}", "eval.max_episode_steps=10",
                                    "checkpoint_every=1"])
    OmegaConf.set_struct(cfg, False)
    cfg.quick.train = ["max_steps=1", "model.hidden=32", "model.layers=1", "model.heads=2", "windows.video_frames=16",
                       "log.wandb=false", "log.progress=false"]
    cfg.quick.eval = {"videos_per_combo": 1, "runs_per_video": 1}
    more = {"path": str(tmp_path / "more"), "demos_per_combo": 1, "combos": ["DOWB", "ODWB"], "workers": 1,
            "n_clusters": 8}
    cfg.tables.variants = [
        {"label": "vbet", "method": "vbet", "grid": {"row": "V-BET", "col": "collected"}},
        {"label": "vbet train20", "method": "vbet", "overrides": ["split=train20"],
         "grid": {"row": "V-BET", "col": "train20"}},
        {"label": "vbet more", "method": "vbet", "data": more, "grid": {"row": "V-BET", "col": "other data"}},
    ]
    text = reproduce("variants", cfg, quick=True).read_text()
    # one per-combination table per held-out set: the collected split's, train20's, the other dataset's
    for head in ("ODWB | DOBW | DBWO | WBOD | BDOW", "ODWB | DOBW | DBWO | WBOD", "ODWB"):
        assert text.count(f"| method | {head} | Avg |") == 1
    assert "| | collected | train20 | other data |" in text
    assert re.search(r"\| V-BET \| \d\.\d\d ± \d\.\d\d \| \d\.\d\d ± \d\.\d\d \| \d\.\d\d ± \d\.\d\d \|", text)
    assert load_dataset(tmp_path / "more").meta["combos"] == ["DOWB", "ODWB"]  # collected for its row
    from wldm.train import load_checkpoint

    runs = tmp_path / "runs" / "mw-quick"
    assert load_checkpoint(runs / "vbet_train20" / "last.pt")["config"]["split"] == "train20"
    assert load_checkpoint(runs / "vbet" / "last.pt")["config"]["checkpoint_every"] == 1  # passed to every row
    assert load_checkpoint(runs / "vbet_more" / "last.pt")["config"]["dataset"] == str(tmp_path / "more")


def test_reproduce_refuses_unknown_splits_and_collect_settings_before_doing_anything(five, tmp_path):
    from wldm.reproduce import reproduce

    cfg = load_config("reproduce", [f"dataset={five}", f"out_dir={tmp_path}", f"results_dir={tmp_path / 'results'}"])
    OmegaConf.set_struct(cfg, False)
    cfg.tables.bad = [{"label": "x", "method": "vbet", "overrides": ["split=train7"]}]
    with pytest.raises(ValueError, match=r"table 'bad', row 'x': metaworld has no split 'train7'"):
        reproduce("bad", cfg)
    cfg.tables.bad = [{"label": "x", "method": "vbet", "data": {"path": str(tmp_path / "d"), "demos": 3}}]
    with pytest.raises(ValueError, match=r"table 'bad': cannot collect .*'demos': 3.*unexpected keyword"):
        reproduce("bad", cfg)
    cfg.tables.bad = [{"label": "x", "method": "vbet", "data": {"path": str(tmp_path / "d"), "demos_per_combo": 0}}]
    with pytest.raises(ValueError, match=r"demos_per_combo must be positive, got 0"):
        reproduce("bad", cfg)
    cfg.tables.bad = ["vbet"]
    cfg.checkpoint_every = 0
    with pytest.raises(ValueError, match=r"checkpoint_every must be a positive number of optimizer steps or null, got 0"):
        reproduce("bad", cfg)
    assert list(tmp_path.iterdir()) == []  # nothing collected, trained or written


def test_paper_tables_3_and_4_compose_for_meta_world():
    from wldm.reproduce.specs import check_rows, row_datasets, table_entries

    cfg = load_config("reproduce", ["suite=metaworld"])
    for table in ("table3", "table4"):
        check_rows(table, "metaworld", table_entries(cfg.tables[table]), list(cfg.quick.train))
    assert {"split=train15", "split=train20"} <= {o for *_, overrides in table_entries(cfg.tables.table3) for o in overrides}
    assert row_datasets(cfg.tables.table4, Path("data/mw")) == {Path("data/mw"): {},
                                                                Path("data/metaworld-40demos"): {"demos_per_combo": 40}}
    kitchen = load_config("reproduce", ["suite=kitchen"])
    with pytest.raises(ValueError, match=r"row 'wldm train15': kitchen has no split 'train15'"):
        check_rows("table3", "kitchen", table_entries(kitchen.tables.table3), [])


def test_reproduce_a_pixel_row_collects_pixel_videos_trains_and_evaluates_on_them(tmp_path):
    from wldm.reproduce import reproduce
    from wldm.train import load_checkpoint

    cfg = load_config("reproduce", [f"out_dir={tmp_path}",
                                    f"results_dir={tmp_path / 'results'}",
                                    "eval.max_episode_steps=10", "eval.combos=[ODWB]"])
    OmegaConf.set_struct(cfg, False)
    cfg.quick.train = ["max_steps=1", "model.hidden=32", "model.layers=1", "model.heads=2", "windows.video_frames=8",
                       "batch_size=8", "log.wandb=false", "log.progress=false"]
    cfg.quick.eval = {"videos_per_combo": 1, "runs_per_video": 1}
    px = {"path": str(tmp_path / "px"), "pixels": True, "image_size": 32, "combos": ["DOWB", "ODWB"],
          "demos_per_combo": 1, "workers": 1, "n_clusters": 8}
    cfg.tables.px = [{"label": "vbet pixels", "method": "vbet", "data": px, "overrides": ["frames=pixels"]}]
    text = reproduce("px", cfg, quick=True).read_text()
    assert "| vbet pixels (ordered) |" in text
    assert load_dataset(tmp_path / "px").meta["frames"] == ["state", "pixels"]
    state = load_checkpoint(tmp_path / "runs" / "mw-quick" / "vbet_pixels" / "last.pt")
    assert state["config"]["frames"] == "pixels" and state["policy_config"]["frames"] == "pixels"
    import json

    results = json.loads((tmp_path / "runs" / "mw-quick" / "vbet_pixels" / "eval-sampled" / "results.json").read_text())
    assert results["combos"] == ["ODWB"] and len(results["episodes"]) == 1


def test_paper_table_6_composes_for_kitchen_with_pixel_frames_and_a_linear_alpha1():
    from wldm.reproduce.specs import check_rows, row_config, row_datasets, table_entries

    cfg = load_config("reproduce", ["suite=kitchen"])
    entries = table_entries(cfg.tables.table6)
    check_rows("table6", "kitchen", entries, list(cfg.quick.train))
    assert row_datasets(cfg.tables.table6, Path("data/kitchen")) == {Path("data/kitchen-pixels"): {"pixels": True}}
    label, method, overrides = entries[0]
    row = row_config("kitchen", method, overrides, list(cfg.quick.train))  # 3 quick epochs of Kitchen's 10
    assert row.frames == "pixels" and row.dataset == "data/kitchen-pixels" and row.method.alpha2 == 0.1
    assert row.method.alpha1.kind == "linear" and row.method.alpha1.end_value == 1e-4 and row.method.alpha1.epochs == 3


def test_the_kitchen_alpha1_sweep_composes_from_no_kl_to_the_papers():
    from wldm.reproduce.specs import check_rows, row_config, table_entries

    cfg = load_config("reproduce", ["suite=kitchen"])
    entries = table_entries(cfg.tables.kitchen_alpha1)
    check_rows("kitchen_alpha1", "kitchen", entries, [])
    rows = {label: row_config("kitchen", method, overrides, []) for label, method, overrides in entries}
    assert not rows["wldm_no_mi_minus"].method.mi_minus
    assert [rows[k].method.alpha1 for k in ("wldm", "wldm a1=1e-3", "wldm a1=3e-3", "wldm a1=1e-2")] == [
        1.6667e-4, 1e-3, 3e-3, 1e-2]
    assert {r.method.alpha2 for r in rows.values()} == {0.1} and {r.epochs for r in rows.values()} == {10}


def test_the_decoder_state_table_pairs_each_method_with_and_without_the_state():
    from wldm.reproduce.specs import check_rows, row_config, table_entries

    for suite in ("metaworld", "kitchen"):
        cfg = load_config("reproduce", [f"suite={suite}"])
        entries = table_entries(cfg.tables.decoder_state)
        check_rows("decoder_state", suite, entries, [])
        flags = {label: row_config(suite, method, overrides, []).model.decoder_state for label, method, overrides in entries}
        assert flags == {"wldm": False, "vbet": False, "wldm decoder_state": True, "vbet decoder_state": True}
