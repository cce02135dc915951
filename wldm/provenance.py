"""Where a result came from: the code (package version, git commit), the machine and the date, stamped
on every evaluation's ``results.json`` and every table's results JSON."""

from __future__ import annotations

import subprocess
import time
from pathlib import Path


def git_commit() -> str:
    """The commit of the package's source tree (``+dirty`` with uncommitted changes), or ``"unknown"``."""
    root = Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=True)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True, check=True)
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


def code_stamp() -> dict[str, str]:
    """``{"version", "commit", "machine", "date"}`` of this process: what made a result, where and when."""
    import wldm
    from wldm.machine import machine

    return {"version": wldm.__version__, "commit": git_commit(), "machine": machine(),
            "date": time.strftime("%Y-%m-%dT%H:%M:%S%z")}


def evaluation_provenance(*, checkpoint: str | Path, checkpoint_sha256: str, dataset: str | Path,
                          dataset_hash: str, trained_dataset_hash: str, train_config: dict, seed: int,
                          protocol: dict) -> dict:
    """The record an evaluation carries in its ``results.json``: what was evaluated (the checkpoint by
    its SHA-256, the config it trained with), on what (the dataset by its hash, and the hash the
    checkpoint trained on), how (the episode ``seed`` and the ``protocol``), by which code, where."""
    return {"checkpoint": str(checkpoint), "checkpoint_sha256": checkpoint_sha256, "dataset": str(dataset),
            "dataset_hash": dataset_hash, "trained_dataset_hash": trained_dataset_hash, "seed": int(seed),
            "protocol": dict(protocol), "train_config": train_config, **code_stamp()}
