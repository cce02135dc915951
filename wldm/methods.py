"""A method, from its config to its networks and loss: ``build(cfg, dataset) -> (parts, loss)``.

A method is one YAML of ``configs/method/``: its ``backbone`` (a registered trunk), its ``loss``
(registered with :func:`register_loss`, as wldm's own are: :data:`LOSSES`) and that loss's hyper-parameters,
by the names of the loss's keyword arguments (:func:`loss_hyperparameters`). The suite's paper settings come from
``configs/experiment/<mw|kitchen>.yaml``, composed with any method. :meth:`MethodSpec.from_config`
reads it into a typed record and refuses what the method cannot mean: an unknown loss or
backbone, a field of the wrong type, a key that is no field and no hyper-parameter of its loss
(a typo), a hyper-parameter the config lacks.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass, field, fields
from typing import Any

from omegaconf import DictConfig, OmegaConf
from torchrl.objectives import LossModule

import wldm.objectives  # noqa: F401  (registers wldm's own losses)
from wldm.envs.tasks import get_suite
from wldm.modules import PolicyParts, make_policy
from wldm.modules.policy import PRIORS
from wldm.objectives.registry import LOSSES, loss_modules, register_loss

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


PAST_ACTIONS = {"label": "action", "executed": "executed_action"}  # MethodSpec.past_actions -> the batch's key


@dataclass(frozen=True)
class MethodSpec:
    """A method, typed: what one ``configs/method/*.yaml`` (composed with ``train.yaml``'s ``method:``) holds.

    Attributes:
        name: the method's name (run folders, tables).
        backbone: a trunk registered with :func:`~wldm.modules.trunks.register_trunk`.
        loss: a loss registered with :func:`register_loss` (a key of :data:`LOSSES`).
        prior: the prior encoder's input (``"video"``, ``"state_only"``) or ``None`` (no prior).
        mi_minus: build the prior encoder (its KL is the loss's ``mi_minus``).
        mi_plus: build the skill head (the loss's ``mi_plus``).
        deterministic: ``h_v`` without noise (the baselines).
        trunk: the trunk's own keyword arguments (e.g. ``dt``'s ``action_dropout``).
        past_actions: the action history a trunk that reads one is given in training: ``"label"`` (the
            window's labels) or ``"executed"`` (what the expert executed, on data with clean labels: the
            actions that led to the window's states, as the policy's own actions do when it acts).
        loss_kwargs: every hyper-parameter of ``loss``, by its keyword name.
    """

    name: str
    backbone: str
    loss: str
    prior: str | None = None
    mi_minus: bool = False
    mi_plus: bool = False
    deterministic: bool = False
    trunk: dict[str, Any] = field(default_factory=dict)
    past_actions: str = "label"
    loss_kwargs: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_config(cls, method: DictConfig | dict) -> MethodSpec:
        """The typed method of a composed ``method`` config; a clear error for what it cannot mean."""
        from wldm.modules.trunks import TRUNKS

        raw = OmegaConf.to_container(method, resolve=True) if OmegaConf.is_config(method) else dict(method)
        name = raw.get("name")
        for key in ("name", "backbone", "loss"):
            if not isinstance(raw.get(key), str):
                raise ValueError(f"method {name!r}: {key!r} must be a string, got {raw.get(key)!r}")
        if raw["loss"] not in LOSSES:
            raise ValueError(f"unknown loss {raw['loss']!r}; expected one of {sorted(LOSSES)} "
                             f"(a loss of your own: register_loss, and imports=[your.module])")
        if raw["backbone"] not in TRUNKS:
            raise ValueError(f"method {name!r}: unknown backbone {raw['backbone']!r}; registered: {sorted(TRUNKS)} "
                             f"(a trunk of your own: imports=[your.module])")
        if raw.get("prior") not in (None, *PRIORS):
            raise ValueError(f"method {name!r}: prior must be one of {list(PRIORS)} or null, got {raw['prior']!r}")
        if not isinstance(raw.get("trunk", {}), dict):
            raise ValueError(f"method {name!r}: 'trunk' must be a mapping of the trunk's arguments, got {raw['trunk']!r}")
        if raw.get("past_actions", "label") not in PAST_ACTIONS:
            raise ValueError(f"method {name!r}: past_actions must be one of {list(PAST_ACTIONS)}, "
                             f"got {raw['past_actions']!r}")
        for key in ("mi_minus", "mi_plus", "deterministic"):
            if not isinstance(raw.get(key, False), bool):
                raise ValueError(f"method {name!r}: {key!r} must be true or false, got {raw[key]!r}")
        loss_class = LOSSES[raw["loss"]]
        names = loss_hyperparameters(loss_class)
        own = {f.name for f in fields(cls)} - {"loss_kwargs"}
        unknown = sorted(set(raw) - own - set(names))
        if unknown:
            raise ValueError(f"method {name!r}: {unknown} are neither fields of a method ({sorted(own)}) nor "
                             f"hyper-parameters of its loss {loss_class.__name__} ({names})")
        missing = [n for n in names if n not in raw]
        if missing:
            raise ValueError(f"method {name!r} sets no {missing} of its loss {loss_class.__name__}")
        return cls(**{k: raw[k] for k in own if k in raw}, loss_kwargs={n: raw[n] for n in names})


def frame_dim(frames: str, dataset) -> int | None:
    """The width of a vector video frame of kind ``frames`` on ``dataset`` (``None``: pixel frames)."""
    if frames == "state":
        return dataset.obs_dim
    if frames == "task":
        return get_suite(dataset.meta["suite"]).n_tasks
    return None


def build_parts(cfg: DictConfig, dataset) -> PolicyParts:
    """The networks of ``cfg.method`` for ``dataset``, at ``cfg.model``'s size and ``cfg.windows``' lengths."""
    method, model, windows = MethodSpec.from_config(cfg.method), cfg.model, cfg.windows
    frames = cfg.get("frames", "state")
    image_size = int(dataset.meta["config"]["image_size"]) if frames == "pixels" else 64
    return make_policy(
        method.backbone,
        dataset,
        frames=frames,
        frame_dim=frame_dim(frames, dataset),
        image_size=image_size,
        hidden=int(model.hidden),
        layers=int(model.layers),
        heads=int(model.heads),
        window=int(windows.window),
        video_frames=int(windows.video_frames),
        future_max=int(windows.future_max),
        skill_horizon=int(windows.skill_max),
        prior=method.prior if method.mi_minus else None,
        skill_head=method.mi_plus,
        deterministic=method.deterministic,
        dropout=float(model.dropout),
        trunk_kwargs=dict(method.trunk),
        standardise_obs=bool(model.get("standardise_obs", False)),
        decoder_state=bool(model.get("decoder_state", False)),
    )


def build_loss(method: DictConfig | MethodSpec, parts: PolicyParts) -> LossModule:
    """The loss of ``method`` over ``parts``, with every hyper-parameter read from ``method`` (one default each,
    in the configs); a method config that lacks one, or sets a key its loss does not have, is an error that names it."""
    spec = method if isinstance(method, MethodSpec) else MethodSpec.from_config(method)
    loss_class = LOSSES[spec.loss]
    loss = loss_class(*(getattr(parts, name) for name in loss_modules(loss_class)), **spec.loss_kwargs)
    if spec.past_actions != "label":
        loss.set_keys(past_action=PAST_ACTIONS[spec.past_actions])
    return loss


def build(cfg: DictConfig, dataset) -> tuple[PolicyParts, LossModule]:
    """``(parts, loss)`` of the training config ``cfg`` (its ``method``, ``model``, ``windows``, ``frames``)."""
    spec = MethodSpec.from_config(cfg.method)
    if spec.past_actions == "executed" and "executed_action" not in dataset.steps.keys():
        raise ValueError(f"method {spec.name!r} reads the executed actions (past_actions: executed), and "
                         f"{dataset.path} has none: its labels are what was executed (collect with "
                         f"expert.clean_labels=true)")
    parts = build_parts(cfg, dataset)
    return parts, build_loss(spec, parts)
