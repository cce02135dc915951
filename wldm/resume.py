"""Resuming a run: which config keys a resumed run may change, and whether a config trains what a checkpoint
trained (its config read through :func:`wldm.checkpoint.with_added_keys`, so that an older checkpoint resumes,
and is recognised, as what it trained)."""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from wldm.checkpoint import ADDED_KEYS, with_added_keys  # noqa: F401  (the checkpoints' migrations)

# keys a resumed run may change: how long and where it runs, not what it learns
RESUMABLE_KEYS = frozenset({"epochs", "max_steps", "out_dir", "resume", "threads", "device", "compile", "distributed",
                            "log", "checkpoint_every", "dataset"})
# read only through interpolation into ``method`` (method.alpha1: ${ib_alphas.alpha1}): the resolved method keys
# say what is trained, so a run whose method overrides them trains the same under another suite default
ALIAS_KEYS = frozenset({"ib_alphas", "past_action_offset_loss_scale", "past_action_history_dropout"})
def config_differences(saved: dict, cfg: DictConfig) -> dict[str, tuple]:
    """``{key: (saved value, value in cfg)}`` for the top-level keys that make ``cfg`` train something
    else than a run saved with config ``saved`` (what :data:`RESUMABLE_KEYS` may change, and the
    :data:`ALIAS_KEYS` whose values reach training only through the compared ``method``, are left out). Both
    sides get the values of keys a config may omit (:func:`with_added_keys`): a config without a key trains as
    one with its default, whichever of the two omits it."""
    now = with_added_keys(OmegaConf.to_container(cfg, resolve=True))
    saved = with_added_keys(saved)
    return {k: (saved.get(k), now.get(k)) for k in sorted(set(saved) | set(now))
            if k not in RESUMABLE_KEYS | ALIAS_KEYS and saved.get(k) != now.get(k)}


def check_resumable(saved: dict, cfg: DictConfig, path: Path) -> None:
    """Refuse to resume ``path`` under a config that trains something else (dataset identity is the hash's job).

    ``epochs`` may change on resume, but not under a schedule other than ``constant``: a cosine's
    curve spans the planned epochs, so another length would continue on another curve.
    ``max_steps`` stops a run early on the curve of its epochs, and may change."""
    differ = config_differences(saved, cfg)
    schedule = (ADDED_KEYS | saved).get("lr_schedule")
    if schedule != "constant" and saved.get("epochs") != cfg.get("epochs"):
        # the curve's length is the planned steps: at another length the resumed steps jump to another rate
        differ["epochs"] = (saved.get("epochs"), cfg.get("epochs"))
    if differ:
        detail = "; ".join(f"{k}: checkpoint {a!r}, now {b!r}" for k, (a, b) in differ.items())
        raise ValueError(f"cannot resume {path}: it was trained with a different config ({detail}); "
                         f"use another out_dir or resume=false")
