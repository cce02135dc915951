"""Output directories that belong to one run: refused while they hold another run's artefacts, locked
while a process works in them, and cleared only of what wldm wrote."""

from __future__ import annotations

import fcntl
import os
import shutil
from contextlib import contextmanager
from pathlib import Path
from typing import Iterable, Iterator

LOCK_FILE = ".wldm.lock"  # inside a locked directory: holds the PID of the process that works there


class OutputExistsError(FileExistsError):
    """An output directory already holds the artefacts of a run, and neither resume nor overwrite was asked."""


class OutputLockedError(RuntimeError):
    """Another process works in the output directory."""


def existing_artefacts(path: Path, artefacts: Iterable[str]) -> list[str]:
    """The names of ``artefacts`` (files or folders directly under ``path``) that exist."""
    return [a for a in artefacts if (Path(path) / a).exists()]


def check_output(path: str | Path, artefacts: Iterable[str], *, resume: bool = False, overwrite: bool = False,
                 what: str = "a run", resumable: bool = True) -> list[str]:
    """Refuse ``path`` if it holds any of ``artefacts`` (by name) and neither ``resume`` nor ``overwrite``
    is set; returns those it holds. Touches nothing on disk. ``what``: the output, for the message
    ("a training run"); ``resumable``: whether ``resume=true`` would continue it."""
    if resume and overwrite:
        raise ValueError("resume=true and overwrite=true contradict each other: choose one")
    found = existing_artefacts(Path(path), artefacts)
    if found and not (resume or overwrite):
        options = "pass resume=true to continue it, overwrite=true" if resumable else "pass overwrite=true"
        raise OutputExistsError(f"{path} already holds {what} ({', '.join(found)}); {options} to start afresh "
                                f"(its files are removed), or choose another output directory")
    return found


def remove_artefacts(path: str | Path, artefacts: Iterable[str]) -> None:
    """Remove ``artefacts`` (wldm's own files and folders) from ``path``, and nothing else."""
    for name in existing_artefacts(Path(path), artefacts):
        target = Path(path) / name
        if target.is_dir() and not target.is_symlink():
            shutil.rmtree(target)
        else:
            target.unlink()


@contextmanager
def locked(path: str | Path, lock_file: str | Path | None = None) -> Iterator[Path]:
    """Hold an exclusive lock on the directory ``path`` (created if missing) for the block.

    A second process that asks for the same lock gets :class:`OutputLockedError` naming the first one's
    PID. The lock is ``fcntl``'s, so it goes with the process: a killed run leaves no stale lock.
    ``lock_file``: where the lock lives (default ``path/.wldm.lock``), e.g. beside a directory that is
    replaced as a whole."""
    path = Path(path)
    lock = Path(lock_file) if lock_file is not None else path / LOCK_FILE
    lock.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
            raise OutputLockedError(f"{path} is in use by another wldm process (PID {holder}); wait for it to "
                                    f"finish or choose another output directory") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield path
    finally:
        os.close(fd)  # releases the lock
