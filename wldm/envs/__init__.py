"""Multi-task environments, their scripted experts, and TorchRL transforms."""

import gymnasium as gym

from wldm.envs.tasks import KITCHEN, METAWORLD, SUITES, Suite, get_suite, ordered_success_count, set_success_count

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


def _expert_classes(suite: str):
    """``(policy class, config class)`` of ``suite``'s scripted expert."""
    if suite == "metaworld":
        from wldm.envs.metaworld_expert import ExpertConfig, MetaWorldExpertPolicy

        return MetaWorldExpertPolicy, ExpertConfig
    if suite == "kitchen":
        from wldm.envs.kitchen_expert import KitchenExpertConfig, KitchenExpertPolicy

        return KitchenExpertPolicy, KitchenExpertConfig
    raise ValueError(f"unknown suite {suite!r}; expected 'metaworld' or 'kitchen'")


def expert_config(suite: str, changes: dict | None = None):
    """The ``suite``'s expert config (``ExpertConfig`` or ``KitchenExpertConfig``) with ``changes``
    (field: value) applied; an unknown field is an error that lists the known ones."""
    import dataclasses

    config = _expert_classes(suite)[1]
    fields = {f.name: f for f in dataclasses.fields(config)}
    unknown = sorted(set(changes or {}) - set(fields))
    if unknown:
        raise ValueError(f"{unknown} are not settings of the {suite} expert; expected some of {sorted(fields)}")
    # lists from YAML become the tuples the frozen config holds
    return config(**{k: tuple(v) if isinstance(v, list) else v for k, v in (changes or {}).items()})


def expert_policy(suite: str, seed: int | None = None, config: dict | None = None):
    """The scripted expert of ``suite`` as a TorchRL policy (``MetaWorldExpertPolicy`` or ``KitchenExpertPolicy``).

    ``config``: settings of the suite's expert to change (:func:`expert_config`), e.g. ``{"dart_std": 0.1}``.
    """
    return _expert_classes(suite)[0](seed=seed, config=expert_config(suite, config))


__all__ = [
    "KITCHEN",
    "METAWORLD",
    "SUITES",
    "Suite",
    "expert_config",
    "expert_policy",
    "get_suite",
    "make_batched_env",
    "make_env",
    "ordered_success_count",
    "set_success_count",
]
