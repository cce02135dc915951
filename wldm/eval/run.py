"""``wldm eval``: evaluate a checkpoint on the held-out combinations and write the table."""

from __future__ import annotations

from pathlib import Path

import torch
from omegaconf import DictConfig

from wldm.atomic import write_json_atomic
from wldm.config import import_modules
from wldm.data import load_dataset
from wldm.data.storage import file_sha256
from wldm.eval.evaluate import EvalReport, evaluate
from wldm.provenance import evaluation_provenance
from wldm.rundir import check_output, locked

EVAL_ARTEFACTS = ("results.json", "episodes.csv", "table.md")  # what an evaluation writes in its out_dir


def evaluate_checkpoint(cfg: DictConfig) -> EvalReport:
    from wldm.checkpoint import load_checkpoint, parts_from_checkpoint

    out = Path(cfg.out_dir) if cfg.out_dir else Path(cfg.checkpoint).parent / "eval"
    check_output(out, EVAL_ARTEFACTS, overwrite=bool(cfg.get("overwrite", False)), what="an evaluation",
                 resumable=False)
    state = load_checkpoint(cfg.checkpoint)
    import_modules(cfg.get("imports"))
    if cfg.threads:
        torch.set_num_threads(int(cfg.threads))
    parts = parts_from_checkpoint(state, cfg.get("imports"), bool(cfg.get("trust_imports", False)))
    dataset = checkpoint_dataset(cfg, state)
    combos = cfg.combos if isinstance(cfg.combos, str) else list(cfg.combos)
    budget = int(cfg.max_episode_steps or dataset.meta["config"]["max_episode_steps"])
    policy = parts.policy(sample=bool(cfg.sample), seed=int(cfg.seed), history=cfg.get("history"))
    with locked(out):  # one evaluation at a time writes here
        check_output(out, EVAL_ARTEFACTS, overwrite=bool(cfg.get("overwrite", False)), what="an evaluation",
                     resumable=False)
        history = policy.window  # observations it keeps (null: the training window)
        # the keys a table row's evaluation records, so that `stored_evals` reads this one back for that row; a
        # history shorter than the training window is a protocol no row runs, and is recorded only then
        protocol = {"suite": dataset.suite, "videos_per_combo": int(cfg.videos_per_combo),
                    "runs_per_video": int(cfg.runs_per_video), "max_episode_steps": budget,
                    "frames": parts.config.frames, "video_frames": parts.config.video_frames, "seed": int(cfg.seed),
                    "label": state["method"], "workers": int(cfg.get("workers") or 1),
                    "envs_per_combo": cfg.get("envs_per_combo"), "bins": "sampled" if cfg.sample else "argmax"}
        if history != parts.config.window:
            protocol["history"] = history
        report = evaluate(
            policy, dataset, suite=dataset.suite, combos=combos, videos_per_combo=int(cfg.videos_per_combo),
            runs_per_video=int(cfg.runs_per_video), frames=parts.config.frames, video_frames=parts.config.video_frames,
            max_episode_steps=budget, seed=int(cfg.seed), parallel=bool(cfg.parallel), backend=cfg.get("backend") or None,
            workers=int(cfg.get("workers") or 1), envs_per_combo=cfg.get("envs_per_combo"), progress=bool(cfg.progress),
            label=state["method"],
        )
        report.provenance = evaluation_provenance(
            checkpoint=cfg.checkpoint, checkpoint_sha256=file_sha256(Path(cfg.checkpoint)), dataset=dataset.path,
            dataset_hash=dataset.hash, trained_dataset_hash=state["dataset_hash"], train_config=state["config"],
            seed=int(cfg.seed), protocol=protocol | {"combos": report.combos})
        report.save(out)
        if cfg.get("record_videos"):
            record_videos(cfg, parts, dataset, report.combos[: int(cfg.record_videos)], history, budget, out)
        probes = run_diagnostics(parts, dataset, out) if cfg.get("diagnostics") else None
        log_results(cfg, report, probes, out, exp_name=f"{state['method']}-seed{state['seed']}-eval")
    return report


def checkpoint_dataset(cfg: DictConfig, state: dict):
    """The dataset ``cfg`` evaluates ``state`` on: its own (with the held-out set it trained against, unless
    ``cfg.split`` names another), or ``cfg.dataset``, refused unless it is the same data or
    ``allow_other_dataset`` lets other demonstrations of the same suite in."""
    # the held-out set the checkpoint was trained against, unless the eval names another
    split = cfg.get("split") or state["config"].get("split")
    dataset = load_dataset(cfg.dataset or state["config"]["dataset"], split=split)
    if dataset.hash != state["dataset_hash"]:
        trained = state["config"]["dataset"]
        if not cfg.get("allow_other_dataset", False):
            raise ValueError(
                f"checkpoint {cfg.checkpoint} trained on {trained} (suite {state['config']['env']['suite']!r}, hash "
                f"{state['dataset_hash'][:12]}), not on {dataset.path} (suite {dataset.suite!r}, hash {dataset.hash[:12]}); "
                f"evaluate on its own dataset, or pass allow_other_dataset=true (same suite, other demonstrations)")
        if dataset.suite != state["config"]["env"]["suite"]:
            raise ValueError(f"checkpoint {cfg.checkpoint} is a {state['config']['env']['suite']!r} policy; "
                             f"{dataset.path} holds {dataset.suite!r} demonstrations")
        print(f"note: evaluating on dataset {dataset.hash[:12]}, the checkpoint trained on {state['dataset_hash'][:12]}")
    return dataset


