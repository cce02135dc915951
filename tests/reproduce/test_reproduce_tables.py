"""`wldm reproduce`'s tables: rows, run names, shared runs between tables, status and row selection."""

import re

import pytest

from wldm.config import load_config


def test_reproduce_trains_evaluates_and_tabulates_each_row(tiny, tmp_path):
    from omegaconf import OmegaConf

    from wldm.reproduce import reproduce

    cfg = load_config("reproduce", [f"dataset={tiny}", f"out_dir={tmp_path}",
                                    f"results_dir={tmp_path / 'results'}", "eval.max_episode_steps=20",
                                       "eval.combos=[ODWB]"])
    OmegaConf.set_struct(cfg, False)
    cfg.quick.train = ["max_steps=2", "model.hidden=32", "model.layers=1", "model.heads=2", "windows.video_frames=16",
                       "windows.skill_max=4", "log.wandb=false", "log.progress=false"]
    cfg.quick.eval = {"videos_per_combo": 1, "runs_per_video": 1}
    cfg.tables.tiny = ["wldm", {"label": "no MI+", "method": "wldm_no_mi_plus", "overrides": ["method.alpha2=0.0"]}]
    cfg.validation.enabled = True
    cfg.validation.videos_per_combo, cfg.validation.runs_per_video = 1, 2  # the tiny dataset: 1 demo per combination
    table = reproduce("tiny", cfg, quick=True)
    text = table.read_text()
    assert "| wldm (ordered) |" in text and "| no MI+ (ordered) |" in text
    assert (tmp_path / "runs" / "mw-quick" / "no_MI+" / "eval-sampled" / "results.json").exists()
    # test-free model selection: the same policies on the training combinations (DOWB, BODW)
    assert "Training combinations (test-free model selection; 1 videos x 2 runs" in text
    assert re.search(r"\| no MI\+ \| \d\.\d\d ± \d\.\d\d \| \d\.\d\d ± \d\.\d\d \|", text)
    import json

    check = json.loads((tmp_path / "runs" / "mw-quick" / "wldm" / "eval-train-sampled" / "results.json").read_text())
    assert sorted(check["combos"]) == ["BODW", "DOWB"]


def test_run_names_of_table_rows_are_valid_override_values():
    from wldm.config import load_config
    from wldm.reproduce import run_name

    assert run_name("wldm a1=1e-3 a2=10") == "wldm_a1_1e-3_a2_10" and run_name("no MI+") == "no_MI+"
    for spec in load_config("reproduce", []).tables.table8:
        cfg = load_config("train", ["experiment=mw", "method=wldm", f"out_dir=runs/{run_name(spec.label)}", *spec.overrides])
        assert cfg.out_dir == f"runs/{run_name(spec.label)}"


def test_lr_schedule_table_shares_table1s_run_on_the_row_of_each_suites_default():
    from omegaconf import OmegaConf

    from wldm.config import load_config
    from wldm.reproduce.specs import check_rows, row_config, table_entries
    from wldm.train import config_differences

    entries = table_entries(load_config("reproduce", []).tables.lr_schedule)
    for suite, default in (("metaworld", "constant"), ("kitchen", "cosine")):
        check_rows("lr_schedule", suite, entries, [])
        by_label = {label: row_config(suite, method, overrides, []) for label, method, overrides in entries}
        for method in ("wldm", "vbet"):
            table1 = row_config(suite, method, [], [])
            assert table1.lr_schedule == default
            for schedule in ("constant", "cosine"):
                row = by_label[f"{method} lr={schedule}"]
                assert row.lr_schedule == schedule
                # the same training as table1's row (its run is shared) exactly where the schedule is the default
                saved = OmegaConf.to_container(table1, resolve=True)  # as a checkpoint holds it
                assert (not config_differences(saved, row)) == (schedule == default), (suite, method, schedule)
    bad = [("vbet lr=linear", "vbet", ["lr_schedule=linear"])]
    with pytest.raises(ValueError, match=r"row 'vbet lr=linear'.*constant.*cosine"):
        check_rows("mine", "metaworld", bad, [])


