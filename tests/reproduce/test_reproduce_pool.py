"""`wldm reproduce`'s worker pool: rows in parallel, shared cores, failures reported at once."""

import json
import os
import time
from pathlib import Path

import pytest

from wldm.config import load_config
from wldm.train import load_checkpoint


def test_rows_sharing_cores_take_the_threads_of_the_rows_not_running(monkeypatch):
    import multiprocessing as mp

    import wldm.reproduce.pool as rp

    active = mp.get_context("spawn").Value("i", 2)
    monkeypatch.setattr(rp, "_active_rows", active)
    monkeypatch.setattr(rp, "_cores", 4)
    assert rp.shared_threads() == 2
    active.value = 1
    assert rp.shared_threads() == 4  # the other row is done and no row is queued: its cores join
    active.value = 5
    assert rp.shared_threads() == 1
    active.value = 0
    assert rp.shared_threads() == 4


def _wait_for(condition, what: str, seconds: float = 120.0) -> None:
    import time

    deadline = time.monotonic() + seconds
    while not condition():
        if time.monotonic() > deadline:
            raise TimeoutError(f"waited {seconds:.0f} s for {what}")
        time.sleep(0.01)


def _probe_row(label: str, done: str) -> tuple[int, int]:
    """A table row in a reproduce worker that reports ``(active rows, its threads)``: ``first`` while both rows
    run, ``second`` once ``first`` has ended (each waits for its moment, so no timing decides the outcome)."""
    import wldm.reproduce.pool as rp

    if label == "first":
        _wait_for(lambda: rp.active_rows() == 2, "both rows to start")
        seen = rp.active_rows(), rp.shared_threads()
        Path(done).write_text("")
        return seen
    _wait_for(lambda: Path(done).exists() and rp.active_rows() == 1, "the first row to end")
    return rp.active_rows(), rp.shared_threads()


def test_reproduce_workers_count_their_rows_and_a_row_left_alone_takes_the_idle_cores(tmp_path):
    from functools import partial

    from wldm.reproduce import CommandClock, run_rows

    row = partial(_probe_row, done=str(tmp_path / "first-done"))
    entries = [("first",), ("second",)]
    seen = run_rows(row, entries, jobs=2, runs=tmp_path, started=0.0, status_every=0,
                     clock=CommandClock(tmp_path / "table"), share_cores=4)
    assert seen == [(2, 2), (1, 4)]
    # without sharing, workers count nothing and rows keep their threads
    assert run_rows(_active_rows_seen, [(), ()], jobs=2, runs=tmp_path, started=0.0, status_every=0,
                     clock=CommandClock(tmp_path / "table")) == [0, 0]


def _row_that_fails_or_waits(label: str, flag: str) -> str:
    import wldm.reproduce.pool as rp

    started = Path(flag, "slow started")
    if label == "bad":  # fails once "slow" runs, however long its worker took to unpickle and start it
        deadline = time.monotonic() + 120
        while not started.exists():
            assert time.monotonic() < deadline, "the slow row never started"
            time.sleep(0.05)
        raise ValueError("bad row's config")
    if label == "slow":
        # held until "bad" has failed; then each queued row is taken after the stop was set, by this worker
        # or by the one that failed
        started.write_text("")
        assert rp._stop.wait(timeout=120), "the failed row never set the stop event"
    Path(flag, label).write_text("")
    return label


def test_a_failed_row_is_reported_at_once_and_the_running_rows_finish_first(tmp_path, capfd):
    from functools import partial

    from wldm.reproduce import CommandClock, run_rows

    row = partial(_row_that_fails_or_waits, flag=str(tmp_path))
    entries = [("slow",), ("bad",), ("queued 1",), ("queued 2",), ("queued 3",)]
    with pytest.raises(ValueError, match="bad row's config"):
        run_rows(row, entries, jobs=2, runs=tmp_path, started=0.0, status_every=0,
                 clock=CommandClock(tmp_path / "table"))
    err = capfd.readouterr().err
    assert "row 'bad' failed; no queued row starts" in err and "bad row's config" in err
    assert (tmp_path / "slow").exists()  # the running row was not killed
    # none of the queued rows started, though the pool had handed some to its workers before "bad" failed
    assert not any((tmp_path / f"queued {i}").exists() for i in (1, 2, 3))


def _active_rows_seen() -> int:
    import wldm.reproduce.pool as rp

    return rp.active_rows()


@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="two jobs need two cores to share")
def test_with_share_idle_cores_rows_train_runs_of_their_own_and_the_flag_is_checked(tiny, tmp_path):
    from omegaconf import OmegaConf

    from wldm.reproduce import reproduce

    cfg = load_config("reproduce", [f"dataset={tiny}", f"out_dir={tmp_path}",
                                    f"results_dir={tmp_path / 'results'}", "eval.max_episode_steps=20",
                                    "eval.combos=[ODWB]", "share_idle_cores=true", "status_every=0"])
    OmegaConf.set_struct(cfg, False)
    cfg.quick.train = ["model.hidden=32", "model.layers=1", "model.heads=2", "windows.video_frames=16",
                       "windows.future_max=24", "windows.skill_max=4", "log.wandb=false", "log.every=1"]
    cfg.quick.eval = {"videos_per_combo": 1, "runs_per_video": 1}
    cfg.tables.uneven = [{"label": "short", "method": "vbet", "overrides": ["max_steps=2"]},
                         {"label": "long", "method": "vbet", "overrides": ["max_steps=300"]}]
    reproduce("uneven", cfg, quick=True, jobs=2)
    share = max(1, os.cpu_count() // 2)
    # each row asked for its threads as it went: a share of the cores, or both shares once the other was done
    # (which row ends first is up to timing; that a row left alone takes the idle cores is checked above)
    for r in ("short", "long"):
        assert json.loads((tmp_path / "runs" / "mw-quick" / r / "progress.json").read_text())["threads"] in {
            share, 2 * share}
    # rows that differ only in their length train runs of their own (none resumes and extends the other's)
    steps = {r: load_checkpoint(tmp_path / "runs" / "mw-quick" / r / "last.pt")["step"] for r in ("short", "long")}
    assert steps == {"short": 2, "long": 300}
    with pytest.raises(ValueError, match="share_idle_cores must be true or false"):
        cfg.share_idle_cores = "yes"
        reproduce("uneven", cfg, quick=True, jobs=2)
    # refused before anything ran: the table's record holds only the command that made it
    commands = json.loads((tmp_path / "uneven-mw-quick" / "commands.json").read_text())["commands"]
    assert [c["finished"] for c in commands] == [True]


def test_a_table_runs_its_rows_in_order_each_on_the_first_free_worker():
    from wldm.reproduce.estimate import schedule

    assert schedule([3, 1, 1, 1], jobs=2) == 3  # the long row on one worker, the three short ones on the other
    assert schedule([1, 3, 1], jobs=2) == 3
    assert schedule([2, 2, 2], jobs=2) == 4
    assert schedule([2, 2, 2], jobs=1) == 6
    with pytest.raises(ValueError, match="positive number of workers"):
        schedule([1], jobs=0)
