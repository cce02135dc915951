"""`wldm reproduce`'s results: shared runs, stored evaluations read back, estimates, seeds, the floor, the grid."""

import json
import os
import re
from pathlib import Path

import pytest

from wldm.config import load_config
from wldm.eval.evaluate import EvalReport
from wldm.train import load_checkpoint


def test_reproduce_tables_share_runs_of_the_same_config_and_run_rows_in_parallel(tiny, tmp_path, capsys):
    from omegaconf import OmegaConf

    from wldm.reproduce import reproduce

    cfg = load_config("reproduce", [f"dataset={tiny}", f"out_dir={tmp_path}",
                                    f"results_dir={tmp_path / 'results'}", "eval.max_episode_steps=20",
                                    "eval.combos=[ODWB]"])
    OmegaConf.set_struct(cfg, False)
    cfg.quick.train = ["max_steps=2", "model.hidden=32", "model.layers=1", "model.heads=2", "windows.video_frames=16",
                       "windows.future_max=24", "windows.skill_max=4", "log.wandb=false", "log.progress=false"]
    cfg.quick.eval = {"videos_per_combo": 1, "runs_per_video": 1}
    cfg.tables.first = ["wldm", "vbet"]
    cfg.tables.second = ["wldm"]
    cfg.status_every = 0.2
    first = reproduce("first", cfg, quick=True, jobs=2).read_text()  # two rows at once, in worker processes
    assert "| wldm (ordered) |" in first and "| vbet (ordered) |" in first and "with 2 job(s)" in first
    # while the workers run (their bars off), a status line of every row's phase from its progress.json
    status = re.findall(r"^\[\d\d:\d\d:\d\d\] wldm: (.+) \| vbet: (.+)$", capsys.readouterr().out, re.M)
    phases = {p for line in status for p in line}
    assert status and phases - {"queued"} and phases <= {"queued", "starting", "trained", "evaluating", "done"} | {
        p for p in phases if re.fullmatch(r"step [0-2]/2 \(\d+\.\d/s(, \d+ threads)?(, \d+ s left)?\)", p)}
    progress = json.loads((tmp_path / "runs" / "mw-quick" / "wldm" / "progress.json").read_text())
    assert progress["phase"] == "done" and progress["step"] == progress["steps"] == 2
    # each row keeps its share of the cores (share_idle_cores is off by default)
    assert {json.loads((tmp_path / "runs" / "mw-quick" / r / "progress.json").read_text())["threads"]
            for r in ("wldm", "vbet")} == {max(1, (os.cpu_count() or 1) // 2)}
    # the table's commands: this one, finished
    commands = json.loads((tmp_path / "first-mw-quick" / "commands.json").read_text())["commands"]
    assert len(commands) == 1 and commands[0]["finished"] and commands[0]["seconds"] > 0
    assert "commands in commands.json" not in first
    ckpt = tmp_path / "runs" / "mw-quick" / "wldm" / "last.pt"
    stamp = ckpt.stat().st_mtime_ns
    # an earlier command on the table that was killed after 100 s: this one resumes it, and the wall times add up
    (tmp_path / "second-mw-quick").mkdir()
    (tmp_path / "second-mw-quick" / "commands.json").write_text(json.dumps(
        {"commands": [{"started": "2026-01-01T00:00:00Z", "seconds": 100.0, "finished": False}]}))
    text = reproduce("second", cfg, quick=True).read_text()
    total = re.search(r"; (\d+) s over the 2 commands in commands.json", text)
    assert total and int(total.group(1)) >= 100, text
    assert ckpt.stat().st_mtime_ns == stamp  # finished run reused, not retrained
    # ... and its evaluation of this checkpoint under the same protocol read back
    row = re.search(r"^\| wldm \(ordered\) \|.*$", first, re.M).group(0)
    assert "wldm: " in text and "(run reused, eval reused)" in text and row in text
    assert "vbet" not in text
    cfg.reuse_evals = False  # evaluated again: the same episodes (fixed seeds)
    again = reproduce("second", cfg, quick=True).read_text()
    assert "(run reused, eval only)" in again and row in again
    cfg.reuse_evals = True
    assert (tmp_path / "first-mw-quick" / "table.md").exists() and (tmp_path / "second-mw-quick" / "table.md").exists()
    # a row of the same training config under another label shares the run (table8's default-alpha row)
    cfg.tables.third = [{"label": "wldm default alphas", "method": "wldm", "overrides": ["method.alpha2=10.0"],
                         "grid": {"row": "a1=1e-3", "col": "a2=10"}},
                        {"label": "wldm a2=1", "method": "wldm", "overrides": ["method.alpha2=1.0"],
                         "grid": {"row": "a1=1e-3", "col": "a2=1"}}]
    text = reproduce("third", cfg, quick=True).read_text()
    assert "| | a2=10 | a2=1 |" in text and re.search(r"\| a1=1e-3 \| \d\.\d\d ± \d\.\d\d \| \d\.\d\d ± \d\.\d\d \|", text)
    assert ckpt.stat().st_mtime_ns == stamp and "wldm default alphas: " in text
    # ... and so does its evaluation: the label names the report and fixes no episode
    assert "(run of wldm reused, eval reused)" in text
    assert not (tmp_path / "runs" / "mw-quick" / "wldm_default_alphas" / "last.pt").exists()
    shared = EvalReport.load(tmp_path / "runs" / "mw-quick" / "wldm_default_alphas" / "eval-sampled")
    own = EvalReport.load(tmp_path / "runs" / "mw-quick" / "wldm" / "eval-sampled")
    assert shared.label == shared.provenance["protocol"]["label"] == "wldm default alphas" and own.label == "wldm"
    assert shared.per_combo() == own.per_combo() and shared.episodes == own.episodes
    assert row.replace("| wldm (ordered)", "| wldm default alphas (ordered)") in text
    cfg.reuse_evals = False  # a shared run's evaluation is run again too, with the same episodes
    again = reproduce("third", cfg, quick=True).read_text()
    assert "(run of wldm reused, eval only)" in again and row.replace("| wldm (ordered)", "| wldm default alphas (ordered)") in again
    cfg.reuse_evals = True
    assert (tmp_path / "runs" / "mw-quick" / "wldm_a2_1" / "last.pt").exists()  # another config trains its own
    # bf16 rows train in their own run directories (a bf16 run never resumes an fp32 one)
    cfg.precision = "bf16"
    reproduce("second", cfg, quick=True)
    assert ckpt.stat().st_mtime_ns == stamp
    assert load_checkpoint(tmp_path / "runs" / "mw-quick-bf16" / "wldm" / "last.pt")["config"]["precision"] == "bf16"
    assert (tmp_path / "second-mw-quick-bf16" / "table.md").exists()
    cfg.precision = "fp16"
    with pytest.raises(ValueError, match=r"precision must be one of \['bf16', 'fp32'\], got 'fp16'"):
        reproduce("second", cfg, quick=True)


def pair_table_cfg(tiny, out: Path, *extra: str, rows: list[str]):
    """A reproduce config whose table ``pair`` lists ``rows``, trained for 2 steps of a tiny model at the quick
    profile and evaluated in a few short episodes, held out and on the training combinations."""
    from omegaconf import OmegaConf

    cfg = load_config("reproduce", [f"dataset={tiny}", f"out_dir={out}", f"results_dir={out / 'results'}",
                                    "eval.max_episode_steps=20", "validation.enabled=true",
                                    "validation.videos_per_combo=1", "validation.runs_per_video=1", *extra])
    OmegaConf.set_struct(cfg, False)
    cfg.quick.train = ["max_steps=2", "model.hidden=32", "model.layers=1", "model.heads=2",
                       "windows.video_frames=16", "windows.future_max=24", "windows.skill_max=4",
                       "log.wandb=false", "log.progress=false"]
    cfg.quick.eval = {"videos_per_combo": 1, "runs_per_video": 2}
    cfg.tables.pair = list(rows)
    return cfg


def test_a_table_reads_seeds_back_from_stored_evaluations_whose_runs_are_gone(tiny, tmp_path):
    import shutil

    from wldm.reproduce import reproduce
    from wldm.reproduce.status import table_status
    from wldm.reproduce.table import stored_seeds

    def table_cfg(out: Path, *extra: str):
        return pair_table_cfg(tiny, out, "eval.combos=[ODWB]", "eval.bins=[argmax]", *extra, rows=["wldm", "vbet"])

    first = tmp_path / "first"
    reproduce("pair", table_cfg(first), quick=True)
    before = json.loads((first / "results" / "pair-mw-quick.json").read_text())["rows"]
    # the evaluations kept under names of one's own (as committed to git), the run directories gone
    store = tmp_path / "store"
    store.mkdir()
    runs = first / "runs" / "mw-quick"
    shutil.copy(runs / "wldm" / "eval-argmax" / "results.json", store / "wldm_seed0_heldout.json")
    shutil.copy(runs / "wldm" / "eval-train-argmax" / "results.json", store / "wldm_seed0_train.json")
    (store / "notes.json").write_text(json.dumps({"not": "an evaluation"}))
    for kept in ("wldm_seed0_heldout.json", "wldm_seed0_train.json"):  # as if evaluated elsewhere, at another commit
        saved = json.loads((store / kept).read_text())
        saved["provenance"].update(commit="c" * 40, machine="the machine it was evaluated on",
                                   date="2026-01-02T03:04:05+0000")
        (store / kept).write_text(json.dumps(saved))
    shutil.rmtree(first)
    second = tmp_path / "second"
    # --status says which rows the table would read back, and runs nothing
    cfg = table_cfg(second, f"stored_evals=[{store}]")
    status = table_status("pair", cfg, quick=True, stored=stored_seeds("pair", cfg, quick=True))
    assert status.endswith(f"] wldm: read from {store / 'wldm_seed0_heldout.json'} | vbet: queued"), status
    assert not (second / "runs").exists()
    text = reproduce("pair", table_cfg(second, f"stored_evals=[{store}]"), quick=True).read_text()
    after = json.loads((second / "results" / "pair-mw-quick.json").read_text())["rows"]
    assert not (second / "runs" / "mw-quick" / "wldm" / "last.pt").exists()  # read back, not trained
    assert (second / "runs" / "mw-quick" / "vbet" / "last.pt").exists()  # none stored: trained
    assert f"wldm: read from {store / 'wldm_seed0_heldout.json'}" in text
    # the seed read back keeps where it was made; the seed trained here is this machine's
    made = json.loads((second / "pair-mw-quick" / "results.json").read_text())
    trained = json.loads((second / "runs" / "mw-quick" / "vbet" / "eval-argmax" / "results.json").read_text())
    here = trained["provenance"]
    assert here["commit"] == made["commit"]
    assert [(s["commit"], s["machine"], s["date"], s["rows"]) for s in made["sources"]] == [
        ("c" * 40, "the machine it was evaluated on", "2026-01-02", {"wldm": [0]}),
        (here["commit"], here["machine"], here["date"][:10], {"vbet": [0]})]
    kept_table = json.loads((second / "results" / "pair-mw-quick.json").read_text())
    assert kept_table["sources"] == made["sources"]
    for key in ("heldout_ordered", "heldout_set", "train_ordered", "train_set"):
        assert after["wldm"][key] == before["wldm"][key]
        assert after["vbet"][key] == before["vbet"][key]  # (vbet: trained again from its seed, the same run)
    # a row that trains something else is not read from them; nor is another seed
    other = tmp_path / "other"
    cfg = table_cfg(other, f"stored_evals=[{store}]", "seeds=[1]")
    cfg.tables.pair = ["wldm"]
    reproduce("pair", cfg, quick=True)
    assert (other / "runs" / "mw-quick" / "wldm_seed1" / "last.pt").exists()
    cfg = table_cfg(other, f"stored_evals=[{store}]")
    cfg.tables.pair = [{"label": "wldm a2=1", "method": "wldm", "overrides": ["method.alpha2=1.0"]}]
    reproduce("pair", cfg, quick=True)
    assert (other / "runs" / "mw-quick" / "wldm_a2_1" / "last.pt").exists()
    # evaluations of two different checkpoints of the same row and seed: which is meant is the user's to say
    twin = json.loads((store / "wldm_seed0_heldout.json").read_text())
    twin["provenance"]["checkpoint_sha256"] = "0" * 64
    (store / "wldm_seed0_heldout_other_machine.json").write_text(json.dumps(twin))
    with pytest.raises(ValueError, match=r"stored_evals: evaluations of 2 different checkpoints match the same row"):
        reproduce("pair", table_cfg(tmp_path / "third", f"stored_evals=[{store}]"), quick=True)
    with pytest.raises(ValueError, match=r"stored_evals: .*missing is not a folder"):  # before anything trains
        reproduce("pair", table_cfg(tmp_path / "fourth", f"stored_evals=[{tmp_path / 'missing'}]"), quick=True)
    with pytest.raises(ValueError, match=r"stored_evals must be a list of folders, got '.*store'"):
        reproduce("pair", table_cfg(tmp_path / "fourth", f"stored_evals={store}"), quick=True)
    assert not (tmp_path / "fourth" / "runs").exists()


def test_a_table_reads_back_the_evaluations_that_wldm_eval_wrote_of_its_checkpoints(tiny, tmp_path):
    """`wldm eval` of a row's checkpoint under the row's protocol (here the sampled bins the table did not
    run) is read back by `stored_evals` as the row's own evaluation would be, its combinations listed where
    the row names the split; a shorter history is not."""
    import shutil

    from wldm.eval.run import evaluate_checkpoint
    from wldm.reproduce import reproduce

    def table_cfg(out: Path, *extra: str):
        return pair_table_cfg(tiny, out, *extra, rows=["wldm"])

    first = tmp_path / "first"
    reproduce("pair", table_cfg(first, "eval.bins=[argmax]"), quick=True)
    run = first / "runs" / "mw-quick" / "wldm"
    store = tmp_path / "store"
    store.mkdir()
    shutil.copy(run / "eval-argmax" / "results.json", store / "heldout_argmax.json")
    shutil.copy(run / "eval-train-argmax" / "results.json", store / "train_argmax.json")

    def wldm_eval(out: str, *extra: str) -> dict:
        evaluate_checkpoint(load_config("eval", [f"checkpoint={run / 'last.pt'}", "sample=true", "max_episode_steps=20",
                                                 "progress=false", f"out_dir={tmp_path / out}", *extra]))
        return json.loads((tmp_path / out / "results.json").read_text())

    held = wldm_eval("held", "combos=test", "videos_per_combo=1", "runs_per_video=2")
    train_combos = wldm_eval("train", "combos=train", "videos_per_combo=1", "runs_per_video=1")
    short = wldm_eval("short", "combos=test", "videos_per_combo=1", "runs_per_video=2", "history=2")
    (store / "heldout_sampled.json").write_text(json.dumps(held))
    (store / "train_sampled.json").write_text(json.dumps(train_combos))
    shutil.rmtree(first)

    both = table_cfg(tmp_path / "second", "eval.bins=[argmax,sampled]", f"stored_evals=[{store}]")
    reproduce("pair", both, quick=True)
    assert not (tmp_path / "second" / "runs" / "mw-quick" / "wldm" / "last.pt").exists()  # read back, not trained
    row = json.loads((tmp_path / "second" / "results" / "pair-mw-quick.json").read_text())["rows"]["wldm"]
    sampled = EvalReport.from_saved(held).summary()
    assert row["by_bins"]["sampled"]["heldout_ordered"] == [sampled["ordered_mean"]]
    assert row["by_bins"]["sampled"]["train_ordered"] == [EvalReport.from_saved(train_combos).summary()["ordered_mean"]]
    # an evaluation that acted with fewer observations than the row does is not the row's
    (store / "heldout_sampled.json").write_text(json.dumps(short))
    reproduce("pair", table_cfg(tmp_path / "third", "eval.bins=[argmax,sampled]", f"stored_evals=[{store}]"),
              quick=True)
    assert (tmp_path / "third" / "runs" / "mw-quick" / "wldm" / "last.pt").exists()


def test_estimate_times_each_row_briefly_projects_its_full_size_and_keeps_no_run(tiny, tmp_path):
    from omegaconf import OmegaConf

    from wldm.reproduce import row_config
    from wldm.reproduce.estimate import estimate, measure_row

    cfg = load_config("reproduce", [f"dataset={tiny}", f"out_dir={tmp_path}",
                                    f"results_dir={tmp_path / 'results'}", "eval.max_episode_steps=20",
                                    "eval.combos=[ODWB]", "estimate.steps=10", "estimate.warmup=1"])
    OmegaConf.set_struct(cfg, False)
    cfg.quick.train = ["max_steps=5", "model.hidden=32", "model.layers=1", "model.heads=2", "windows.video_frames=16",
                       "windows.future_max=24", "windows.skill_max=4", "log.wandb=false"]
    cfg.quick.eval = {"videos_per_combo": 1, "runs_per_video": 4}
    cfg.tables.pair = ["wldm", {"label": "no MI+", "method": "wldm_no_mi_plus"}]
    ev = {"combos": ["ODWB"], "videos_per_combo": 1, "runs_per_video": 4, "max_episode_steps": 20}
    row = measure_row("wldm", "wldm", [], suite="metaworld", data_dir=tiny, scratch=tmp_path / "scratch", seed=0,
                      extra_train=list(cfg.quick.train), ev=ev, threads=1, steps=10, warmup=1, eval_runs=1)
    # 5 planned steps (max_steps): 1 warm-up step, the 4 left timed
    assert (row.steps, row.measured_steps, row.eval_fraction, row.threads) == (5, 4, 0.25, 1)
    assert row.step_seconds > 0 and row.setup_seconds > 0 and row.eval_seconds > 0
    assert row.seconds == pytest.approx(row.setup_seconds + 5 * row.step_seconds + row.eval_seconds)
    assert row_config("metaworld", "wldm", [], list(cfg.quick.train)).max_steps == 5

    path = estimate("pair", cfg, quick=True, jobs=2)  # both rows at once, in worker processes
    assert path == tmp_path / "pair-mw-quick" / "estimate.md"
    text = path.read_text()
    assert re.search(r"Estimated wall time of `pair` \(metaworld, fp32\) with 2 job\(s\): \*\*\d+\.\d h\*\*", text)
    for label in ("wldm", "no MI+"):  # each row: threads, planned and timed steps, then its rate and times
        assert re.search(rf"^\| {re.escape(label)} \| {max(1, os.cpu_count() // 2)} \| 5 \| 4 \| \d+\.\d{{3}} \|",
                         text, re.M), text
    assert "ran 0.25 of the protocol's runs per video" in text
    # nothing trained is kept: no run directory, no scratch left behind
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pair-mw-quick", "scratch"]
    assert list((tmp_path / "pair-mw-quick").iterdir()) == [path]

    cfg.tables.other = [{"label": "40", "method": "wldm", "data": {"path": str(tmp_path / "none"),
                                                                  "demos_per_combo": 40}}]
    with pytest.raises(ValueError, match=r"needs its datasets on disk; missing: \['.*none'\]"):
        estimate("other", cfg, quick=True)


def test_reproduce_trains_each_row_per_seed_and_writes_the_results_json(tiny, tmp_path):
    from omegaconf import OmegaConf

    from wldm.data.storage import file_sha256
    from wldm.reproduce import reproduce

    cfg = load_config("reproduce", [f"dataset={tiny}", f"out_dir={tmp_path}",
                                    f"results_dir={tmp_path / 'results'}", "eval.max_episode_steps=20",
                                    "eval.combos=[ODWB]", "seeds=[0,1]", f"results_dir={tmp_path / 'results'}"])
    OmegaConf.set_struct(cfg, False)
    cfg.quick.train = ["max_steps=2", "model.hidden=32", "model.layers=1", "model.heads=2", "windows.video_frames=16",
                       "windows.future_max=24", "windows.skill_max=4", "log.wandb=false", "log.progress=false"]
    cfg.quick.eval = {"videos_per_combo": 1, "runs_per_video": 1}
    cfg.tables.seeded = cfg.tables.refused = ["vbet"]
    cfg.validation.enabled = True
    cfg.validation.videos_per_combo, cfg.validation.runs_per_video = 1, 2  # the tiny dataset: 1 demo per combination
    text = reproduce("seeded", cfg, quick=True).read_text()
    runs = tmp_path / "runs" / "mw-quick"
    # one run per seed: seed 0 in the row's own directory (as one-seed tables), seed 1 beside it
    assert load_checkpoint(runs / "vbet" / "last.pt")["seed"] == 0
    assert load_checkpoint(runs / "vbet_seed1" / "last.pt")["seed"] == 1
    assert "| vbet seed1 (ordered) |" in text and "Action bins: argmax (also evaluated: sampled" in text
    assert re.search(r"^\| vbet \| sampled \| 0, 1 \| \d\.\d\d ± \d\.\d\d \| \d\.\d\d / \d\.\d\d \|", text, re.M)
    saved = json.loads((tmp_path / "results" / "seeded-mw-quick.json").read_text())
    own = json.loads((tmp_path / "seeded-mw-quick" / "results.json").read_text())
    # merged into the (empty) results_dir: the table as it is, with where its seeds came from
    assert saved == own
    made_by = json.loads((runs / "vbet" / "eval-argmax" / "results.json").read_text())["provenance"]
    assert saved["sources"] == [{"commit": own["commit"], "machine": made_by["machine"], "date": own["date"],
                                 "rows": {"vbet": [0, 1]}}]
    assert {k: saved[k] for k in ("table", "suite", "profile")} == {"table": "seeded", "suite": "metaworld",
                                                                    "profile": "quick"}
    assert re.fullmatch(r"[0-9a-f]{40}(\+dirty)?|unknown", saved["commit"])
    assert saved["protocol"]["bins"] == ["argmax", "sampled"] and saved["protocol"]["eval"]["runs_per_video"] == 1
    row = saved["rows"]["vbet"]
    assert row["seeds"] == [0, 1] and row["bins"] == "argmax" and set(row["by_bins"]) == {"sampled", "argmax"}
    # each value is the Avg over combinations of that seed's own evaluation
    for mode in ("sampled", "argmax"):
        for i, run in enumerate(("vbet", "vbet_seed1")):
            held = json.loads((runs / run / f"eval-{mode}" / "results.json").read_text())["summary"]
            train = json.loads((runs / run / f"eval-train-{mode}" / "results.json").read_text())["summary"]
            values = row["by_bins"][mode]
            made = json.loads((runs / run / f"eval-{mode}" / "results.json").read_text())["provenance"]
            assert made["seed"] == i and made["protocol"]["bins"] == mode and made["protocol"]["combos"] == ["ODWB"]
            assert made["checkpoint_sha256"] == file_sha256(runs / run / "last.pt") and made["commit"] == saved["commit"]
            assert json.loads((runs / run / f"eval-train-{mode}" / "results.json").read_text())["provenance"][
                "protocol"]["runs_per_video"] == 2
            assert values["heldout_ordered"][i] == held["ordered_mean"]
            assert values["heldout_set"][i] == held["set_mean"]
            assert values["train_ordered"][i] == train["ordered_mean"] and values["train_set"][i] == train["set_mean"]
    assert row["heldout_ordered"] == row["by_bins"]["argmax"]["heldout_ordered"]
    assert len(row["train_set"]) == 2
    cfg.seeds = [0, 0]  # refused before anything is written
    with pytest.raises(ValueError, match=r"seeds must be a list of distinct integers, got \[0, 0\]"):
        reproduce("refused", cfg, quick=True)
    cfg.seeds, cfg.eval.bins = [0], ["greedy"]
    with pytest.raises(ValueError, match=r"eval.bins must list distinct ways of picking the bin from \['argmax', 'sampled'\]"):
        reproduce("refused", cfg, quick=True)
    assert not (tmp_path / "refused-mw-quick").exists()


def test_reproduce_reports_the_floor_per_seed_and_reuses_it(tiny, tmp_path):
    """With ``floor.enabled`` the table trains the state-only floor once per seed on its dataset; the table
    JSON's ``floor`` holds each seed's own floor.json values, a rerun reads them back, a changed setting
    trains again, and an unknown setting is refused before anything is written."""
    from omegaconf import OmegaConf

    from wldm.reproduce import reproduce

    cfg = load_config("reproduce", [f"dataset={tiny}", f"out_dir={tmp_path}", f"results_dir={tmp_path / 'results'}",
                                    "eval.max_episode_steps=10", "eval.combos=[ODWB]", "seeds=[0,1]",
                                    "eval.bins=[argmax]", "floor.enabled=true",
                                    "floor.settings={steps: 3, batch_size: 8, hidden: 16, runs_per_video: 1, "
                                    "max_episode_steps: 10}"])
    OmegaConf.set_struct(cfg, False)
    cfg.quick.train = ["max_steps=1", "model.hidden=32", "model.layers=1", "model.heads=2", "windows.video_frames=16",
                       "windows.future_max=24", "windows.skill_max=4", "log.wandb=false", "log.progress=false"]
    cfg.quick.eval = {"videos_per_combo": 1, "runs_per_video": 1}
    cfg.tables.floored = cfg.tables.refused = ["vbet"]
    text = reproduce("floored", cfg, quick=True).read_text()
    runs = tmp_path / "runs" / "mw-quick"
    floor = json.loads((tmp_path / "results" / "floored-mw-quick.json").read_text())["floor"]
    assert floor["seeds"] == [0, 1] and floor["runs"] == ["floor_seed0", "floor_seed1"]
    assert floor["settings"]["steps"] == 3 and "seed" not in floor["settings"]
    for i in (0, 1):
        record = json.loads((runs / f"floor_seed{i}" / "floor.json").read_text())
        assert record["config"]["seed"] == i and record["config"]["hidden"] == 16
        assert floor["train_ordered"][i] == record["summary"]["ordered_mean"]
        assert floor["train_set"][i] == record["summary"]["set_mean"]
        assert floor["first_task"][i] == record["first_task_rate"]
    assert "Floor (`wldm floor`: state-only BC told the order, MLP 2 x 16, 3 steps of 8 at lr 0.001 (cosine)" in text
    stamp = (runs / "floor_seed1" / "floor.json").stat().st_mtime_ns
    reproduce("floored", cfg, quick=True)
    assert (runs / "floor_seed1" / "floor.json").stat().st_mtime_ns == stamp  # read back, not trained again
    saved = json.loads((runs / "floor_seed1" / "floor.json").read_text())
    del saved["config"]["input_noise"], saved["config"]["lr_schedule"]  # as written before these existed: their defaults
    (runs / "floor_seed1" / "floor.json").write_text(json.dumps(saved))
    stamp = (runs / "floor_seed1" / "floor.json").stat().st_mtime_ns
    reproduce("floored", cfg, quick=True)
    assert (runs / "floor_seed1" / "floor.json").stat().st_mtime_ns == stamp
    cfg.floor.settings.steps = 4
    reproduce("floored", cfg, quick=True)
    assert json.loads((runs / "floor_seed1" / "floor.json").read_text())["config"]["steps"] == 4
    cfg.floor.settings = {"seed": 3}
    with pytest.raises(ValueError, match=r"floor.settings: unknown \['seed'\].*the seeds are the table's"):
        reproduce("refused", cfg, quick=True)
    cfg.floor.settings, cfg.floor.enabled = {}, "yes"
    with pytest.raises(ValueError, match="floor.enabled must be true or false, got 'yes'"):
        reproduce("refused", cfg, quick=True)
    assert not (tmp_path / "refused-mw-quick").exists()


def test_grid_gives_one_seeds_avg_over_combinations_and_several_seeds_mean_over_seeds():
    from wldm.reproduce.report import grid_lines

    def report(*ordered: int) -> EvalReport:  # one episode per combination, its ordered count
        combos = ["ODWB", "DOBW"][: len(ordered)]
        return EvalReport("metaworld", combos, [{"combo": c, "video": 0, "run": 0, "ordered": o, "set": 4, "steps": 10}
                                                for c, o in zip(combos, ordered)])

    spec = [{"label": "a", "method": "wldm", "grid": {"row": "a1=1", "col": "a2=1"}},
            {"label": "b", "method": "wldm", "grid": {"row": "a1=1", "col": "a2=2"}}]
    one = grid_lines(spec, [[report(1, 3)], [report(4, 4)]])
    assert "over the held-out combinations" in one[0] and one[-1] == "| a1=1 | 2.00 ± 1.00 | 4.00 ± 0.00 |"
    seeds = grid_lines(spec, [[report(1, 3), report(4, 4)], [report(0, 0), report(2, 2)]])  # Avgs 2, 4 and 0, 2
    assert "over training seeds" in seeds[0] and seeds[-1] == "| a1=1 | 3.00 ± 1.00 | 1.00 ± 1.00 |"
    assert grid_lines([spec[0], {"label": "c", "method": "vbet"}], [[report(1)], [report(2)]]) == []
    with pytest.raises(ValueError, match="1 rows of reports for the spec's 2 rows"):
        grid_lines(spec, [[report(1)]])


def test_report_averages_per_combination_then_over_combinations():
    from wldm.eval.evaluate import EvalReport

    episodes = [{"combo": "ODWB", "video": 0, "run": r, "ordered": o, "set": s, "steps": 10}
                for r, (o, s) in enumerate([(0, 1), (2, 2), (4, 4)])]
    episodes += [{"combo": "DOBW", "video": 0, "run": r, "ordered": o, "set": s, "steps": 10}
                 for r, (o, s) in enumerate([(1, 3), (3, 3)])]
    report = EvalReport("metaworld", ["ODWB", "DOBW"], episodes)
    # per combination: ODWB ordered (0+2+4)/3 = 2, set 7/3; DOBW ordered 2, set 3
    assert report.per_combo() == {"ODWB": {"ordered": 2.0, "set": 7 / 3, "episodes": 3},
                                  "DOBW": {"ordered": 2.0, "set": 3.0, "episodes": 2}}
    s = report.summary()  # the paper's Avg: mean +- (population) std over the combinations' means
    assert s["ordered_mean"] == 2.0 and s["ordered_std"] == 0.0
    assert s["set_mean"] == pytest.approx(8 / 3) and s["set_std"] == pytest.approx(1 / 3)