def test_kitchen_budget_table_shares_table1s_runs_and_trains_each_longer_row_on_its_own_curve():
    from omegaconf import OmegaConf

    from wldm.reproduce.specs import LENGTH_KEYS, check_rows, row_config, table_entries
    from wldm.train import config_differences

    entries = table_entries(load_config("reproduce", []).tables.kitchen_budget)
    check_rows("kitchen_budget", "kitchen", entries, [])
    assert [label for label, _, _ in entries] == ["vbet", "vbet epochs=20", "vbet epochs=40", "wldm", "wldm epochs=20"]
    for label, method, overrides in entries:
        row, table1 = row_config("kitchen", method, overrides, []), row_config("kitchen", method, [], [])
        saved = OmegaConf.to_container(table1, resolve=True)
        # the same training as table1's row but for its length, on the suite's cosine
        assert not config_differences(saved, row), label
        assert row.lr_schedule == "cosine"
        assert row.epochs == (int(label.split("=")[1]) if "=" in label else 10), label
        assert ({k: row.get(k) for k in LENGTH_KEYS} == {k: table1.get(k) for k in LENGTH_KEYS}) == ("=" not in label)


def test_told_order_budget_table_shares_task_frames_run_and_trains_its_longer_row_on_its_own_curve():
    from omegaconf import OmegaConf

    from wldm.reproduce.specs import LENGTH_KEYS, check_rows, row_config, table_entries
    from wldm.train import config_differences

    cfg = load_config("reproduce", [])
    entries = table_entries(cfg.tables.told_order_budget)
    check_rows("told_order_budget", "kitchen", entries, [])
    told = [(m, o) for label, m, o in table_entries(cfg.tables.task_frames) if label == "vbet frames=task"]
    assert [(m, o) for _, m, o in entries[:1]] == told  # the 10-epoch row is task_frames' run
    ten = row_config("kitchen", *told[0], [])
    for label, method, overrides in entries:
        row = row_config("kitchen", method, overrides, [])
        assert row.frames == "task" and row.lr_schedule == "cosine", label
        assert not config_differences(OmegaConf.to_container(ten, resolve=True), row), label  # only its length
        assert row.epochs == (20 if "epochs=20" in label else 10), label
        assert ({k: row.get(k) for k in LENGTH_KEYS} == {k: ten.get(k) for k in LENGTH_KEYS}) == (row.epochs == 10)
    with pytest.raises(ValueError, match="train the same run under the profile's overrides"):
        check_rows("told_order_budget", "kitchen", entries, list(cfg.quick.train))


def test_width_window_and_standardise_tables_share_table1s_row_and_rows_a_profile_makes_equal_are_refused():
    from omegaconf import OmegaConf

    from wldm.reproduce.specs import check_rows, row_config, table_entries
    from wldm.train import config_differences

    cfg = load_config("reproduce", [])
    for table, suite, key in (("kitchen_width", "kitchen", "model.hidden"),
                              ("kitchen_window", "kitchen", "windows.window"),
                              ("standardise", "metaworld", "model.standardise_obs"),
                              ("kitchen_standardise", "kitchen", "model.standardise_obs"),
                              ("task_frames", "kitchen", "frames")):
        entries = table_entries(cfg.tables[table])
        check_rows(table, suite, entries, [])
        for label, row_method, overrides in entries:
            row = row_config(suite, row_method, overrides, [])
            table1 = OmegaConf.to_container(row_config(suite, row_method, [], []), resolve=True)
            assert (not config_differences(table1, row)) == (not overrides), label  # the default row is table1's run
            if overrides:  # the label names the table's key first, e.g. "vbet window=40 positions=20"
                assert str(OmegaConf.select(row, key)).lower() == label.split()[1].split("=")[1], label
                for override in overrides:
                    name, value = override.split("=")
                    assert str(OmegaConf.select(row, name)).lower() == value, (label, override)
    # --quick sets every row's epochs and width: the rows that differ only by them would train one run
    with pytest.raises(ValueError, match=r"rows 'vbet' and 'vbet epochs=20' train the same run under the "
                                         r"profile's overrides \['epochs=3'"):
        check_rows("kitchen_budget", "kitchen", table_entries(cfg.tables.kitchen_budget), list(cfg.quick.train))
    with pytest.raises(ValueError, match=r"rows 'vbet' and 'vbet hidden=120' train the same run; expected"):
        check_rows("kitchen_width", "metaworld", table_entries(cfg.tables.kitchen_width), [])  # 120 wide already
    check_rows("table4", "metaworld", table_entries(cfg.tables.table4), list(cfg.quick.train))  # own data: distinct


