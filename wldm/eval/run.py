"""``wldm eval``: evaluate a checkpoint on the held-out combinations and write the table."""

from __future__ import annotations

from pathlib import Path

import torch
from omegaconf import DictConfig

from wldm.data import load_dataset
from wldm.eval.evaluate import EvalReport, evaluate


def evaluate_checkpoint(cfg: DictConfig) -> EvalReport:
    from wldm.train import load_checkpoint, parts_from_checkpoint

    if cfg.threads:
        torch.set_num_threads(int(cfg.threads))
    state = load_checkpoint(cfg.checkpoint)
    parts = parts_from_checkpoint(state)
    dataset = load_dataset(cfg.dataset or state["config"]["dataset"])
    if dataset.hash != state["dataset_hash"]:
        print(f"note: evaluating on dataset {dataset.hash[:12]}, the checkpoint trained on {state['dataset_hash'][:12]}")
    combos = cfg.combos if isinstance(cfg.combos, str) else list(cfg.combos)
    report = evaluate(
        parts.policy(sample=bool(cfg.sample)),
        dataset,
        suite=dataset.suite,
        combos=combos,
        videos_per_combo=int(cfg.videos_per_combo),
        runs_per_video=int(cfg.runs_per_video),
        frames=parts.config.frames,
        video_frames=parts.config.video_frames,
        max_episode_steps=int(cfg.max_episode_steps),
        seed=int(cfg.seed),
        parallel=bool(cfg.parallel),
        progress=bool(cfg.progress),
        label=state["method"],
    )
    out = Path(cfg.out_dir) if cfg.out_dir else Path(cfg.checkpoint).parent / "eval"
    report.save(out)
    return report
