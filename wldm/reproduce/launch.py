"""A table's (row, seed) pairs as jobs of a cluster scheduler, through submitit: ``wldm reproduce TABLE
--launcher slurm`` (or ``local``: submitit's local processes).

Each pair still to run is one job, :func:`wldm.reproduce.rows.run_row` as the local pool runs it. The
submitting command waits for them and builds the table from what they return, or with ``--no-wait``
records them in ``<table dir>/jobs.json`` and returns. Run again, the same command skips the pairs that
are done (read back from their run directories), waits on the jobs still queued or running, names each
failed job with its log and submits it again. A job that SLURM preempts or times out is requeued by
submitit with the same arguments (:class:`RowJob`), and its row resumes from its last checkpoint
(``checkpoint_every``), as a rerun of the command would.
"""

from __future__ import annotations

import contextlib
import json
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from omegaconf import DictConfig
from submitit.helpers import Checkpointable

from wldm.atomic import write_json_atomic
from wldm.reproduce.status import read_progress

JOBS_FILE = "jobs.json"
KINDS = ("slurm", "local")


@dataclass(frozen=True)
class Launcher:
    """Where a table's jobs run (``cfg.launcher``): ``kind`` (``slurm`` | ``local``), and per job its
    SLURM ``partition``, ``timeout_min``, ``cpus_per_task``, ``gpus_per_node`` and ``mem_gb``;
    ``wait``: whether the command waits for the jobs and builds the table."""

    kind: str
    partition: str | None = None
    timeout_min: int = 60
    cpus_per_task: int = 1
    gpus_per_node: int = 0
    mem_gb: float | None = None
    wait: bool = True

    @classmethod
    def from_config(cls, cfg: DictConfig) -> Launcher | None:
        settings = dict(cfg.get("launcher") or {})
        if not settings.get("kind"):
            return None
        if settings["kind"] not in KINDS:
            raise ValueError(f"launcher.kind must be one of {KINDS} (or null: this machine's pool), got "
                             f"{settings['kind']!r}")
        launcher = cls(**settings)
        if launcher.timeout_min < 1 or launcher.cpus_per_task < 1 or launcher.gpus_per_node < 0:
            raise ValueError(f"launcher: timeout_min and cpus_per_task must be >= 1, gpus_per_node >= 0; got "
                             f"{settings}")
        return launcher


class RowJob(Checkpointable):
    """One (row, seed) as a submitit job. As a ``Checkpointable``, submitit requeues the same call when SLURM
    preempts the job or its time runs out, and the row resumes from its last checkpoint."""

    def __call__(self, row, *entry):
        return row(*entry)


def executor(launcher: Launcher, folder: Path):
    """The submitit executor of ``launcher``, its logs and pickles under ``folder``."""
    import submitit

    ex = submitit.AutoExecutor(folder=folder, cluster=launcher.kind)
    params = {"timeout_min": launcher.timeout_min, "cpus_per_task": launcher.cpus_per_task,
              "gpus_per_node": launcher.gpus_per_node, "name": "wldm-row"}
    if launcher.mem_gb is not None:
        params["mem_gb"] = launcher.mem_gb
    if launcher.kind == "slurm" and launcher.partition:
        params["slurm_partition"] = launcher.partition
    ex.update_parameters(**params)
    return ex


def _job(launcher: Launcher, folder: Path, job_id: str):
    import submitit

    cls = submitit.SlurmJob if launcher.kind == "slurm" else submitit.LocalJob
    return cls(folder=folder, job_id=job_id)


def _scheduler_state(launcher: Launcher, job) -> str | None:
    """What the scheduler says of a job: SLURM's state while ``squeue`` lists it (``None`` after, or without
    ``squeue``), or the state of submitit's local job."""
    if launcher.kind == "slurm":
        if shutil.which("squeue") is None:
            return None
        out = subprocess.run(["squeue", "-h", "-j", str(job.job_id), "-o", "%T"], capture_output=True, text=True)
        return (out.stdout.strip() or None) if out.returncode == 0 else None
    return job.state