def test_meta_worlds_v_dt_takes_the_remedies_chosen_for_it_and_the_v_dt_studies_keep_what_they_measured():
    """V-DT (and WL-DM on its trunk) on Meta-World: offset weight 100 and past-motion dropout 0.5, so Table 1's
    V-DT is the dropout study's chosen row; every other method and every suite else keep C-BeT's 1000 and no
    dropout, and every row of the V-DT studies trains what its overrides say (1000 and 0 unless it names them)."""
    from omegaconf import OmegaConf

    from wldm.reproduce.specs import row_config, table_entries
    from wldm.train import config_differences

    for suite, chosen in (("metaworld", {"vdt": (100.0, 0.5), "wldm_vdt": (100.0, 0.5)}), ("kitchen", {})):
        for method in ("wldm", "vbet", "vdt", "vima", "vip", "wldm_vdt", "wldm_vima"):
            cfg = row_config(suite, method, [], [])
            dropout = (cfg.method.get("trunk") or {}).get("history_dropout", 0.0)
            assert (cfg.method.offset_loss_scale, dropout) == chosen.get(method, (1000.0, 0.0)), (suite, method)
    cfg = load_config("reproduce", [])
    study_row = row_config("metaworld", "vdt", ["method.offset_loss_scale=100.0", "method.trunk.history_dropout=0.5"], [])
    table1 = OmegaConf.to_container(row_config("metaworld", "vdt", [], []), resolve=True)
    assert not config_differences(table1, study_row)  # the dropout study's three pairs are Table 1's V-DT runs
    remedied = []
    for study in ("vdt_action_dropout", "vdt_action_noise", "vdt_history_dropout", "vdt_offset_scale", "vdt_past_actions"):
        for label, method, overrides in table_entries(cfg.tables[study]):
            named = dict(o.split("=") for o in overrides if o.startswith(("method.offset_loss_scale=",
                                                                          "method.trunk.history_dropout=")))
            row = row_config("metaworld", method, overrides, []).method
            assert (row.offset_loss_scale, row.trunk.history_dropout) == (
                float(named.get("method.offset_loss_scale", 1000.0)),
                float(named.get("method.trunk.history_dropout", 0.0))), (study, label)
            remedied += [label] if (row.offset_loss_scale, row.trunk.history_dropout) == (100.0, 0.5) else []
    assert remedied == ["vdt offset_loss_scale=100 history_dropout=0.5"]


def test_status_line_gives_each_rows_phase_and_its_training_time_left(tmp_path):
    import time

    from wldm.data.storage import write_json_atomic
    from wldm.reproduce.status import duration_text, set_phase, status_line

    since = time.time() - 1
    (tmp_path / "wldm").mkdir()
    write_json_atomic(tmp_path / "wldm" / "progress.json",
                      {"phase": "train", "step": 13540, "steps": 78960, "steps_per_s": 1.9, "threads": 1})
    set_phase(tmp_path / "vbet", "evaluating")
    line = status_line(["wldm", "vbet", "vdt"], tmp_path, since)
    # 65,420 steps at 1.9/s: 34,432 s
    assert re.fullmatch(r"\[\d\d:\d\d:\d\d\] wldm: step 13540/78960 \(1\.9/s, 9\.6 h left\) \| vbet: evaluating"
                        r" \| vdt: queued", line), line
    write_json_atomic(tmp_path / "wldm" / "progress.json",
                      {"phase": "train", "step": 13540, "steps": 78960, "steps_per_s": 2.8, "threads": 2})
    assert "wldm: step 13540/78960 (2.8/s, 2 threads, 6.5 h left) |" in status_line(["wldm"], tmp_path, since) + " |"
    assert (duration_text(42), duration_text(2640), duration_text(34432)) == ("42 s", "44 min", "9.6 h")
    # a progress file from before this invocation counts as queued
    assert status_line(["wldm"], tmp_path, time.time() + 60).endswith("wldm: queued")


