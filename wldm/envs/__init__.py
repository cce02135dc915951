"""Multi-task environments, their scripted experts, and TorchRL transforms."""

import gymnasium as gym

from wldm.envs.registry import (
    DEFAULT_SUITE,
    SUITE_DEFINITIONS,
    SuiteDefinition,
    register_suite,
    suite_definition,
    unregister_suite,
)
from wldm.envs.tasks import KITCHEN, METAWORLD, Suite, get_suite, ordered_success_count, set_success_count

if "wldm/MetaWorldMulti-v0" not in gym.registry:
    gym.register(
        id="wldm/MetaWorldMulti-v0",
        entry_point="wldm.envs.metaworld_multi:MetaWorldMultiEnv",
    )


if "wldm/KitchenMulti-v0" not in gym.registry:
    gym.register(
        id="wldm/KitchenMulti-v0",
        entry_point="wldm.envs.kitchen_multi:KitchenMultiEnv",
    )


def make_env(*args, **kwargs):
    """See :func:`wldm.envs.factory.make_env` (imported lazily: it pulls in torchrl)."""
    from wldm.envs.factory import make_env as _make_env

    return _make_env(*args, **kwargs)


def make_batched_env(*args, **kwargs):
    """See :func:`wldm.envs.batched.make_batched_env`: many scenes in one native TorchRL env."""
    from wldm.envs.batched import make_batched_env as _make_batched_env

    return _make_batched_env(*args, **kwargs)


def expert_config(suite: str, changes: dict | None = None):
    """The ``suite``'s expert settings (its expert's ``config_class``, e.g. ``ExpertConfig``) with ``changes``
    (field: value) applied; an unknown field is an error that lists the known ones."""
    import dataclasses

    definition = suite_definition(suite)
    config = definition.expert_class().config_class
    fields = {f.name: f for f in dataclasses.fields(config)}
    unknown = sorted(set(changes or {}) - set(fields))
    if unknown:
        raise ValueError(f"{unknown} are not settings of the {definition.name} expert; expected some of {sorted(fields)}")
    # lists from YAML become the tuples the frozen config holds
    return config(**{k: tuple(v) if isinstance(v, list) else v for k, v in (changes or {}).items()})


def expert_policy(suite: str, seed: int | None = None, config: dict | None = None):
    """The scripted expert of ``suite`` as a TorchRL policy (its :class:`~wldm.envs.scripted.ScriptedExpertPolicy`).

    ``config``: settings of the suite's expert to change (:func:`expert_config`), e.g. ``{"dart_std": 0.1}``.
    """
    return suite_definition(suite).expert_class()(seed=seed, config=expert_config(suite, config))


__all__ = [
    "DEFAULT_SUITE",
    "KITCHEN",
    "METAWORLD",
    "SUITE_DEFINITIONS",
    "Suite",
    "SuiteDefinition",
    "expert_config",
    "expert_policy",
    "get_suite",
    "make_batched_env",
    "make_env",
    "register_suite",
    "ordered_success_count",
    "set_success_count",
    "suite_definition",
    "unregister_suite",
]
