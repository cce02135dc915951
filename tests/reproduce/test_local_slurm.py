"""The one-node SLURM of ``scripts/local-slurm.sh``: a real scheduler (Debian's slurm-wlm and munge) that the
project's own script installs, starts and stops by the PIDs it recorded."""

import os
import shutil
import subprocess
import time
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "local-slurm.sh"

pytestmark = pytest.mark.skipif(
    shutil.which("slurmctld") is None or shutil.which("munged") is None or (os.geteuid() != 0 and shutil.which("sudo") is None),
    reason="needs slurm-wlm and munge (scripts/local-slurm.sh install; .ci/run does it) and root or sudo to start them")


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def wait_for_completed_jobs(folder: Path, job_ids: list, timeout: float = 60) -> None:
    """Wait until the cluster's record of completed jobs has a COMPLETED line for every id in ``job_ids``.

    slurmctld writes that record (jobcomp/filetxt) after the job has left the queue, so a client that has seen its
    job finish can still read the file before the line is there."""
    record_file = folder / "jobs.txt"
    deadline = time.time() + timeout
    while True:
        lines = record_file.read_text().splitlines() if record_file.exists() else []
        if all(any(f"JobId={job} " in line and "JobState=COMPLETED" in line for line in lines) for job in job_ids):
            return
        assert time.time() < deadline, f"no COMPLETED record for every job of {list(job_ids)} in {record_file}"
        time.sleep(0.5)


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
        wait_for_completed_jobs(folder, [job for job, _ in jobs])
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
        ids = []
        for seed in (0, 1):
            run = sweep / f"seed={seed}"
            assert load_checkpoint(run / "last.pt")["seed"] == seed
            job = json.loads((run / "progress.json").read_text())["scheduler"]
            assert job["slurm_array_task_id"] == str(seed)
            ids.append(job["slurm_job_id"])
        assert len(set(ids)) == 2
        wait_for_completed_jobs(folder, ids)
    finally:
        subprocess.run([str(SCRIPT), "stop"], env=env, capture_output=True, text=True, timeout=120)


