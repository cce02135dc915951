"""Training: a thin loop over ``loss_module(batch)``, with TorchRL loggers and atomic checkpoints.

``wldm train experiment=mw method=wldm [key=value ...]`` (Hydra composition of
``configs/train.yaml``, ``configs/method/*``, ``configs/experiment/*``; :func:`wldm.methods.build`).

Data parallel: ``torchrun --nproc_per_node N -m wldm train ...`` (``distributed``
is on by itself when ``WORLD_SIZE > 1``): DDP over NCCL on CUDA, gloo on CPU. Every
process draws the same global batch order and gathers only its contiguous slice of
each batch; losses are means over the global batch and the noise is the global
batch's, so N processes follow single-process training (same global ``batch_size``)
up to float rounding. Only rank 0 writes the config, logs and checkpoints.
"""

from __future__ import annotations

import os
import random
import time
from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, NamedTuple

import numpy as np
import torch
import torch.distributed as dist
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from tqdm.auto import tqdm

from wldm.atomic import write_json_atomic
from wldm.checkpoint import load_checkpoint, parts_from_checkpoint, save_checkpoint  # noqa: F401  (wldm.train's API)
from wldm.config import import_modules
from wldm.data import WindowSpec, load_dataset
from wldm.data.windows import shard_rows
from wldm.lr_schedule import check_lr_schedule, set_lr
from wldm.methods import build
from wldm.modules import PolicyParts
from wldm.resume import ADDED_KEYS, check_resumable, config_differences  # noqa: F401  (wldm.train's API)
from wldm.rundir import check_output, locked, remove_artefacts


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def _loggers(cfg: DictConfig, run_dir: Path, exp_name: str) -> list:
    from torchrl.record.loggers import CSVLogger

    loggers = []
    if cfg.log.csv:
        loggers.append(CSVLogger(exp_name, log_dir=str(run_dir / "logs")))
    if cfg.log.wandb:
        os.environ.setdefault("WANDB_MODE", "offline")
        os.environ.setdefault("WANDB_SILENT", "true")
        from torchrl.record.loggers import WandbLogger

        loggers.append(
            WandbLogger(exp_name, offline=os.environ["WANDB_MODE"] == "offline", save_dir=str(run_dir), project="wldm",
                        log_env_packages=False, config=OmegaConf.to_container(cfg, resolve=True))
        )
    if cfg.log.tensorboard:
        import importlib.util

        if importlib.util.find_spec("tensorboard") is None:
            raise ImportError("log.tensorboard=true needs the tensorboard package: pip install -e '.[tensorboard]' "
                              "(make setup installs it)")
        from torchrl.record.loggers import TensorboardLogger

        loggers.append(TensorboardLogger(exp_name, log_dir=str(run_dir / "tb")))
    return loggers


PRECISIONS = {"fp32": None, "bf16": torch.bfloat16}  # train.precision -> torch.autocast dtype (None: off)


def _distributed(cfg: DictConfig) -> bool:
    """Whether to train data-parallel: ``cfg.distributed`` (true/false), or auto (null) when ``WORLD_SIZE > 1``."""
    flag = cfg.get("distributed")
    if flag is None:
        return int(os.environ.get("WORLD_SIZE", "1")) > 1
    return bool(flag)


def init_distributed(device: torch.device) -> tuple[int, int, torch.device, bool]:
    """Join the ``torchrun`` process group: ``(rank, world, device, started_here)``.

    Backend ``nccl`` for CUDA (each process on ``cuda:LOCAL_RANK``), ``gloo`` on CPU.
    """
    started = False
    if not dist.is_initialized():
        if "RANK" not in os.environ:
            raise RuntimeError("distributed=true needs torchrun (RANK, WORLD_SIZE, MASTER_ADDR in the environment)")
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
        started = True
    if device.type == "cuda":
        device = torch.device("cuda", int(os.environ.get("LOCAL_RANK", 0)))
        torch.cuda.set_device(device)
    return dist.get_rank(), dist.get_world_size(), device, started