def record_videos(cfg: DictConfig, parts, dataset, combos: list[str], history, budget: int, out: Path) -> None:
    """One rollout per combination of ``combos`` beside its first demonstration, ``out/videos/<combo>.<format>``."""
    from wldm.eval.video import demo_frames, record_rollout, side_by_side

    for combo in combos:
        split, index = first_demo(dataset, combo)
        policy = parts.policy(sample=bool(cfg.sample), seed=int(cfg.seed), history=history)
        ro = record_rollout(policy, split, index, seed=int(cfg.seed), max_episode_steps=budget,
                            size=int(cfg.video_size), video_frames=parts.config.video_frames,
                            frames=parts.config.frames)
        demo = demo_frames(split, index, size=int(cfg.video_size))
        side_by_side(demo, ro["frames"], ro["success_count"], combo, out / "videos" / f"{combo}.{cfg.video_format}")


def run_diagnostics(parts, dataset, out: Path) -> dict:
    """``h_v``'s linear probes, the video dependence of the first action and (with several first tasks) the
    bottleneck's noise against the spread of ``h_v``, printed and written to ``out``; returns the probes."""
    from wldm.eval.diagnostics import bottleneck_noise, hv_diagnostics, video_dependence

    probes = hv_diagnostics(parts, dataset, out)
    print("h_v linear probes (held-out demos): " + ", ".join(
        f"{k} task {v['accuracy']:.2f} (state alone {v['state_only_accuracy']:.2f}, majority {v['majority']:.2f};"
        f" fitted on the training orders {v['fit_on_train_accuracy']:.2f}, state {v['state_fit_on_train_accuracy']:.2f})"
        for k, v in probes.items()))
    dependence = video_dependence(parts, dataset.test)
    write_json_atomic(out / "video_dependence.json", dependence)
    print("first action's change under another first task's video (held-out demos): " + ", ".join(
        f"{task} {steps[0]['change']:.4f} (own error {steps[0]['own_mse']:.4f})" for task, steps in dependence.items()))
    if len(dataset.test.episodes["tasks"][:, 0].unique()) > 1:
        noise = bottleneck_noise(parts, dataset.test)
        write_json_atomic(out / "bottleneck_noise.json", noise)
        print(f"h_v at step 0 (held-out demos): posterior std {noise[0]['scale']:.3f}, first tasks apart by "
              f"{noise[0]['between']:.3f}, demos of one first task by {noise[0]['within']:.3f}")
    return probes


def log_results(cfg: DictConfig, report: EvalReport, probes: dict | None, out: Path, exp_name: str) -> None:
    """The evaluation's scalars through TorchRL loggers (CSV in ``out/logs``; an offline wandb run in ``out``),
    and to wandb also the per-combination table, the rollout videos and the ``h_v`` plot as files."""
    import os

    log = cfg.get("log") or {}
    scalars = {f"eval/{k}": v for k, v in report.summary().items()}
    for combo, row in report.per_combo().items():
        scalars[f"eval/{combo}/ordered"], scalars[f"eval/{combo}/set"] = row["ordered"], row["set"]
    for name, probe in (probes or {}).items():
        scalars[f"eval/probe_{name}_task"] = probe["accuracy"]
        scalars[f"eval/probe_{name}_task_fit_on_train"] = probe["fit_on_train_accuracy"]
    loggers = []
    if log.get("csv", True):
        from torchrl.record.loggers import CSVLogger

        loggers.append(CSVLogger(exp_name, log_dir=str(out / "logs")))
    wandb_logger = None
    if log.get("wandb", False):
        os.environ.setdefault("WANDB_MODE", "offline")
        os.environ.setdefault("WANDB_SILENT", "true")
        from torchrl.record.loggers import WandbLogger

        wandb_logger = WandbLogger(exp_name, offline=os.environ["WANDB_MODE"] == "offline", save_dir=str(out),
                                   project="wldm", log_env_packages=False)
        loggers.append(wandb_logger)
    for lg in loggers:
        for k, v in scalars.items():
            lg.log_scalar(k, float(v), step=0)
    if wandb_logger is not None:
        import wandb

        run = wandb_logger.experiment
        rows = [[c, v["ordered"], v["set"], v["episodes"]] for c, v in report.per_combo().items()]
        media = {"eval/table": wandb.Table(columns=["combination", "ordered", "set", "episodes"], data=rows)}
        for video in sorted((out / "videos").glob("*")) if (out / "videos").is_dir() else []:
            media[f"videos/{video.stem}"] = wandb.Video(str(video), format=video.suffix[1:])
        if (out / "hv_pca.png").exists():
            media["diagnostics/hv_pca"] = wandb.Image(str(out / "hv_pca.png"))
        run.log(media)
        run.finish()


def first_demo(dataset, combo: str):
    """``(split, index)`` of the first demonstration of ``combo``: in the test split (held-out
    combinations), else in the train split."""
    split = dataset.test if combo in dataset.test.combos else dataset.train
    index = next((i for i in range(len(split)) if dataset_combo(split, i) == combo), None)
    if index is None:
        raise ValueError(f"no demonstration of combination {combo!r} in {dataset.path}")
    return split, index


def dataset_combo(split, index: int) -> str:
    from wldm.envs.tasks import get_suite

    return get_suite(split.suite_name).format(split.episodes["tasks"][index].tolist())
