"""`kill` of a running command: its worker processes stop with it, and nothing half-written looks complete."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from wldm.interrupt import SIGTERM_EXIT, sigterm_unwinds


def _children(pid: int) -> list[int]:
    """Worker processes whose parent is ``pid`` (not ``multiprocessing``'s resource tracker)."""
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            cmdline = (entry / "cmdline").read_bytes()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if ppid == pid and b"resource_tracker" not in cmdline:
            out.append(int(entry.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"  # a zombie has exited (nobody reaped it yet)


def test_sigterm_unwinds_raises_system_exit_and_restores_the_handler():
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(SystemExit) as info:
        with sigterm_unwinds():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)  # the handler runs at the next bytecode; never reached
    assert info.value.code == SIGTERM_EXIT == 143
    assert signal.getsignal(signal.SIGTERM) is before


def _kill_once(cmd: list[str], ready: re.Pattern, timeout: float = 180) -> tuple[int, list[int], str]:
    """Run ``cmd``; once its output matches ``ready``, SIGTERM it. Returns its exit status, its
    worker processes at the kill and its output; no process outlives this call."""
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            env=os.environ | {"PYTHONUNBUFFERED": "1"})
    log = bytearray()
    reader = threading.Thread(target=lambda: [log.extend(chunk) for chunk in iter(lambda: proc.stdout.read1(1024), b"")],
                              daemon=True)
    reader.start()
    workers: list[int] = []
    try:
        deadline = time.monotonic() + timeout
        while not ready.search(log.decode(errors="replace")):
            assert proc.poll() is None, f"ended before the kill: {bytes(log)[-2000:]!r}"
            assert time.monotonic() < deadline, f"not ready in {timeout} s: {bytes(log)[-2000:]!r}"
            time.sleep(0.2)
        workers = _children(proc.pid)
        assert workers and all(_alive(w) for w in workers)
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(timeout=60)
        deadline = time.monotonic() + 30
        while any(_alive(w) for w in workers) and time.monotonic() < deadline:
            time.sleep(0.2)
        return rc, workers, log.decode(errors="replace")
    finally:  # a failed test leaves no processes behind
        for pid in [proc.pid, *workers, *_children(proc.pid)]:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
        proc.wait(timeout=30)


needs_proc = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc (Linux)")


@needs_proc
def test_killed_collection_stops_its_workers_and_writes_no_dataset(tmp_path):
    out = tmp_path / "ds"
    cmd = [sys.executable, "-m", "wldm", "collect", "--suite", "metaworld", "--combos", "DOBW", "ODWB",
           "--demos-per-combo", "4", "--workers", "2", "--out", str(out)]
    # the first demonstration is in: both workers are collecting
    rc, workers, _ = _kill_once(cmd, re.compile(r" 1/8 "))
    assert rc == SIGTERM_EXIT and len(workers) == 2
    assert not any(_alive(w) for w in workers), "collector workers outlived the killed command"
    assert not out.exists()  # no dataset; the finished shards stay in the partial directory for a resume
    assert (tmp_path / ".ds.partial" / "config.json").exists()


@needs_proc
def test_killed_reproduce_stops_its_running_rows_and_writes_no_table(tmp_path):
    from wldm.data.collect import CollectConfig, collect

    data = collect(CollectConfig(combos=["DOWB", "ODWB"], demos_per_combo=1, workers=1, n_clusters=8),
                   tmp_path / "mw", progress=False)
    train = ["epochs=100000", "model.hidden=32", "model.layers=1", "model.heads=2", "windows.video_frames=16",
             "windows.future_max=24", "windows.skill_max=4", "log.wandb=false"]
    cmd = [sys.executable, "-m", "wldm", "reproduce", "rows", "--quick", "--jobs", "2", f"dataset={data}",
           f"out_dir={tmp_path / 'out'}", "status_every=0.5", "+tables.rows=[wldm,vbet,vdt]",
           "quick.train=[" + ",".join(f"'{t}'" for t in train) + "]"]
    # both rows are training (hours of steps): a kill must not wait for them
    rc, workers, log = _kill_once(cmd, re.compile(r"wldm: step \d+/\d{6,} .* vbet: step \d+/\d{6,}"))
    assert rc == SIGTERM_EXIT, log[-2000:]
    assert len(workers) == 2 and not any(_alive(w) for w in workers), "row workers outlived the killed command"
    assert not (tmp_path / "out" / "rows-mw-quick" / "table.md").exists()
    # its wall time is kept for the command that resumes the table
    commands = json.loads((tmp_path / "out" / "rows-mw-quick" / "commands.json").read_text())["commands"]
    assert len(commands) == 1 and not commands[0]["finished"] and commands[0]["seconds"] > 0
    # the queued row never starts: a killed worker ends, it does not take the next row
    assert not (tmp_path / "out" / "runs" / "mw-quick" / "vdt").exists()