def window_sampler(cfg: DictConfig, data):
    """The sampler of ``cfg``'s training windows (batches of ``cfg.batch_size``) on ``data``'s training split;
    its length is the optimizer steps of one epoch."""
    spec = WindowSpec(frames=cfg.frames, **OmegaConf.to_container(cfg.windows))
    return data.train.sampler(int(cfg.batch_size), spec=spec, seed=int(cfg.seed))


def set_batch_shard(loss, sampler, batch_in_epoch: int, batch_size: int, rank: int, world: int) -> int:
    """Data parallelism: tell ``loss`` which rows of the epoch's batch ``batch_in_epoch`` this process holds
    (``loss.set_shard``; the sampler's ``shard=(rank, world)`` gives them); returns the global batch's size."""
    n_global = min(batch_size, sampler.n_anchors - batch_in_epoch * batch_size)
    loss.set_shard(shard_rows(n_global, rank, world).start, n_global)
    return n_global


def planned_steps(cfg: DictConfig, data) -> int:
    """The optimizer steps a run of ``cfg`` on ``data`` takes: its epochs, or ``cfg.max_steps`` if fewer."""
    planned = int(cfg.epochs) * len(window_sampler(cfg, data))
    return min(int(cfg.max_steps or planned), planned)


PROGRESS_FILE = "progress.json"  # a run's phase and step, rewritten at every scalar log (atomic)


@dataclass
class RunPosition:
    """Where a run stands: its epoch, optimizer step, batch within the epoch, and training time so far."""

    epoch: int = 0
    step: int = 0
    batch_in_epoch: int = 0
    seconds_before: float = 0.0  # training time of the run's earlier (resumed) parts


class Runtime(NamedTuple):
    """Where a run trains: its device, autocast dtype (``None``: fp32), rank and world size, and whether
    this process started the process group (and so ends it)."""

    device: torch.device
    autocast_dtype: torch.dtype | None
    rank: int
    world: int
    started: bool


def _runtime(cfg: DictConfig, threads: Callable[[], int] | None) -> Runtime:
    """The run's :class:`Runtime`, threads set."""
    if threads is not None:
        torch.set_num_threads(threads())
    elif cfg.threads:
        torch.set_num_threads(int(cfg.threads))
    device = torch.device(cfg.device)
    precision = str(cfg.get("precision", "fp32"))
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {sorted(PRECISIONS)}, got {precision!r}")
    rank, world, started = 0, 1, False
    if _distributed(cfg):
        rank, world, device, started = init_distributed(device)
    return Runtime(device, PRECISIONS[precision], rank, world, started)


def _resume(state: dict, data, parts: PolicyParts, loss, optim) -> RunPosition:
    """Load a checkpoint's weights, optimizer, loss buffers and RNG states; the position it was saved at."""
    parts.modules().load_state_dict(state["model"])
    loss.load_state_dict(loss.state_dict() | state["loss_buffers"])
    optim.load_state_dict(state["optimizer"])
    torch.set_rng_state(state["rng"]["torch"])
    np.random.set_state(("MT19937", np.array(state["rng"]["numpy"], dtype=np.uint32), 624, 0, 0.0))
    random.setstate((3, tuple(state["rng"]["python"]), None))
    # (train_seconds 0: a checkpoint older than this field)
    return RunPosition(state["epoch"], state["step"], state["batch_in_epoch"], float(state.get("train_seconds", 0.0)))


def _global_losses(losses: TensorDictBase, world: int) -> TensorDictBase:
    """The global batch's scalar loss terms, averaged over the ``world`` processes (each holds a shard's share)."""
    if world == 1:
        return losses
    terms = torch.stack([v.detach() for k, v in losses.items() if v.numel() == 1])
    dist.all_reduce(terms)
    losses = losses.clone()
    for k, v in zip([k for k, v in losses.items() if v.numel() == 1], terms / world):
        losses[k] = v
    return losses


