"""The scripted experts of every suite as one kind of TorchRL policy."""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase


class ScriptedExpertPolicy(TensorDictModuleBase):
    """A suite's scripted expert as a TorchRL policy: ``td -> td`` writing ``"action"`` and ``"current_task"``.

    Subclasses give the suite's ``action_dim``, :meth:`make_expert` and ``config_class`` (the dataclass of the
    expert's settings; ``config=None`` is its defaults)
    (:class:`~wldm.envs.metaworld_expert.MetaWorldExpertPolicy`,
    :class:`~wldm.envs.kitchen_expert.KitchenExpertPolicy`).

    Works on any batch shape; keeps one one-episode expert per batch element and
    starts a fresh one (with a new seed from its own generator) wherever ``"is_init"``
    is set, so it runs inside a ``Collector`` over single or batched envs made by
    :func:`wldm.envs.make_env` (which adds the ``InitTracker``).

    Reads ``"observation"``, ``"task_completed"``, ``"task_order"`` (the demanded
    order, from the env), ``"is_init"`` and, when present, ``"episode_seed"``: the
    expert of an episode is then seeded by ``(seed, episode_seed)``, so a
    demonstration is reproduced by its combination and episode seed alone.

    Experts whose executed action carries noise that their label leaves out (the Kitchen
    expert's DART perturbations: ``separate_labels = True``) also write ``"expert_action"``,
    the clean action of the state (their ``label``); collection stores it as the
    demonstration's ``"action"`` and the executed one as ``"executed_action"``.

    Args:
        seed: seed of the per-episode seeds.
        config: the expert's randomness.
    """

    in_keys = ["observation", "task_completed", "task_order", "is_init", "episode_seed"]
    action_dim: int
    config_class: type
    separate_labels: bool = False

    @property
    def out_keys(self) -> list[str]:
        return ["action", "expert_action", "current_task"] if self.separate_labels else ["action", "current_task"]

    def make_expert(self, order: np.ndarray, seed: int | np.random.SeedSequence):
        """A fresh one-episode expert (with ``act(obs, completed)`` and ``current_task``) for ``order``."""
        raise NotImplementedError

    def __init__(self, seed: int | None = None, config=None) -> None:
        super().__init__()
        self._base_seed = 0 if seed is None else int(seed)
        self._seeds = np.random.default_rng(seed)
        self.config = self.config_class() if config is None else config
        self._experts: list = []

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        batch = tensordict.batch_size
        obs = tensordict.get("observation").reshape(-1, tensordict.get("observation").shape[-1])
        obs = obs.detach().cpu().double().numpy()
        completed = tensordict.get("task_completed").reshape(obs.shape[0], -1).cpu().numpy()
        order = tensordict.get("task_order").reshape(obs.shape[0], -1).cpu().numpy()
        is_init = tensordict.get("is_init").reshape(obs.shape[0]).cpu().numpy()
        episode_seed = tensordict.get("episode_seed", None)
        if episode_seed is not None:
            episode_seed = episode_seed.reshape(obs.shape[0]).cpu().numpy()
        if len(self._experts) != obs.shape[0]:
            self._experts = [None] * obs.shape[0]
        actions = np.empty((obs.shape[0], self.action_dim), dtype=np.float32)
        labels = np.empty_like(actions) if self.separate_labels else None
        current = np.empty(obs.shape[0], dtype=np.int64)
        for i in range(obs.shape[0]):
            if is_init[i] or self._experts[i] is None:
                if episode_seed is not None and episode_seed[i] >= 0:
                    seed = np.random.SeedSequence([self._base_seed, int(episode_seed[i])])
                else:
                    seed = int(self._seeds.integers(2**31))
                self._experts[i] = self.make_expert(order[i], seed)
            actions[i] = self._experts[i].act(obs[i], completed[i])
            if labels is not None:
                labels[i] = self._experts[i].label
            current[i] = self._experts[i].current_task
        device = tensordict.device
        tensordict.set("action", torch.as_tensor(actions, device=device).reshape(*batch, self.action_dim))
        if labels is not None:
            tensordict.set("expert_action", torch.as_tensor(labels, device=device).reshape(*batch, self.action_dim))
        tensordict.set("current_task", torch.as_tensor(current, device=device).reshape(batch))
        return tensordict
