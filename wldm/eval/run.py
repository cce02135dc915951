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
    budget = int(cfg.max_episode_steps or dataset.meta["config"]["max_episode_steps"])
    report = evaluate(
        parts.policy(sample=bool(cfg.sample)),
        dataset,
        suite=dataset.suite,
        combos=combos,
        videos_per_combo=int(cfg.videos_per_combo),
        runs_per_video=int(cfg.runs_per_video),
        frames=parts.config.frames,
        video_frames=parts.config.video_frames,
        max_episode_steps=budget,
        seed=int(cfg.seed),
        parallel=bool(cfg.parallel),
        backend=cfg.get("backend") or None,
        workers=int(cfg.get("workers") or 1),
        envs_per_combo=cfg.get("envs_per_combo"),
        progress=bool(cfg.progress),
        label=state["method"],
    )
    out = Path(cfg.out_dir) if cfg.out_dir else Path(cfg.checkpoint).parent / "eval"
    report.save(out)
    if cfg.get("record_videos"):
        from wldm.eval.video import demo_frames, record_rollout, side_by_side

        split = dataset.test
        suite_combos = [split_combo for split_combo in report.combos][: int(cfg.record_videos)]
        for combo in suite_combos:
            index = next(i for i in range(len(split)) if dataset_combo(split, i) == combo)
            policy = parts.policy(sample=bool(cfg.sample))
            ro = record_rollout(policy, split, index, seed=int(cfg.seed), max_episode_steps=budget,
                                size=int(cfg.video_size), video_frames=parts.config.video_frames,
                                frames=parts.config.frames)
            demo = demo_frames(split, index, size=int(cfg.video_size))
            side_by_side(demo, ro["frames"], ro["success_count"], combo, out / "videos" / f"{combo}.{cfg.video_format}")
    if cfg.get("diagnostics"):
        from wldm.eval.diagnostics import hv_diagnostics

        probes = hv_diagnostics(parts, dataset, out)
        print("h_v linear probes (held-out demos): " + ", ".join(
            f"{k} task {v['accuracy']:.2f} (state alone {v['state_only_accuracy']:.2f}, majority {v['majority']:.2f})"
            for k, v in probes.items()))
    return report


def dataset_combo(split, index: int) -> str:
    from wldm.envs.tasks import get_suite

    return get_suite(split.suite_name).format(split.episodes["tasks"][index].tolist())