def _log_scalars(loggers: list, losses: TensorDictBase, total: float, rate: float, epoch: int, step: int,
                 lr: float) -> None:
    for lg in loggers:
        lg.log_scalar("train/loss", total, step=step)
        lg.log_scalar("train/lr", lr, step=step)
        lg.log_scalar("train/samples_per_s", rate, step=step)
        lg.log_scalar("train/epoch", epoch, step=step)
        for k, v in losses.items():
            if v.numel() == 1:
                lg.log_scalar(f"train/{k}", v.item(), step=step)


def _optimiser(cfg: DictConfig, loss, device: torch.device, world: int):
    """``(AdamW over the loss's parameters, the module a step calls)``: DDP-wrapped over several processes,
    compiled with ``compile=true``."""
    # fused: one kernel per step for all parameters (CPU and CUDA), instead of a loop over them
    optim = torch.optim.AdamW(loss.parameters(), lr=float(cfg.lr), weight_decay=float(cfg.weight_decay),
                              fused=device.type in ("cpu", "cuda"))
    model = loss
    if world > 1:
        from torch.nn.parallel import DistributedDataParallel as DDP

        model = DDP(loss, device_ids=[device.index] if device.type == "cuda" else None)
    return optim, torch.compile(model) if cfg.get("compile") else model


def optimisation_step(step_fn, loss, optim, batch: TensorDictBase, device: torch.device,
                       autocast_dtype: torch.dtype | None, grad_clip: float | None) -> TensorDictBase:
    """One gradient step of ``optim`` on ``batch`` through ``step_fn`` (``loss``, or its DDP / compiled wrapper);
    returns the loss's output (its ``loss_*`` entries sum to what was minimised). :mod:`wldm.floor` steps with it too."""
    # mixed precision (precision=bf16): matmuls in bfloat16, weights, optimizer and losses in float32
    with torch.autocast(device.type, dtype=autocast_dtype, enabled=autocast_dtype is not None):
        losses = step_fn(batch.to(device))
    total = sum(v for k, v in losses.items() if k.startswith("loss_"))
    optim.zero_grad(set_to_none=True)
    total.backward()
    if grad_clip:
        torch.nn.utils.clip_grad_norm_(loss.parameters(), float(grad_clip))
    optim.step()
    return losses


class _ProgressFile:
    """``progress.json``: where the run is, for whoever watches it (``wldm reproduce --jobs N`` status lines)."""

    def __init__(self, run_dir: Path, at: RunPosition, total_steps: int, enabled: bool) -> None:
        self.path, self.at, self.total_steps, self.enabled = run_dir / PROGRESS_FILE, at, total_steps, enabled
        self.t0, self.first_step = time.perf_counter(), at.step

    def write(self, phase: str) -> None:
        if self.enabled:
            at, elapsed = self.at, time.perf_counter() - self.t0
            write_json_atomic(self.path, {
                "phase": phase, "step": at.step, "steps": self.total_steps, "epoch": at.epoch,
                "started_at_step": self.first_step,  # 0, or the checkpoint's step this process resumed from
                "steps_per_s": (at.step - self.first_step) / elapsed if elapsed > 0 else 0.0,
                "train_seconds": at.seconds_before + elapsed, "threads": torch.get_num_threads(),
                "scheduler": scheduler_job()})


def scheduler_job() -> dict | None:
    """The cluster job this process runs in (SLURM's job id, and its array's), or ``None`` outside one."""
    if "SLURM_JOB_ID" not in os.environ:
        return None
    return {"slurm_job_id": os.environ["SLURM_JOB_ID"], "slurm_array_job_id": os.environ.get("SLURM_ARRAY_JOB_ID"),
            "slurm_array_task_id": os.environ.get("SLURM_ARRAY_TASK_ID")}


