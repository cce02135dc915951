"""A table's imitation floor: ``wldm floor`` (state-only BC told the order) trained once per seed on the
table's dataset and run on its training combinations, so a table says how far its video policies are
from what the data allows. Off unless the reproduce config's ``floor.enabled`` is true."""

from __future__ import annotations

import json
from dataclasses import asdict, fields
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from wldm.floor import FLOOR_FILE, FloorConfig, run_floor
from wldm.reproduce.report import spread


def floor_config(cfg: DictConfig) -> FloorConfig | None:
    """The table's floor settings (``floor.settings``: :class:`FloorConfig` fields but ``seed``), or None when
    ``floor.enabled`` is false; a bad setting is refused before anything runs."""
    spec = cfg.get("floor") or {}
    enabled = spec.get("enabled", False)
    if not isinstance(enabled, bool):
        raise ValueError(f"floor.enabled must be true or false, got {enabled!r}")
    if not enabled:
        return None
    settings = OmegaConf.to_container(spec.settings, resolve=True) if spec.get("settings") else {}
    known = {f.name for f in fields(FloorConfig)} - {"seed"}
    unknown = sorted(set(settings) - known)
    if unknown:
        raise ValueError(f"floor.settings: unknown {unknown}; expected some of {sorted(known)} "
                         "(the seeds are the table's)")
    return FloorConfig(**settings)


def floor_results(floor: FloorConfig, data_dir: Path, dataset_hash: str, runs: Path, seeds: tuple[int, ...],
                  reuse: bool = True) -> dict:
    """Train and run the floor once per seed (in ``runs/floor_seed<S>/``); a seed whose ``floor.json`` has the same
    settings and dataset is read back when ``reuse``. Returns the table JSON's ``floor`` entry: per seed the
    ordered and set Avg over the training combinations and the share of episodes with the first / every task done."""
    records, dirs = [], []
    for seed in seeds:
        cfg = FloorConfig(**{**asdict(floor), "seed": seed})
        out = runs / f"floor_seed{seed}"
        saved = out / FLOOR_FILE
        record = json.loads(saved.read_text()) if reuse and saved.exists() else None
        # a floor.json written before a setting existed was trained at that setting's default
        saved_config = None if record is None else {**asdict(FloorConfig()), **record.get("config", {})}
        if saved_config != asdict(cfg) or record.get("dataset_hash") != dataset_hash:
            print(f"floor, seed {seed}: training on {data_dir} ({cfg.steps} steps of {cfg.batch_size})")
            record = run_floor(data_dir, out, cfg, progress=False)
        records.append(record)
        dirs.append(out.name)
    settings = {k: v for k, v in asdict(floor).items() if k != "seed"}
    return {"seeds": list(seeds), "settings": settings, "runs": dirs,
            "train_ordered": [r["summary"]["ordered_mean"] for r in records],
            "train_set": [r["summary"]["set_mean"] for r in records],
            "first_task": [r["first_task_rate"] for r in records],
            "all_tasks": [r["all_tasks_rate"] for r in records]}


def floor_lines(entry: dict) -> list[str]:
    """The floor's line of a table: its ordered Avg on the training combinations, over seeds and per seed."""
    ordered = entry["train_ordered"]
    s = entry["settings"]
    schedule = s.get("lr_schedule", FloorConfig.lr_schedule)
    line = (f"Floor (`wldm floor`: state-only BC told the order, MLP {s['layers']} x {s['hidden']}, "
            f"{s['steps']} steps of {s['batch_size']} at lr {s['lr']:g} ({schedule}); training combinations, "
            f"{s['videos_per_combo'] * s['runs_per_video']} episodes each): ordered "
            f"{spread(ordered)} over seeds "
            f"({' / '.join(f'{v:.2f}' for v in ordered)}), first task "
            f"{' / '.join(f'{v:.2f}' for v in entry['first_task'])}.")
    return [line]
