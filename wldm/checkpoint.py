"""Checkpoints: state dicts with the config, seed, dataset hash and version, written atomically and read
back with ``torch.load(weights_only=True)``, and the policy's networks rebuilt from one."""

from __future__ import annotations

import pickle
import random
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

import wldm
from wldm.atomic import atomic_path
from wldm.config import import_modules
from wldm.data.storage import file_sha256
from wldm.data.kmeans import ActionKMeans
from wldm.modules import PolicyParts, make_policy

# Migrations of older checkpoints: the values that config keys newer than a checkpoint had before they existed.
ADDED_KEYS = {"precision": "fp32", "split": None, "imports": [], "lr_schedule": "constant"}  # config keys newer than some checkpoints: their value before they existed
ADDED_METHOD_KEYS = {"wldm": {"kl_reduction": "sum"}}  # the same for the method's loss hyper-parameters, per loss
ADDED_EVERY_METHOD_KEYS = {"positions": "all"}  # the same for every method's
ADDED_TRUNK_KEYS = {"dt": {"action_dropout": 0.0, "action_noise": 0.0, "history_dropout": 0.0}}  # the same for the trunk's own arguments (method.trunk), per backbone


def with_added_keys(saved: dict) -> dict:
    """A checkpoint's config ``saved`` with the values that keys newer than it had before they existed
    (:data:`ADDED_KEYS`, and per loss and backbone those of its ``method``): what it trained, in today's keys."""
    saved = ADDED_KEYS | saved
    method = saved.get("method")
    if isinstance(method, dict):
        method = ADDED_EVERY_METHOD_KEYS | method
    if isinstance(method, dict) and method.get("loss") in ADDED_METHOD_KEYS:
        method = ADDED_METHOD_KEYS[method["loss"]] | method
    if isinstance(method, dict) and isinstance(method.get("trunk"), dict) and method.get("backbone") in ADDED_TRUNK_KEYS:
        method = method | {"trunk": ADDED_TRUNK_KEYS[method["backbone"]] | method["trunk"]}
    return saved if method is None else saved | {"method": method}

CHECKPOINT_FORMAT = 1


def save_checkpoint(path: Path, *, cfg: DictConfig, parts: PolicyParts, loss, optim, epoch: int, step: int,
                    batch_in_epoch: int, dataset_hash: str, train_seconds: float = 0.0) -> None:
    """State dicts only (no pickled modules), with config, seed, dataset hash and version; atomic.

    ``train_seconds``: wall time in the training loop so far, summed over the run's resumed parts."""
    state = {
        "format": CHECKPOINT_FORMAT,
        "wldm_version": wldm.__version__,
        "config": OmegaConf.to_container(cfg, resolve=True),
        "policy_config": asdict(parts.config),
        "method": cfg.method.name,
        "seed": int(cfg.seed),
        "dataset_hash": dataset_hash,
        "epoch": epoch,
        "step": step,
        "batch_in_epoch": batch_in_epoch,
        "train_seconds": float(train_seconds),
        "kmeans_centers": parts.kmeans.centers.clone(),
        "model": parts.modules().state_dict(),
        "loss_buffers": {k: v for k, v in loss.state_dict().items() if k == "epoch"},
        "optimizer": optim.state_dict(),
        "rng": {"torch": torch.get_rng_state(), "numpy": np.random.get_state()[1].tolist(), "python": random.getstate()[1]},
    }
    with atomic_path(path) as tmp:
        torch.save(state, tmp)


WHAT_A_CHECKPOINT_IS = (f"a wldm checkpoint is a torch.save file of tensors and plain Python (format "
                        f"{CHECKPOINT_FORMAT}), as `wldm train` writes its last.pt")


class UntrustedImportsError(PermissionError):
    """A checkpoint names modules to import that the user did not name."""


def load_checkpoint(path: str | Path) -> dict:
    """A checkpoint written by :func:`save_checkpoint` (tensors and plain Python only).

    Loaded with ``weights_only=True``: a file that needs more (pickled classes, code), an empty, truncated
    or foreign file, is refused with a ``ValueError`` that names it, and nothing in it runs."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        # (torch's own message goes on to suggest weights_only=False, which would run the file's code)
        raise ValueError(f"{path} is not a wldm checkpoint: it holds more than tensors and plain Python "
                         f"(refused unread): {str(e).splitlines()[0]}; {WHAT_A_CHECKPOINT_IS}") from None
    except Exception as e:  # empty (EOFError), random bytes or a truncated archive (RuntimeError), ...
        raise ValueError(f"{path} is not a wldm checkpoint: torch cannot read it ({type(e).__name__}"
                         f"{': ' + str(e).splitlines()[0] if str(e) else ''}); {WHAT_A_CHECKPOINT_IS}") from None
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{path} is not a wldm checkpoint; {WHAT_A_CHECKPOINT_IS}")
    return state


def checkpoint_imports(state: dict, named=(), trust: bool = False) -> list[str]:
    """The modules a checkpoint's policy needs imported (its training ``imports``), once allowed.

    Nothing a checkpoint names runs unless the user named the same modules (``named``, their own
    ``imports=``) or passed ``trust`` (``trust_imports=true``); otherwise :class:`UntrustedImportsError`
    lists them."""
    wanted = [str(m) for m in (state.get("config") or {}).get("imports") or []]
    unnamed = [m for m in wanted if m not in {str(n) for n in named or ()}]
    if unnamed and not trust:
        raise UntrustedImportsError(
            f"the checkpoint asks to import {unnamed}, which you did not name: a checkpoint you were given "
            f"runs no code of its choosing. If you trust these modules, pass imports=[{','.join(unnamed)}] "
            f"(or trust_imports=true)")
    return wanted


def parts_from_checkpoint(state: dict, imports=(), trust_imports: bool = False) -> PolicyParts:
    """Rebuild the networks of a checkpoint and load their weights.

    A trunk registered from outside wldm is imported only if the user names its module in ``imports``
    (or passes ``trust_imports``): :func:`checkpoint_imports`."""
    import_modules(checkpoint_imports(state, imports, trust_imports))
    cfg = dict(state["policy_config"])
    parts = make_policy(cfg.pop("backbone"), kmeans=ActionKMeans(state["kmeans_centers"]), **cfg)
    parts.modules().load_state_dict(state["model"])
    return parts


EXECUTION_PARTS = ("encoder", "action_head")  # what a policy runs (the prior and the skill head train only)


def export_policy(src: str | Path, dst: str | Path) -> dict:
    """Write the executable part of checkpoint ``src`` to ``dst``: the encoder and action head, the
    k-means, the configs and the provenance, without the prior, the skill head, the optimizer or the
    RNG states (a few times smaller). :func:`parts_from_checkpoint` rebuilds its policy. Returns the
    exported state."""
    state = load_checkpoint(src)
    policy_config = dict(state["policy_config"], prior=None, skill_head=False)
    model = {k: v for k, v in state["model"].items() if k.split(".", 1)[0] in EXECUTION_PARTS}
    keep = ("format", "wldm_version", "config", "method", "seed", "dataset_hash", "epoch", "step", "train_seconds",
            "kmeans_centers")
    exported = {k: state[k] for k in keep} | {"policy_config": policy_config, "model": model,
                                             "exported_from": {"sha256": file_sha256(Path(src))}}
    dst = Path(dst)
    dst.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(dst) as tmp:
        torch.save(exported, tmp)
    return exported