def _finish(loggers: list, loss, world: int, started: bool) -> None:
    """Close the loggers and, over several processes, wait for rank 0's last checkpoint."""
    for lg in loggers:
        if hasattr(lg, "experiment") and hasattr(lg.experiment, "finish"):
            lg.experiment.finish()
    if world > 1:
        loss.set_shard(None)
        dist.barrier()  # rank 0's last checkpoint is on disk for everyone
        if started:
            dist.destroy_process_group()


# what a training run writes in its out_dir: a directory holding any of them belongs to another run
TRAIN_ARTEFACTS = ("last.pt", "config.yaml", "progress.json", "logs", "wandb", "tb")


def _positive(cfg: DictConfig, key: str, optional: bool = False) -> None:
    value = cfg.get(key)
    if optional and value is None:
        return
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        allowed = "null or an integer >= 1" if optional else "an integer >= 1"
        raise ValueError(f"{key} must be {allowed}, got {value!r}")


def check_train_config(cfg: DictConfig) -> None:
    """Refuse, before anything is written, a config that cannot train: counts below 1, a dataset path that
    holds no dataset (``resume`` with ``overwrite`` is :func:`wldm.rundir.check_output`'s)."""
    for key in ("epochs", "batch_size"):
        _positive(cfg, key)
    for key in ("max_steps", "checkpoint_every"):
        _positive(cfg, key, optional=True)
    dataset = Path(str(cfg.dataset))
    if not (dataset / "meta.json").is_file():
        what = "does not exist" if not dataset.exists() else "holds no wldm dataset (no meta.json)"
        raise FileNotFoundError(f"dataset={dataset} {what}; collect one with `wldm collect --suite "
                                f"{cfg.env.suite} --out {dataset}` or pass dataset=PATH")


def train(cfg: DictConfig, threads: Callable[[], int] | None = None) -> Path:
    """Train ``cfg.method`` on ``cfg.dataset``; returns the run directory (``last.pt`` inside).

    The run directory belongs to this run: one that holds another run's files (:data:`TRAIN_ARTEFACTS`)
    is refused unless ``resume=true`` (continue its checkpoint, under the same config and dataset) or
    ``overwrite=true`` (remove them and start afresh), and it is locked while the run works there.
    Everything is checked before anything is written: a refused run creates and changes nothing.

    ``threads``: asked for the torch threads at the start and at every log step, for runs that
    take over cores other jobs leave idle (``wldm reproduce ... share_idle_cores=true``);
    else ``cfg.threads`` (``None``: torch's default) holds for the whole run.
    """
    check_train_config(cfg)
    import_modules(cfg.get("imports"))  # the user's trunks, registered before anything is built
    schedule = check_lr_schedule(str(cfg.get("lr_schedule", ADDED_KEYS["lr_schedule"])))
    runtime = _runtime(cfg, threads)
    main = runtime.rank == 0
    run_dir = Path(cfg.out_dir)
    ckpt_path = run_dir / "last.pt"
    resume, overwrite = bool(cfg.resume), bool(cfg.get("overwrite", False))
    if main:
        check_output(run_dir, TRAIN_ARTEFACTS, resume=resume, overwrite=overwrite, what="a training run")
    state = load_checkpoint(ckpt_path) if resume and ckpt_path.exists() else None
    if state is not None:
        check_resumable(state["config"], cfg, ckpt_path)
    seed_everything(int(cfg.seed))
    data = load_dataset(cfg.dataset, split=cfg.get("split"))
    if state is not None and state["dataset_hash"] != data.hash:
        raise ValueError(f"cannot resume {ckpt_path}: it was trained on dataset {state['dataset_hash'][:12]}, "
                         f"not {data.hash[:12]} ({data.path}); use its dataset, another out_dir or overwrite=true")
    parts, loss = build(cfg, data)
    with locked(run_dir) if main else nullcontext():
        if main:
            # another process may have written here between the check and the lock: check again under it
            check_output(run_dir, TRAIN_ARTEFACTS, resume=resume, overwrite=overwrite, what="a training run")
            if overwrite:
                remove_artefacts(run_dir, TRAIN_ARTEFACTS)
            OmegaConf.save(cfg, run_dir / "config.yaml")
        _fit(cfg, run_dir, data, parts, loss, state, schedule, runtime, threads)
    return run_dir


