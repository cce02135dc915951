"""The one-node SLURM of ``scripts/local-slurm.sh``: a real scheduler (Debian's slurm-wlm and munge) that the
project's own script installs, starts and stops by the PIDs it recorded."""

import os
import shutil
import subprocess
import time
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "local-slurm.sh"

pytestmark = pytest.mark.skipif(
    shutil.which("slurmctld") is None or shutil.which("munged") is None or (os.geteuid() != 0 and shutil.which("sudo") is None),
    reason="needs slurm-wlm and munge (scripts/local-slurm.sh install; .ci/run does it) and root or sudo to start them")


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_the_local_cluster_runs_submitted_jobs_and_stops_only_its_own_daemons(tmp_path):
    folder = tmp_path / "slurm"
    env = os.environ | {"WLDM_SLURM_DIR": str(folder)}
    bystander = subprocess.Popen(["sleep", "300"])  # a process the script did not start
    started = subprocess.run([str(SCRIPT), "start"], env=env, capture_output=True, text=True, timeout=600)
    try:
        assert started.returncode == 0, started.stderr
        assert f"SLURM_CONF={folder / 'slurm.conf'}" in started.stdout
        pids = [int(p) for p in (folder / "pids").read_text().split()]
        assert len(pids) == 3 and all(alive(p) for p in pids)  # munged, slurmctld, slurmd
        client = env | {"SLURM_CONF": str(folder / "slurm.conf")}
        jobs = []
        for name in ("a", "b"):
            out = tmp_path / f"{name}.txt"
            done = subprocess.run(["sbatch", "--parsable", "-J", name, "-o", str(tmp_path / f"{name}.log"),
                                   "--wrap", f"echo $SLURM_JOB_ID > {out}"], env=client, capture_output=True,
                                  text=True, timeout=60, check=True)
            jobs.append((int(done.stdout.strip().split(";")[0]), out))
        deadline = time.time() + 120
        while not all(out.exists() and out.read_text().strip() for _, out in jobs):
            assert time.time() < deadline, (folder / "slurmctld.log").read_text()[-2000:]
            time.sleep(0.5)
        assert [int(out.read_text()) for _, out in jobs] == [job for job, _ in jobs]  # ran as those SLURM jobs
        deadline = time.time() + 60
        while sum(f"JobId={job} " in (folder / "jobs.txt").read_text() for job, _ in jobs) < 2:
            assert time.time() < deadline
            time.sleep(0.5)
        record = (folder / "jobs.txt").read_text()
        assert all(f"JobId={job} " in record and "JobState=COMPLETED" in record for job, _ in jobs)
    finally:
        stopped = subprocess.run([str(SCRIPT), "stop"], env=env, capture_output=True, text=True, timeout=120)
    assert stopped.returncode == 0 and "stopped PIDs" in stopped.stdout
    assert not any(alive(p) for p in pids)
    assert alive(bystander.pid)
    bystander.kill()
    bystander.wait()


def test_a_sweep_runs_as_slurm_jobs_through_the_submitit_launcher(tmp_path):
    """``wldm train -m hydra/launcher=submitit_slurm ...`` on the local cluster: each job of the sweep is a SLURM
    job (its id in the run's progress.json, and in the cluster's record of completed jobs)."""
    import json
    import sys

    from wldm.checkpoint import load_checkpoint
    from wldm.data.collect import CollectConfig, collect

    data = collect(CollectConfig(combos=["DOWB", "ODWB"], demos_per_combo=1, workers=1, n_clusters=8),
                   tmp_path / "mw", progress=False)
    folder = tmp_path / "slurm"
    env = os.environ | {"WLDM_SLURM_DIR": str(folder)}
    started = subprocess.run([str(SCRIPT), "start"], env=env, capture_output=True, text=True, timeout=600)
    assert started.returncode == 0, started.stderr
    sweep = tmp_path / "sweep"
    try:
        done = subprocess.run(
            [sys.executable, "-m", "wldm", "train", "-m", "experiment=mw", "method=vbet", "seed=0,1",
             f"dataset={data}", "max_steps=2", "model.hidden=16", "model.layers=1", "model.heads=2",
             "windows.video_frames=16", "log.wandb=false", "log.progress=false", f"hydra.sweep.dir={sweep}",
             "hydra/launcher=submitit_slurm", "hydra.launcher.partition=local", "hydra.launcher.timeout_min=10",
             "hydra.launcher.cpus_per_task=1"],
            env=env | {"SLURM_CONF": str(folder / "slurm.conf")}, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr[-3000:]
        record = (folder / "jobs.txt").read_text()
    finally:
        subprocess.run([str(SCRIPT), "stop"], env=env, capture_output=True, text=True, timeout=120)
    ids = []
    for seed in (0, 1):
        run = sweep / f"seed={seed}"
        assert load_checkpoint(run / "last.pt")["seed"] == seed
        job = json.loads((run / "progress.json").read_text())["scheduler"]
        assert job["slurm_array_task_id"] == str(seed)
        ids.append(job["slurm_job_id"])
        assert f"JobId={job['slurm_job_id']} " in record
    assert len(set(ids)) == 2 and "JobState=COMPLETED" in record