def test_reproduce_status_reads_a_tables_rows_and_commands_without_running_anything(tmp_path, capsys):
    import json

    from omegaconf import OmegaConf

    from wldm.cli import main
    from wldm.reproduce.status import set_phase, table_status

    cfg = load_config("reproduce", [f"out_dir={tmp_path}", f"results_dir={tmp_path / 'results'}"])
    OmegaConf.set_struct(cfg, False)
    cfg.tables.two = ["wldm", "vbet"]
    runs = tmp_path / "runs" / "mw-quick"
    set_phase(runs / "vbet", "evaluating")
    (tmp_path / "two-mw-quick").mkdir()
    (tmp_path / "two-mw-quick" / "commands.json").write_text(json.dumps({"commands": [
        {"started": "2026-01-01T00:00:00Z", "seconds": 3000.0, "finished": False},
        {"started": "2026-01-02T00:00:00Z", "seconds": 600.0, "finished": False}]}))
    text = table_status("two", cfg, quick=True)
    assert re.search(r"wldm: queued \| vbet: evaluating \[\d+ s ago\]$", text.splitlines()[0]), text
    assert text.splitlines()[1] == ("2 command(s) on it, 60 min of wall time, not finished; "
                                    "the last started 2026-01-02T00:00:00Z")
    assert not (tmp_path / "two-mw-quick" / "table.md").exists() and not (runs / "wldm").exists()
    with pytest.raises(ValueError, match="unknown table 'three'"):
        table_status("three", cfg)
    # the command line: the bf16 profile has directories of its own, with nothing in them yet
    assert main(["reproduce", "table1", "--status", f"out_dir={tmp_path}", "precision=bf16"]) == 0
    assert capsys.readouterr().out.strip().endswith("wldm: queued | vbet: queued | vdt: queued | vima: queued")


def test_reproduce_row_runs_the_named_rows_of_a_table_in_the_order_given(tmp_path, capsys):
    from wldm.cli import main
    from wldm.reproduce.specs import select_rows, table_entries

    full = load_config("reproduce", []).tables.table8
    chosen = select_rows("table8", full, ["wldm a1=0.01 a2=10", "wldm a1=0.1 a2=0.1"])
    assert table_entries(chosen) == [table_entries(full)[5], table_entries(full)[0]]  # entries unchanged
    assert main(["reproduce", "table8", "--quick", "--status", "--row", "wldm a1=0.01 a2=10",
                 "--row", "wldm a1=0.1 a2=0.1", f"out_dir={tmp_path}"]) == 0
    assert capsys.readouterr().out.splitlines()[0].endswith("] wldm a1=0.01 a2=10: queued | wldm a1=0.1 a2=0.1: queued")
    with pytest.raises(ValueError, match=r"table 'table8' has no row 'wldm a1=0.5'; its rows: \['wldm a1=0.1 a2=0.1'"):
        main(["reproduce", "table8", "--status", "--row", "wldm a1=0.5", f"out_dir={tmp_path}"])
    with pytest.raises(ValueError, match="names a row twice"):
        select_rows("table1", load_config("reproduce", []).tables.table1, ["wldm", "wldm"])


def test_quick_profile_keeps_the_share_of_epochs_of_the_alpha_schedules():
    from wldm.reproduce import row_config

    paper = row_config("metaworld", "wldm", [], [])
    quick = row_config("metaworld", "wldm", [], ["epochs=3"])
    assert (paper.epochs, paper.method.alpha1.start) == (30, 10)
    assert (quick.epochs, quick.method.alpha1.start) == (3, 1.0)  # alpha1 on for the last 2 of 3 epochs
    assert row_config("metaworld", "vbet", [], ["epochs=3"]).method.name == "vbet"