def _fit(cfg: DictConfig, run_dir: Path, data, parts: PolicyParts, loss, state: dict | None, schedule: str,
         runtime: Runtime, threads: Callable[[], int] | None) -> None:
    """The training loop of :func:`train`, once its inputs are checked and (on rank 0) its directory is locked:
    from ``state``'s position (a checkpoint being resumed) or the start, to the end of ``cfg``'s epochs or steps."""
    device, autocast_dtype, rank, world, started = runtime
    main = rank == 0
    ckpt_path = run_dir / "last.pt"
    loss = loss.to(device)
    optim, step_fn = _optimiser(cfg, loss, device, world)
    sampler = window_sampler(cfg, data)
    at = _resume(state, data, parts, loss, optim) if state is not None else RunPosition()

    def checkpoint() -> None:
        if main:
            save_checkpoint(ckpt_path, cfg=cfg, parts=parts, loss=loss, optim=optim, epoch=at.epoch, step=at.step,
                            batch_in_epoch=at.batch_in_epoch, dataset_hash=data.hash,
                            train_seconds=at.seconds_before + time.perf_counter() - t0)

    loggers = _loggers(cfg, run_dir, f"{cfg.method.name}-seed{cfg.seed}") if main else []
    max_steps, every_ckpt = cfg.max_steps, cfg.get("checkpoint_every")
    planned = cfg.epochs * len(sampler)
    total_steps = min(max_steps or planned, planned)
    bar = tqdm(total=total_steps, initial=at.step, desc=cfg.method.name, unit="step",
               disable=not (cfg.log.progress and main))
    t0, seen = time.perf_counter(), 0
    progress = _ProgressFile(run_dir, at, total_steps, main)
    progress.write("train")
    loss.train()  # dropout on (a policy built from these parts for evaluation switches it off)
    while at.epoch < cfg.epochs and (max_steps is None or at.step < max_steps):
        if hasattr(loss, "set_epoch"):
            loss.set_epoch(at.epoch)
        for batch in sampler.iter_epoch(at.epoch, skip=at.batch_in_epoch, shard=(rank, world) if world > 1 else None):
            n_global = batch.shape[0]
            if world > 1:  # this process holds rows offset.. of the global batch
                n_global = set_batch_shard(loss, sampler, at.batch_in_epoch, int(cfg.batch_size), rank, world)
            lr = set_lr(optim, float(cfg.lr), schedule, at.step, planned)  # max_steps stops a run on its epochs' curve
            losses = optimisation_step(step_fn, loss, optim, batch, device, autocast_dtype, cfg.grad_clip)
            at.step, at.batch_in_epoch, seen = at.step + 1, at.batch_in_epoch + 1, seen + n_global
            if at.step % int(cfg.log.every) == 0 or at.step == 1:
                if threads is not None and (n := threads()) != torch.get_num_threads():
                    torch.set_num_threads(n)  # (another job's cores fell idle, or are taken again)
                if world > 1:
                    losses = _global_losses(losses, world)
                total = sum(v for k, v in losses.items() if k.startswith("loss_"))
                rate = seen / (time.perf_counter() - t0)
                progress.write("train")
                bar.set_postfix(loss=f"{total.item():.3f}", samples_s=f"{rate:.0f}")
                _log_scalars(loggers, losses, total.item(), rate, at.epoch, at.step, lr)
            bar.update(1)
            if every_ckpt and at.step % int(every_ckpt) == 0:
                checkpoint()
            if max_steps is not None and at.step >= max_steps:
                break
        else:
            at.epoch, at.batch_in_epoch = at.epoch + 1, 0
        checkpoint()
    progress.write("trained")
    bar.close()
    _finish(loggers, loss, world, started)
