"""Where a table's rows stand: each run's phase in ``progress.json``, status lines, and the wall time of every command that worked on the table."""

from __future__ import annotations

import json
import time
from pathlib import Path

from omegaconf import DictConfig

from wldm.atomic import write_json_atomic
from wldm.reproduce.specs import run_name, seed_label, table_dirs, table_entries, table_seeds


def read_progress(run_dir: Path, since: float | None = None) -> dict:
    """A run's ``progress.json`` (see :func:`wldm.train.train`), or ``{}`` if it is missing or older than ``since``."""
    from wldm.train import PROGRESS_FILE

    path = run_dir / PROGRESS_FILE
    if not path.exists() or (since is not None and path.stat().st_mtime < since):
        return {}
    return json.loads(path.read_text())


def set_phase(run_dir: Path, phase: str) -> None:
    """Record a table row's phase in its ``progress.json`` (keeping the training's step counts)."""
    from wldm.train import PROGRESS_FILE

    state = read_progress(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    write_json_atomic(run_dir / PROGRESS_FILE, state | {"phase": phase})


def duration_text(seconds: float) -> str:
    """``"42 s"``, ``"44 min"`` or ``"9.6 h"``."""
    if seconds < 90:
        return f"{seconds:.0f} s"
    return f"{seconds / 60:.0f} min" if seconds < 5400 else f"{seconds / 3600:.1f} h"


def status_line(labels: list[str], runs: Path, since: float | None, ages: bool = False,
                stored: dict[str, str] | None = None) -> str:
    """``[hh:mm:ss] wldm: step 5940/23000 (6.5/s, 44 min left) | vbet: evaluating | ...``: each row's phase,
    from the ``progress.json`` of its run directory (``queued`` if it has none, or one older than ``since``);
    the time left is the row's training at its last rate. ``ages``: also how long ago each was written.
    ``stored``: rows read back from stored evaluations instead (label -> file), ``read from <file>``."""
    from wldm.train import PROGRESS_FILE

    parts = []
    for label in labels:
        if stored and label in stored:
            parts.append(f"{label}: read from {stored[label]}")
            continue
        state = read_progress(runs / run_name(label), since)
        phase = state.get("phase", "queued")
        if phase == "train":
            rate = float(state["steps_per_s"])
            left = f", {duration_text((state['steps'] - state['step']) / rate)} left" if rate > 0 else ""
            threads = f", {state['threads']} threads" if state.get("threads", 1) > 1 else ""
            phase = f"step {state['step']}/{state['steps']} ({rate:.1f}/s{threads}{left})"
        if ages and state:
            age = time.time() - (runs / run_name(label) / PROGRESS_FILE).stat().st_mtime
            phase += f" [{duration_text(max(age, 0.0))} ago]"
        parts.append(f"{label}: {phase}")
    return time.strftime("[%H:%M:%S] ") + " | ".join(parts)


COMMANDS_FILE = "commands.json"  # in a table's directory: the wall time of every command that worked on it


def read_commands(table_dir: Path) -> list[dict]:
    """The commands recorded in a table's ``commands.json`` (``[]`` if it has none)."""
    path = table_dir / COMMANDS_FILE
    return json.loads(path.read_text())["commands"] if path.exists() else []


class CommandClock:
    """The wall time of every ``reproduce`` command that worked on one table, in its ``commands.json``.

    Each command appends its entry (``started``, ``seconds``, ``finished``) and rewrites it
    as it goes (:meth:`tick`, atomic), so a table resumed over several commands adds up
    its wall time, and a killed command keeps all but its last few minutes. A command
    after one that finished the table starts the list anew (a new reproduction).
    """

    def __init__(self, table_dir: Path) -> None:
        self.path = table_dir / COMMANDS_FILE
        self.t0 = time.perf_counter()
        past = read_commands(table_dir)
        if past and past[-1]["finished"]:
            past = []
        self.commands = past + [{"started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "seconds": 0.0,
                                 "finished": False}]
        self.tick()

    @property
    def seconds(self) -> float:
        """This command's wall time so far."""
        return time.perf_counter() - self.t0

    @property
    def total(self) -> float:
        """The wall time of all recorded commands, this one included."""
        return sum(c["seconds"] for c in self.commands[:-1]) + self.seconds

    def tick(self, finished: bool = False) -> None:
        self.commands[-1].update(seconds=round(self.seconds, 1), finished=finished)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        write_json_atomic(self.path, {"commands": self.commands})


def table_status(table: str, cfg: DictConfig, quick: bool = False, stored: dict[str, str] | None = None) -> str:
    """Where ``table``'s rows stand, read from their runs' ``progress.json`` and the table's
    ``commands.json``; runs nothing (``wldm reproduce TABLE --status``). ``stored``: the rows that
    ``stored_evals`` holds (:func:`wldm.reproduce.table.stored_seeds`), which the table reads back."""
    out, runs, _ = table_dirs(table, cfg, quick)
    labels = [seed_label(label, s) for label, *_ in table_entries(cfg.tables[table]) for s in table_seeds(cfg)]
    lines = [status_line(labels, runs, since=None, ages=True, stored=stored)]
    if (out / "table.md").exists():
        lines.append(f"table: {out / 'table.md'}")
    from wldm.reproduce.launch import jobs_status

    lines += jobs_status(out)  # a table whose rows were submitted with --launcher
    commands = read_commands(out)
    if commands:
        state = "finished" if commands[-1]["finished"] else "not finished"
        lines.append(f"{len(commands)} command(s) on it, {duration_text(sum(c['seconds'] for c in commands))} of "
                     f"wall time, {state}; the last started {commands[-1]['started']}")
    return "\n".join(lines)