def _queued(launcher: Launcher, job) -> bool:
    """Whether a recorded job is still queued or running (its result not written yet)."""
    if job.paths.result_pickle.exists():
        return False
    state = _scheduler_state(launcher, job)
    return state is not None if launcher.kind == "slurm" else state in ("RUNNING", "PENDING")


def _failure(job) -> str | None:
    """The error of a finished job, with its log; ``None`` if it succeeded."""
    try:
        job.result()
    except Exception as e:
        return f"{type(e).__name__}: {str(e).strip().splitlines()[-1] if str(e).strip() else ''} (log: {job.paths.stderr})"
    return None


def launched_rows(row, entries: list, runs: Path, table_dir: Path, launcher: Launcher) -> list | None:
    """Every entry's :func:`run_row` result, in order, its pairs run as jobs of ``launcher`` (those whose
    run directory is done are read back here); ``None`` where ``launcher.wait`` is off and jobs remain."""
    from wldm.reproduce.rows import run_name

    folder = table_dir / "jobs"
    record_path = table_dir / JOBS_FILE
    record = json.loads(record_path.read_text()) if record_path.exists() else {}
    ex = executor(launcher, folder)
    jobs: dict[str, object] = {}
    to_submit = []
    for entry in entries:
        label = entry[0]
        if read_progress(runs / run_name(label)).get("phase") == "done":
            continue  # read back below, in this process
        previous = record.get(label)
        if previous:
            job = _job(launcher, folder, previous["job_id"])
            if _queued(launcher, job):
                jobs[label] = job
                continue
            failure = _failure(job) if job.paths.result_pickle.exists() else "it left no result"
            if failure is None:
                jobs[label] = job
                continue
            print(f"row {label!r}: job {job.job_id} failed ({failure}); submitting it again", file=sys.stderr)
        to_submit.append(entry)
    with ex.batch() if launcher.kind == "slurm" and len(to_submit) > 1 else contextlib.nullcontext():
        submitted = [(entry[0], ex.submit(RowJob(), row, *entry)) for entry in to_submit]
    for label, job in submitted:
        jobs[label] = job
        record[label] = {"job_id": str(job.job_id), "kind": launcher.kind}
    write_json_atomic(record_path, record)
    if jobs:
        print(f"{len(jobs)} job(s) of {launcher.kind}: " + ", ".join(f"{label} {job.job_id}" for label, job in jobs.items())
              + f"; logs under {folder}", flush=True)
    if jobs and not launcher.wait:
        print("not waiting (--no-wait): `wldm reproduce ... --status` shows the rows; run the same command again "
              "to build the table once they are done", flush=True)
        return None
    done, failed = {}, {}
    for label, job in jobs.items():  # waits for each
        try:
            done[label] = job.result()
        except Exception as e:
            failed[label] = f"{type(e).__name__} (log: {job.paths.stderr})"
    if failed:
        raise RuntimeError("jobs failed: " + "; ".join(f"row {label!r}: {f}" for label, f in failed.items())
                           + "; run the same command again to submit them again")
    return [done[entry[0]] if entry[0] in done else row(*entry) for entry in entries]



def job_state(launcher: Launcher, job) -> str:
    """A recorded job's state: ``done``, ``failed (error, log)``, the scheduler's (``PENDING``, ``RUNNING``...),
    or ``gone`` (no result, and the scheduler does not list it)."""
    if job.paths.result_pickle.exists():
        failure = _failure(job)
        return "done" if failure is None else f"failed ({failure})"
    return _scheduler_state(launcher, job) or "gone"


def jobs_status(table_dir: Path) -> list[str]:
    """One line per job that ``--launcher`` recorded for the table (``jobs.json``): its row, id and state."""
    record_path = table_dir / JOBS_FILE
    if not record_path.exists():
        return []
    lines = []
    for label, entry in json.loads(record_path.read_text()).items():
        launcher = Launcher(kind=entry["kind"])
        state = job_state(launcher, _job(launcher, table_dir / "jobs", entry["job_id"]))
        lines.append(f"  {label}: {entry['kind']} job {entry['job_id']}, {state}")
    return [f"jobs ({record_path}):", *lines]