@pytest.fixture
def cluster(tmp_path, monkeypatch):
    """The one-node SLURM of scripts/local-slurm.sh, for this test only (stopped by the PIDs it recorded)."""
    folder = tmp_path / "slurm"
    env = os.environ | {"WLDM_SLURM_DIR": str(folder)}
    started = subprocess.run([str(SCRIPT), "start"], env=env, capture_output=True, text=True, timeout=600)
    try:
        assert started.returncode == 0, started.stderr
        monkeypatch.setenv("SLURM_CONF", str(folder / "slurm.conf"))
        yield folder
    finally:  # (a start that failed half-way may have left a daemon)
        subprocess.run([str(SCRIPT), "stop"], env=env, capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def tiny_mw(tmp_path_factory):
    from wldm.data.collect import CollectConfig, collect

    return collect(CollectConfig(combos=["DOWB", "ODWB"], demos_per_combo=1, workers=1, n_clusters=8),
                   tmp_path_factory.mktemp("slurm-data") / "mw", progress=False)


def table_config(data, out_dir, table: str, rows: str, *extra, steps: int = 2):
    from omegaconf import OmegaConf

    from wldm.config import load_config

    cfg = load_config("reproduce", [f"dataset={data}", f"out_dir={out_dir}", "eval.max_episode_steps=20",
                                    "eval.combos=[ODWB]", "seeds=[0]", f"+tables.{table}={rows}", *extra])
    OmegaConf.set_struct(cfg, False)
    cfg.quick.train = [f"max_steps={steps}", "epochs=200", "model.hidden=16", "model.layers=1", "model.heads=2",
                       "windows.video_frames=16", "windows.future_max=24", "windows.skill_max=4",
                       "log.wandb=false", "log.progress=false"]
    cfg.quick.eval = {"videos_per_combo": 1, "runs_per_video": 1}
    return cfg


def test_torchrun_as_a_slurm_job_step_trains_data_parallel(cluster, tiny_mw, tmp_path):
    """``srun ... torchrun --standalone --nproc_per_node 2``, the SLURM form of docs/training.md's command: both
    ranks run inside one SLURM job, and their first gradient is the single process's."""
    import re
    import sys

    import torch

    from tiny_runs import ddp_overrides

    root = SCRIPT.parents[1]
    args = ddp_overrides(tiny_mw, tmp_path, "wldm")
    env = os.environ | {"PYTHONPATH": str(root), "OMP_NUM_THREADS": "1"}
    script = str(root / "tests" / "ddp_gradients.py")
    subprocess.run([sys.executable, script, str(tmp_path / "one.pt"), *args], env=env, check=True, timeout=300,
                   capture_output=True)
    step = subprocess.run(["srun", "-p", "local", "-N", "1", "-n", "1", "-c", "2", "-t", "5", sys.executable, "-m",
                           "torch.distributed.run", "--standalone", "--nproc_per_node", "2", script,
                           str(tmp_path / "two.pt"), *args], env=env, capture_output=True, text=True, timeout=300)
    assert step.returncode == 0, step.stdout[-2000:] + step.stderr[-2000:]
    ranks = re.findall(r"rank (\d) of world 2 \(SLURM job (\d+)\)", step.stdout)
    assert sorted(r for r, _ in ranks) == ["0", "1"] and len({job for _, job in ranks}) == 1, step.stdout
    one, two = torch.load(tmp_path / "one.pt"), torch.load(tmp_path / "two.pt")
    assert one.keys() == two.keys() and len(one) > 10
    for name, grad in one.items():
        assert float((two[name] - grad).abs().max() / grad.abs().max().clamp_min(1e-12)) < 1e-5, name


SLURM_JOBS = ["launcher.kind=slurm", "launcher.partition=local", "launcher.timeout_min=5"]


def test_a_tables_rows_run_as_slurm_jobs_and_give_the_local_table(cluster, tiny_mw, tmp_path):
    """`wldm reproduce ... --launcher slurm`: each (row, seed) one SLURM job (its id in jobs.json, in the run's
    progress.json and in the cluster's record), and the same weights and table as the rows run here."""
    import json

    import torch

    from wldm.reproduce import reproduce

    on_slurm = reproduce("pair", table_config(tiny_mw, tmp_path / "slurm-out", "pair", "[wldm,vbet]", *SLURM_JOBS),
                         quick=True, threads=1)
    here = reproduce("pair", table_config(tiny_mw, tmp_path / "here", "pair", "[wldm,vbet]"), quick=True, threads=1)
    jobs = json.loads((on_slurm.parent / "jobs.json").read_text())
    slurm_ids = []
    for row in ("wldm", "vbet"):
        progress = json.loads((tmp_path / "slurm-out" / "runs" / "mw-quick" / row / "progress.json").read_text())
        job = progress["scheduler"]
        assert jobs[row]["job_id"] == f"{job['slurm_array_job_id']}_{job['slurm_array_task_id']}"
        slurm_ids.append(job["slurm_job_id"])
        a, b = (torch.load(root / "runs" / "mw-quick" / row / "last.pt", weights_only=True)["model"]
                for root in (tmp_path / "slurm-out", tmp_path / "here"))
        assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    wait_for_completed_jobs(cluster, slurm_ids)
    rows = [json.loads((t.parent / "results.json").read_text())["rows"] for t in (on_slurm, here)]
    assert {k: v["by_bins"] for k, v in rows[0].items()} == {k: v["by_bins"] for k, v in rows[1].items()}


def test_a_row_job_that_times_out_is_requeued_and_resumes_from_its_checkpoint(cluster, tiny_mw, tmp_path):
    """SLURM signals a job whose time runs out; submitit requeues the row (RowJob, a Checkpointable), which resumes
    from its last checkpoint. The first command returns at once (--no-wait); the same command, run again,
    waits for the requeued job and builds the table."""
    import json
    import re
    import time

    import submitit

    from wldm.reproduce import reproduce

    out = tmp_path / "out"
    args = ("one", "[vbet]", *SLURM_JOBS, "checkpoint_every=20")
    assert reproduce("one", table_config(tiny_mw, out, *args, "launcher.wait=false", steps=1500), quick=True,
                     threads=1) is None
    job_id = json.loads((out / "one-mw-quick" / "jobs.json").read_text())["vbet"]["job_id"]
    job = submitit.SlurmJob(folder=out / "one-mw-quick" / "jobs", job_id=job_id)
    from wldm.reproduce.status import table_status

    status = table_status("one", table_config(tiny_mw, out, *args, steps=1500), quick=True)  # (runs nothing)
    assert re.search(rf"  vbet: slurm job {job_id}, (PENDING|CONFIGURING|RUNNING)", status), status
    progress = out / "runs" / "mw-quick" / "vbet" / "progress.json"
    deadline = time.time() + 120
    while not (progress.exists() and json.loads(progress.read_text()).get("step", 0) >= 60):
        assert time.time() < deadline, "the row's job did not start training"
        time.sleep(0.5)
    before = json.loads(progress.read_text())["step"]
    job._interrupt(timeout=True)  # what SLURM sends as a job's time runs out (USR2)
    deadline = time.time() + 60
    while "Requeued job" not in job.paths.stdout.read_text():
        assert time.time() < deadline, job.paths.stderr.read_text()[-2000:]
        time.sleep(0.5)
    # SLURM holds a requeued job for about two minutes: let it start as soon as it is queued again
    deadline = time.time() + 60
    while time.time() < deadline:
        state = subprocess.run(["squeue", "-h", "-j", job_id, "-o", "%T"], capture_output=True, text=True,
                               timeout=30).stdout.strip()
        if state == "PENDING":
            subprocess.run(["scontrol", "update", f"JobId={job_id}", "StartTime=now"], capture_output=True, timeout=30)
        elif json.loads(progress.read_text()).get("started_at_step", 0) > 0:
            break  # the requeued job trains again
        time.sleep(0.5)
    table = reproduce("one", table_config(tiny_mw, out, *args, steps=1500), quick=True, threads=1)
    state = json.loads(progress.read_text())
    assert state["phase"] == "done" and state["step"] == 1500
    # resumed at its last checkpoint (every 20 steps, and at each epoch's end), not from the start
    assert 60 <= state["started_at_step"] <= before + 20
    assert json.loads((table.parent / "results.json").read_text())["rows"]["vbet"]["seeds"] == [0]
    assert f"  vbet: slurm job {job_id}, done" in table_status("one", table_config(tiny_mw, out, *args, steps=1500),
                                                                 quick=True)
