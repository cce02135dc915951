"""Nothing lost, nothing run that was not asked for: output directories belong to one run, bad input is refused
before anything is written, and checkpoints and datasets from others run no code.

Each test is one way a user lost work or ran foreign code, and asserts the refusal and that nothing on disk
changed."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from wldm.checkpoint import load_checkpoint
from wldm.cli import main
from wldm.config import UnknownConfigKeyError, load_config
from wldm.data.collect import CollectConfig, collect
from wldm.interrupt import SIGTERM_EXIT
from wldm.rundir import OutputExistsError, OutputLockedError
from wldm.train import train

ROOT = Path(__file__).resolve().parents[1]
SMALL = ["model.hidden=32", "model.layers=1", "model.heads=2", "windows.video_frames=16", "windows.future_max=24",
         "windows.skill_max=4", "batch_size=64", "log.progress=false", "log.wandb=false", "log.every=5"]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    """One demonstration of a training and of a held-out order."""
    out = tmp_path_factory.mktemp("tiny") / "mw"
    return collect(CollectConfig(combos=["DOWB", "ODWB"], demos_per_combo=1, workers=1, n_clusters=8), out,
                   progress=False)


@pytest.fixture(scope="module")
def other_tiny(tmp_path_factory) -> Path:
    """The same orders, other demonstrations (another collection seed): another hash."""
    out = tmp_path_factory.mktemp("other") / "mw"
    return collect(CollectConfig(combos=["DOWB", "ODWB"], demos_per_combo=1, workers=1, n_clusters=8, seed=1), out,
                   progress=False)


def cfg(data: Path, out_dir: Path, *extra: str):
    return load_config("train", ["experiment=mw", "method=wldm", f"dataset={data}", f"out_dir={out_dir}", *SMALL,
                                 *extra])


def snapshot(folder: Path) -> dict[str, str]:
    """``{relative path: SHA-256}`` of every file under ``folder`` (``{}`` if it does not exist)."""
    if not folder.exists():
        return {}
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def trained(tiny, tmp_path_factory) -> Path:
    """A finished 4-step WL-DM run."""
    return train(cfg(tiny, tmp_path_factory.mktemp("trained") / "run", "max_steps=4"))


# 1: a second run into the same out_dir replaced the first one's checkpoint
def test_a_second_run_into_a_run_directory_is_refused_and_the_first_checkpoint_kept(tiny, trained, tmp_path):
    before = snapshot(trained)
    with pytest.raises(OutputExistsError, match=r"already holds a training run \(last.pt, config.yaml"):
        train(load_config("train", ["experiment=mw", "method=vbet", f"dataset={tiny}", f"out_dir={trained}", *SMALL,
                                    "max_steps=3"]))
    assert snapshot(trained) == before
    # the README's command twice: the same refusal, by the command line
    assert main(["train", "experiment=mw", "method=wldm", f"dataset={tiny}", f"out_dir={trained}", *SMALL,
                 "max_steps=4", "resume=true"]) == 0  # resuming the same finished run changes nothing
    assert load_checkpoint(trained / "last.pt")["step"] == 4
    # overwrite=true is the fresh start: the old run's files go, the new run's come
    run = tmp_path / "again"
    shutil.copytree(trained, run)
    (run / "notes.txt").write_text("mine")
    train(load_config("train", ["experiment=mw", "method=vbet", f"dataset={tiny}", f"out_dir={run}", *SMALL,
                                "max_steps=3", "overwrite=true"]))
    state = load_checkpoint(run / "last.pt")
    assert (state["method"], state["step"]) == ("vbet", 3)
    assert (run / "notes.txt").read_text() == "mine"  # what wldm did not write stays
    with pytest.raises(ValueError, match="resume=true and overwrite=true contradict"):
        train(cfg(tiny, run, "max_steps=3", "overwrite=true", "resume=true"))


# 2: two trainings on one out_dir both "succeeded", the config of one beside the checkpoint of the other
def test_a_second_training_while_the_first_works_in_the_directory_is_refused_with_its_pid(tiny, tmp_path):
    run = tmp_path / "shared"
    args = ["experiment=mw", "method=wldm", f"dataset={tiny}", f"out_dir={run}", *SMALL, "max_steps=4000",
            "checkpoint_every=10"]
    first = subprocess.Popen([sys.executable, "-m", "wldm", "train", *args, "seed=1"], cwd=ROOT,
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)

    def wait_for(path: Path, what: str) -> None:
        deadline = time.time() + 120
        while not path.exists():
            assert first.poll() is None, first.stderr.read().decode()[-2000:]
            assert time.time() < deadline, f"the first run never {what}"
            time.sleep(0.2)

    try:
        wait_for(run / "progress.json", "started")  # written once the first run holds the lock
        with pytest.raises(OutputExistsError):  # its config.yaml is there
            train(load_config("train", [*args, "seed=2"]))
        with pytest.raises(OutputLockedError, match=rf"in use by another wldm process \(PID {first.pid}\)"):
            train(load_config("train", [*args, "seed=1", "resume=true"]))  # the same run, while it trains
        wait_for(run / "last.pt", "checkpointed")
    finally:
        first.terminate()  # (it would train 4000 steps: long enough to be refused while it works)
        assert first.wait(timeout=120) == SIGTERM_EXIT
    state = load_checkpoint(run / "last.pt")
    assert state["seed"] == 1 and "seed: 1" in (run / "config.yaml").read_text()


# 3 and 4: collecting into a user's folder deleted their file (--overwrite), or collected everything first
def test_collecting_into_a_folder_that_is_no_dataset_is_refused_before_any_work(tmp_path):
    folder = tmp_path / "F"
    folder.mkdir()
    (folder / "thesis.tex").write_text("years of work")
    for flags in (["--overwrite"], []):
        started = time.perf_counter()
        with pytest.raises(FileExistsError, match=r"F is not a wldm dataset \(no meta.json\) and is not empty "
                                                  r"\(\['thesis.tex'\]\); refusing to replace it"):
            main(["collect", "--suite", "metaworld", "--out", str(folder), "--combos", "DOWB", "--demos-per-combo",
                  "1", "--workers", "1", "--no-progress", *flags])
        assert time.perf_counter() - started < 5  # refused up front, not after an episode was collected
    assert (folder / "thesis.tex").read_text() == "years of work"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["F"]  # no partial collection, no lock beside it


def test_overwrite_replaces_a_wldm_dataset_and_only_a_wldm_dataset(tiny, tmp_path):
    data = tmp_path / "data"
    shutil.copytree(tiny, data)
    with pytest.raises(FileExistsError, match="already holds a dataset; pass --overwrite"):
        collect(CollectConfig(combos=["DOWB"], demos_per_combo=1, workers=1, n_clusters=8), data, progress=False)
    (data / "steps" / "my_notes.txt").write_text("mine")
    before = snapshot(data)
    with pytest.raises(FileExistsError, match=r"holds files that are not its dataset's \(\['steps/my_notes.txt'\]\)"):
        collect(CollectConfig(combos=["DOWB"], demos_per_combo=1, workers=1, n_clusters=8), data, overwrite=True,
                progress=False)
    assert snapshot(data) == before
    (data / "steps" / "my_notes.txt").unlink()
    collect(CollectConfig(combos=["DOWB"], demos_per_combo=1, workers=1, n_clusters=8), data, overwrite=True,
            progress=False)
    assert json.loads((data / "meta.json").read_text())["combos"] == ["DOWB"]
    empty = tmp_path / "empty"
    empty.mkdir()
    collect(CollectConfig(combos=["DOWB"], demos_per_combo=1, workers=1, n_clusters=8), empty, progress=False)
    assert (empty / "meta.json").is_file()


# 5 and 10: counts below 1 or a dataset that is not there "trained" (or wrote a run directory first)
@pytest.mark.parametrize("override, message", [
    ("max_steps=0", "max_steps must be null or an integer >= 1, got 0"),
    ("max_steps=-5", "max_steps must be null or an integer >= 1, got -5"),
    ("epochs=0", "epochs must be an integer >= 1, got 0"),
    ("batch_size=0", "batch_size must be an integer >= 1, got 0"),
    ("checkpoint_every=0", "checkpoint_every must be null or an integer >= 1, got 0"),
])
def test_counts_below_one_are_refused_by_name_before_anything_is_written(tiny, tmp_path, override, message):
    with pytest.raises(ValueError, match=message):
        train(cfg(tiny, tmp_path / "run", override))
    assert not (tmp_path / "run").exists()


def test_a_dataset_path_that_holds_no_dataset_is_refused_before_a_run_directory_is_made(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"dataset=.*nowhere does not exist; collect one with `wldm collect "
                                                r"--suite metaworld --out"):
        train(cfg(tmp_path / "nowhere", tmp_path / "run"))
    (tmp_path / "not-data").mkdir()
    with pytest.raises(FileNotFoundError, match="holds no wldm dataset"):
        train(cfg(tmp_path / "not-data", tmp_path / "run"))
    assert not (tmp_path / "run").exists()


def test_the_command_line_reports_bad_input_in_one_line_and_exits_2(tiny, tmp_path):
    command = [sys.executable, "-m", "wldm", "train", "experiment=mw", f"dataset={tiny}", f"out_dir={tmp_path / 'r'}",
               "epochs=0"]
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, env=os.environ | {"WLDM_TRACEBACK": ""})
    assert done.returncode == 2
    assert done.stderr.strip().splitlines()[-1] == "wldm: error: epochs must be an integer >= 1, got 0"
    assert "Traceback" not in done.stderr and not (tmp_path / "r").exists()


# 6: a checkpoint's imports ran a module from the working directory
def test_a_checkpoints_own_imports_run_nothing_unless_the_user_names_them(trained, tmp_path, monkeypatch):
    state = torch.load(trained / "last.pt", weights_only=True)
    state["config"]["imports"] = ["evil_mod"]
    torch.save(state, tmp_path / "given.pt")
    (tmp_path / "evil_mod.py").write_text(f"open({str(tmp_path / 'evil-ran')!r}, 'w').close()\n")
    monkeypatch.chdir(tmp_path)
    path_before = list(sys.path)
    with pytest.raises(PermissionError, match=r"the checkpoint asks to import \['evil_mod'\], which you did not name"):
        main(["eval", f"checkpoint={tmp_path / 'given.pt'}", "out_dir=ev", "progress=false"])
    assert not (tmp_path / "evil-ran").exists() and "evil_mod" not in sys.modules
    assert not (tmp_path / "ev").exists()
    # named, it is imported as any import is: the working directory is not searched unless it is on PYTHONPATH
    with pytest.raises(ModuleNotFoundError, match="put its folder on PYTHONPATH"):
        main(["eval", f"checkpoint={tmp_path / 'given.pt'}", "imports=[evil_mod]", "out_dir=ev", "progress=false"])
    assert sys.path == path_before and not (tmp_path / "evil-ran").exists()


# 7: a dataset's pickled field ran when the dataset was read
def test_a_dataset_with_a_pickled_field_is_refused_unread_even_with_its_hashes_recomputed(tiny, tmp_path):
    from tensordict import NonTensorData, TensorDict

    from wldm.data.storage import content_hash, file_manifest, read_meta, write_meta

    marker = tmp_path / "pickle-ran"

    class Payload:
        def __reduce__(self):
            return (open, (str(marker), "w"))

    data = tmp_path / "forged"
    shutil.copytree(tiny, data)
    steps = TensorDict.load_memmap(data / "steps", allow_pickle=False).clone()
    steps["note"] = NonTensorData(Payload(), batch_size=steps.batch_size)
    shutil.rmtree(data / "steps")
    steps.memmap(prefix=data / "steps")
    meta = read_meta(data)
    meta["manifest"] = file_manifest(data)
    meta["hash"] = content_hash(meta["manifest"])
    write_meta(data, meta)  # every integrity check passes: a forger recomputes them all
    assert any(p.suffix == ".pickle" for p in (data / "steps").rglob("*"))
    with pytest.raises(Exception, match="Refusing to load pickled non-tensor data"):
        main(["data", "info", str(data)])
    assert not marker.exists()


# 8: an empty or garbage checkpoint gave a bare EOFError, or advice to load it unsafely
@pytest.mark.parametrize("content", [b"", os.urandom(1024)], ids=["empty", "random"])
def test_a_file_that_is_no_checkpoint_is_named_and_no_unsafe_advice_given(tmp_path, content):
    path = tmp_path / "model.pt"
    path.write_bytes(content)
    with pytest.raises(ValueError) as refused:
        main(["eval", f"checkpoint={path}", f"out_dir={tmp_path / 'ev'}"])
    message = str(refused.value)
    assert message.startswith(f"{path} is not a wldm checkpoint") and "a wldm checkpoint is a torch.save file" in message
    assert "weights_only=False" not in message and not (tmp_path / "ev").exists()


# 9: a typo appended with + was ignored, and the default method trained
def test_an_unknown_key_is_refused_with_the_nearest_valid_one(tiny, tmp_path):
    for override, near in (("+methd=vbet", "method"), ("methd=vbet", "method"), ("+model.hiden=8", "model.hidden"),
                           ("+max_step=3", "max_steps")):
        with pytest.raises(UnknownConfigKeyError, match=rf"'{override.lstrip('+').split('=')[0]}' "
                                                        rf"\(did you mean '{near}'\?\)"):
            train(load_config("train", ["experiment=mw", f"dataset={tiny}", f"out_dir={tmp_path / 'run'}", override]))
    assert not (tmp_path / "run").exists()
    for name, override in (("eval", "+runs_per_vidoe=2"), ("reproduce", "+seed_list=[1]"), ("collect", "+workrs=1")):
        with pytest.raises(UnknownConfigKeyError, match=f"unknown key.* of configs/{name}.yaml"):
            load_config(name, ["checkpoint=x", override] if name == "eval" else [override])


# 11: a resume refused for its dataset rewrote config.yaml anyway
def test_a_resume_refused_for_its_dataset_changes_nothing(trained, other_tiny, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(trained, run)
    before = snapshot(run)
    with pytest.raises(ValueError, match=r"cannot resume .*last.pt: it was trained on dataset [0-9a-f]{12}, not "):
        train(cfg(other_tiny, run, "max_steps=8", "resume=true"))
    assert snapshot(run) == before


def test_every_methods_run_is_the_same_training_to_the_code_that_made_it():
    """A run resumes, is shared and is read back only where its saved config trains what the config now does.
    A method that leaves out a trunk key with a default (WL-DM+V-DT's ``action_noise``) once failed that
    against its own checkpoint: its interrupted runs could not resume, and its evaluations were not read back."""
    from omegaconf import OmegaConf

    from wldm.reproduce.specs import row_config
    from wldm.train import config_differences

    methods = sorted(p.stem for p in (ROOT / "configs" / "method").glob("*.yaml"))
    assert {"wldm_vdt", "vdt", "wldm", "vbet"} <= set(methods)
    for suite in ("metaworld", "kitchen"):
        for method in methods:
            cfg = row_config(suite, method, [], [])
            saved = OmegaConf.to_container(cfg, resolve=True)  # as its checkpoint and evaluations hold it
            assert not config_differences(saved, cfg), (suite, method)
    # WL-DM+V-DT's runs from before its config named the dt trunk's defaults (the committed Table 7's) still match
    saved = OmegaConf.to_container(row_config("metaworld", "wldm_vdt", [], []), resolve=True)
    older = saved | {"method": saved["method"] | {"trunk": {"history_dropout": 0.5}}}
    assert not config_differences(older, row_config("metaworld", "wldm_vdt", [], []))
    # a difference that trains something else is still one, whichever side omits the key
    vdt = row_config("metaworld", "wldm_vdt", ["method.trunk.action_noise=0.3"], [])
    assert list(config_differences(saved, vdt)) == ["method"]
    assert list(config_differences(older, vdt)) == ["method"]


# 12: a one-row, one-seed rerun replaced the committed four-row, three-seed table
def tiny_reproduce_config(tiny, out_dir, *extra):
    from omegaconf import OmegaConf

    cfg = load_config("reproduce", [f"dataset={tiny}", f"out_dir={out_dir}", "eval.max_episode_steps=20",
                                    "eval.combos=[ODWB]", *extra])
    OmegaConf.set_struct(cfg, False)
    cfg.quick.train = ["max_steps=2", *SMALL[:6], "log.wandb=false", "log.progress=false"]
    cfg.quick.eval = {"videos_per_combo": 1, "runs_per_video": 1}
    return cfg


def test_a_partial_rerun_never_replaces_a_more_complete_table(tiny, tmp_path):
    from wldm.reproduce import reproduce
    from wldm.reproduce.merge import MergeConflict

    results = tmp_path / "results"
    results.mkdir()
    committed = results / "table1-mw-quick.json"
    shutil.copy(ROOT / "results" / "runs" / "table1-mw-quick.json", committed)  # four rows, three seeds
    before = committed.read_bytes()
    cfg = tiny_reproduce_config(tiny, tmp_path / "out", "seeds=[0]")
    cfg.tables.table1 = ["vbet"]  # as `--row vbet` leaves it
    table = reproduce("table1", cfg, quick=True)
    assert committed.read_bytes() == before  # by default nothing outside out_dir is written
    own = json.loads((table.parent / "results.json").read_text())
    assert list(own["rows"]) == ["vbet"] and own["rows"]["vbet"]["seeds"] == [0]
    assert own["rows"]["vbet"]["dataset_hashes"] == [json.loads((tiny / "meta.json").read_text())["hash"]]
    # merging into the committed table is the explicit step; another protocol's seeds are refused, not mixed in
    with pytest.raises(MergeConflict, match="their protocols differ in"):
        main(["results", "merge", str(table.parent / "results.json"), "--into", str(committed)])
    assert committed.read_bytes() == before
    # the same protocol merges: every row and seed of both, and a seed that disagrees is refused
    cfg1 = tiny_reproduce_config(tiny, tmp_path / "out1", "seeds=[1]", f"results_dir={tmp_path / 'mine'}")
    cfg1.tables.table1 = ["vbet"]
    cfg0 = tiny_reproduce_config(tiny, tmp_path / "out", "seeds=[0]", f"results_dir={tmp_path / 'mine'}")
    cfg0.tables.table1 = ["vbet"]
    reproduce("table1", cfg0, quick=True)  # (read back: the run and its evaluation are there)
    reproduce("table1", cfg1, quick=True)
    merged = json.loads((tmp_path / "mine" / "table1-mw-quick.json").read_text())
    assert merged["rows"]["vbet"]["seeds"] == [0, 1] and merged["protocol"]["seeds"] == [0, 1]
    assert [s["rows"] for s in merged["sources"]] == [{"vbet": [0]}, {"vbet": [1]}]
    forged = json.loads((tmp_path / "out1" / "table1-mw-quick" / "results.json").read_text())
    forged["rows"]["vbet"]["heldout_ordered"] = [9.0]
    (tmp_path / "forged.json").write_text(json.dumps(forged))
    mine = (tmp_path / "mine" / "table1-mw-quick.json").read_bytes()
    with pytest.raises(MergeConflict, match=r"row 'vbet' seed 1: .* differ in \['heldout_ordered'\]"):
        main(["results", "merge", str(tmp_path / "forged.json"), "--into", str(tmp_path / "mine" / "table1-mw-quick.json")])
    assert (tmp_path / "mine" / "table1-mw-quick.json").read_bytes() == mine


def test_merging_a_committed_table_split_in_two_gives_it_back():
    """Rows and seeds of the committed Table 1, split into two partial tables and merged, are the table again."""
    from wldm.reproduce.merge import merge_tables

    full = json.loads((ROOT / "results" / "runs" / "table1-mw-quick.json").read_text())

    def part(seeds: list[int]) -> dict:
        out = json.loads(json.dumps(full))
        for row in out["rows"].values():
            keep = [i for i, s in enumerate(row["seeds"]) if s in seeds]
            for key, values in list(row.items()):
                if isinstance(values, list) and len(values) == len(row["seeds"]) and key != "seeds":
                    row[key] = [values[i] for i in keep]
            for mode in row["by_bins"].values():
                for key, values in mode.items():
                    mode[key] = [values[i] for i in keep] if values else values
            row["seeds"] = [row["seeds"][i] for i in keep]
        return out

    merged = merge_tables(part([2]), part([0, 1]))
    for label, row in full["rows"].items():
        for key in ("seeds", "heldout_ordered", "train_ordered", "heldout_set", "train_set", "runs"):
            assert merged["rows"][label][key] == row[key], (label, key)
        assert merged["rows"][label]["by_bins"] == row["by_bins"]


def test_a_seed_read_back_into_a_table_keeps_the_source_it_was_made_on():
    """Merging a table that holds a committed seed again (read back from its evaluations elsewhere, on another
    machine) adds a source for its new seeds only, so the committed seed's machine stays the one it was made on."""
    from wldm.reproduce.compare import seed_machine
    from wldm.reproduce.merge import merge_tables

    committed = json.loads((ROOT / "results" / "runs" / "table1-mw-quick.json").read_text())
    label = next(iter(committed["rows"]))
    seeds = committed["rows"][label]["seeds"]
    old = json.loads(json.dumps(committed))
    old.pop("sources", None)
    old["machine"] = "the machine it was trained on"
    again = json.loads(json.dumps(committed))
    again.pop("sources", None)
    again["machine"] = "a machine that only read it back"
    merged = merge_tables(old, again)
    assert [s["machine"] for s in merged["sources"]] == ["the machine it was trained on"]
    assert seed_machine(merged, label, seeds[0]) == "the machine it was trained on"


def test_paired_data_trains_each_seed_on_its_own_collection(tiny, tmp_path):
    """``paired_data=true``: seed s trains on ``<dataset>-seed<s>``, collected with seed s, and the table records
    each seed's data; a folder there that holds another seed's data is refused before anything trains."""
    from wldm.reproduce import reproduce

    data = tmp_path / "mw"
    shutil.copytree(tiny, data)
    seed1 = collect(CollectConfig(combos=["DOWB", "ODWB"], demos_per_combo=1, workers=1, n_clusters=8, seed=1),
                    tmp_path / "mw-seed1", progress=False)
    cfg = tiny_reproduce_config(data, tmp_path / "out", "seeds=[0,1]", "paired_data=true")
    cfg.tables.table1 = ["vbet"]
    table = reproduce("table1", cfg, quick=True)
    row = json.loads((table.parent / "results.json").read_text())["rows"]["vbet"]
    hashes = [json.loads((d / "meta.json").read_text())["hash"] for d in (data, seed1)]
    assert row["seeds"] == [0, 1] and row["dataset_hashes"] == hashes and hashes[0] != hashes[1]
    shutil.rmtree(seed1)
    shutil.copytree(tiny, seed1)  # seed 0's data where seed 1's belongs
    cfg2 = tiny_reproduce_config(data, tmp_path / "out2", "seeds=[0,1]", "paired_data=true")
    cfg2.tables.table1 = ["vbet"]
    with pytest.raises(ValueError, match=r"paired_data: .*mw-seed1 holds data collected with seed 0, not 1"):
        reproduce("table1", cfg2, quick=True)
    assert not (tmp_path / "out2" / "runs").exists()
