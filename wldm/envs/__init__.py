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


def expert_policy(suite: str, seed: int | None = None):
    """The scripted expert of ``suite`` as a TorchRL policy (``MetaWorldExpertPolicy`` or ``KitchenExpertPolicy``)."""
    if suite == "metaworld":
        from wldm.envs.metaworld_expert import MetaWorldExpertPolicy

        return MetaWorldExpertPolicy(seed=seed)
    if suite == "kitchen":
        from wldm.envs.kitchen_expert import KitchenExpertPolicy

        return KitchenExpertPolicy(seed=seed)
    raise ValueError(f"unknown suite {suite!r}; expected 'metaworld' or 'kitchen'")


__all__ = [
    "KITCHEN",
    "METAWORLD",
    "SUITES",
    "Suite",
    "expert_policy",
    "get_suite",
    "make_batched_env",
    "make_env",
    "ordered_success_count",
    "set_success_count",
]
