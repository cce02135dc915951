"""A method, from its config to its networks and loss: ``build(cfg, dataset) -> (parts, loss)``.

A method is one YAML of ``configs/method/``: its ``backbone`` (a registered trunk), its ``loss``
(a key of :data:`LOSSES`) and that loss's hyper-parameters, by the names of the loss's keyword
arguments (:func:`loss_hyperparameters`). The suite's paper settings come from
``configs/experiment/<mw|kitchen>.yaml``, composed with any method.
"""

from __future__ import annotations

import inspect

from omegaconf import DictConfig, OmegaConf
from torchrl.objectives import LossModule

from wldm.modules import PolicyParts, make_policy
from wldm.objectives import VideoBCLoss, ViPLoss, WLDMLoss

LOSSES: dict[str, type[LossModule]] = {"wldm": WLDMLoss, "bc": VideoBCLoss, "vip": ViPLoss}
NOT_HYPERPARAMETERS = frozenset({"reduction"})  # how a loss is reported, not what it learns


def loss_hyperparameters(loss_class: type[LossModule]) -> list[str]:
    """The keyword-only arguments of ``loss_class`` and of the classes it passes ``**kwargs`` on to."""
    names: list[str] = []
    for cls in loss_class.__mro__:
        if "__init__" not in vars(cls):
            continue
        params = inspect.signature(cls.__init__).parameters.values()
        names += [p.name for p in params if p.kind is p.KEYWORD_ONLY and p.name not in NOT_HYPERPARAMETERS
                  and p.name not in names]
        if not any(p.kind is p.VAR_KEYWORD for p in params):
            break
    return names


def loss_modules(loss_class: type[LossModule]) -> list[str]:
    """The ``PolicyParts`` fields ``loss_class`` takes positionally (its networks)."""
    params = list(inspect.signature(loss_class.__init__).parameters.values())[1:]
    return [p.name for p in params if p.kind is p.POSITIONAL_OR_KEYWORD]


def build_parts(cfg: DictConfig, dataset) -> PolicyParts:
    """The networks of ``cfg.method`` for ``dataset``, at ``cfg.model``'s size and ``cfg.windows``' lengths."""
    method, model, windows = cfg.method, cfg.model, cfg.windows
    frames = cfg.get("frames", "state")
    image_size = int(dataset.meta["config"]["image_size"]) if frames == "pixels" else 64
    return make_policy(
        method.backbone,
        dataset,
        frames=frames,
        frame_dim=dataset.obs_dim if frames == "state" else None,
        image_size=image_size,
        hidden=int(model.hidden),
        layers=int(model.layers),
        heads=int(model.heads),
        window=int(windows.window),
        video_frames=int(windows.video_frames),
        future_max=int(windows.future_max),
        skill_horizon=int(windows.skill_max),
        prior=method.get("prior") if method.get("mi_minus", False) else None,
        skill_head=bool(method.get("mi_plus", False)),
        deterministic=bool(method.get("deterministic", False)),
        dropout=float(model.dropout),
    )


def build_loss(method: DictConfig, parts: PolicyParts) -> LossModule:
    """The loss ``method.loss`` over ``parts``, with every hyper-parameter read from ``method`` (one
    default each, in the configs); a method config that lacks one is an error that names it."""
    if method.loss not in LOSSES:
        raise ValueError(f"unknown loss {method.loss!r}; expected one of {sorted(LOSSES)}")
    loss_class = LOSSES[method.loss]
    names = loss_hyperparameters(loss_class)
    missing = [n for n in names if n not in method]
    if missing:
        raise ValueError(f"method {method.get('name')!r} sets no {missing} of its loss {loss_class.__name__}")
    kwargs = {n: OmegaConf.to_container(method[n]) if OmegaConf.is_config(method[n]) else method[n] for n in names}
    return loss_class(*(getattr(parts, name) for name in loss_modules(loss_class)), **kwargs)


def build(cfg: DictConfig, dataset) -> tuple[PolicyParts, LossModule]:
    """``(parts, loss)`` of the training config ``cfg`` (its ``method``, ``model``, ``windows``, ``frames``)."""
    parts = build_parts(cfg, dataset)
    return parts, build_loss(cfg.method, parts)
