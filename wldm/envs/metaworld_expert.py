"""Scripted expert for the composed Meta-World scene, for any order of D, O, B, W.

Each task is driven by Meta-World's own v3 scripted policy (``_desired_pos`` of
``SawyerDrawerCloseV3Policy``, ``SawyerDoorOpenV3Policy``,
``SawyerButtonPressTopdownV3Policy``, ``SawyerWindowOpenV3Policy``), fed the
per-task observation it expects (hand position, gripper, the task object's
position) built from the composed scene's observation.  Between two tasks the hand
retreats straight up to a safe height.  Each episode draws its own speed gain,
retreat height and temporally correlated action noise from a seeded generator, so
demonstrations of the same order differ.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from metaworld.policies.sawyer_button_press_topdown_v3_policy import (
    SawyerButtonPressTopdownV3Policy,
)
from metaworld.policies.sawyer_door_open_v3_policy import SawyerDoorOpenV3Policy
from metaworld.policies.sawyer_drawer_close_v3_policy import SawyerDrawerCloseV3Policy
from metaworld.policies.sawyer_window_open_v3_policy import SawyerWindowOpenV3Policy

from wldm.envs.tasks import METAWORLD

# Task id -> Meta-World v3 policy; its ``_desired_pos`` maps the parsed 39-d
# single-task observation to the hand's next waypoint.
_POLICIES = (
    SawyerDrawerCloseV3Policy,
    SawyerDoorOpenV3Policy,
    SawyerButtonPressTopdownV3Policy,
    SawyerWindowOpenV3Policy,
)
_MW_GAIN = 25.0  # the proportional gain of Meta-World's policies
_MW_OBS_DIM = 39


@dataclass(frozen=True)
class ExpertConfig:
    """Per-episode randomness of the expert.

    Attributes:
        gain_range: the proportional gain is Meta-World's (25) times a factor drawn
            uniformly from this range, once per episode.
        noise_std: std of the action noise (action units; 1 = 1 cm per step).
        noise_corr: AR(1) correlation of the noise from step to step.
        retreat_height_range: hand height (m) reached between tasks, drawn per episode.
    """

    gain_range: tuple[float, float] = (0.8, 1.2)
    noise_std: float = 0.1
    noise_corr: float = 0.8
    retreat_height_range: tuple[float, float] = (0.28, 0.36)


def single_task_observation(obs: np.ndarray, task: int) -> np.ndarray:
    """The 39-d Meta-World observation a single-task policy reads, for ``task``.

    Meta-World's policies read hand position (0:3), gripper (3) and the object
    position (4:7); the rest (quaternion, previous frame, goal) they ignore.
    """
    out = np.zeros(_MW_OBS_DIM)
    out[0:4] = obs[0:4]
    out[4:7] = obs[4 + 4 * task : 7 + 4 * task]
    return out


class MetaWorldExpert:
    """One episode's scripted expert (NumPy in, NumPy out).

    Args:
        tasks: the order to perform, e.g. ``"DOBW"`` or task ids.
        seed: seed of this episode's randomness.
        config: randomness settings.
    """

    def __init__(self, tasks: str | np.ndarray, seed: int | np.random.SeedSequence | None = None, config: ExpertConfig = ExpertConfig()):
        if isinstance(tasks, str):
            tasks = METAWORLD.parse(tasks)
        self.tasks = np.asarray(METAWORLD.parse(list(tasks)), dtype=np.int64)
        self.config = config
        rng = np.random.default_rng(seed)
        self._rng = rng
        self.gain = _MW_GAIN * rng.uniform(*config.gain_range)
        self.retreat_height = rng.uniform(*config.retreat_height_range)
        self._noise = np.zeros(3)
        self._pointer = 0  # index into tasks of the task being worked on
        self._retreating = False

    @property
    def current_task(self) -> int:
        """Task id the expert is working on (the next one while retreating; the last when done)."""
        return int(self.tasks[min(self._pointer, len(self.tasks) - 1)])

    def act(self, obs: np.ndarray, completed: np.ndarray) -> np.ndarray:
        """Action ``[4]`` float32 for the composed-scene observation ``obs`` ``[20]``.

        Args:
            obs: the env's observation.
            completed: ``[4]`` bool latched completion flags of D, O, B, W.
        """
        while self._pointer < len(self.tasks) and completed[self.tasks[self._pointer]]:
            self._pointer += 1
            self._retreating = True
        hand = obs[0:3]
        if self._pointer >= len(self.tasks):
            target = np.array([hand[0], hand[1], self.retreat_height])
        elif self._retreating and hand[2] < self.retreat_height - 0.02:
            target = np.array([hand[0], hand[1], self.retreat_height])
        else:
            self._retreating = False
            task = self.current_task
            policy = _POLICIES[task]
            parsed = policy._parse_obs(single_task_observation(obs, task))
            target = np.asarray(policy._desired_pos(parsed), dtype=np.float64)
        cfg = self.config
        self._noise = cfg.noise_corr * self._noise + np.sqrt(1 - cfg.noise_corr**2) * self._rng.normal(
            0.0, cfg.noise_std, size=3
        )
        delta = np.clip(self.gain * (target - hand), -1.0, 1.0) + self._noise
        return np.concatenate([np.clip(delta, -1.0, 1.0), [1.0]]).astype(np.float32)


class MetaWorldExpertPolicy(TensorDictModuleBase):
    """The scripted expert as a TorchRL policy: ``td -> td`` writing ``"action"`` and ``"current_task"``.

    Works on any batch shape; keeps one :class:`MetaWorldExpert` per batch element and
    starts a fresh one (with a new seed from its own generator) wherever ``"is_init"``
    is set, so it runs inside a ``Collector`` over single or batched envs made by
    :func:`wldm.envs.make_env` (which adds the ``InitTracker``).

    Reads ``"observation"``, ``"task_completed"``, ``"task_order"`` (the demanded
    order, from the env), ``"is_init"`` and, when present, ``"episode_seed"``: the
    expert of an episode is then seeded by ``(seed, episode_seed)``, so a
    demonstration is reproduced by its combination and episode seed alone.

    Args:
        seed: seed of the per-episode seeds.
        config: the expert's randomness.
    """

    in_keys = ["observation", "task_completed", "task_order", "is_init", "episode_seed"]
    out_keys = ["action", "current_task"]
    action_dim = 4

    def make_expert(self, order: np.ndarray, seed: int | np.random.SeedSequence):
        """A fresh one-episode expert for the demanded ``order`` (subclasses: other suites)."""
        return MetaWorldExpert(order, seed=seed, config=self.config)

    def __init__(self, seed: int | None = None, config=None) -> None:
        super().__init__()
        config = ExpertConfig() if config is None else config
        self._base_seed = 0 if seed is None else int(seed)
        self._seeds = np.random.default_rng(seed)
        self.config = config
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
        current = np.empty(obs.shape[0], dtype=np.int64)
        for i in range(obs.shape[0]):
            if is_init[i] or self._experts[i] is None:
                if episode_seed is not None and episode_seed[i] >= 0:
                    seed = np.random.SeedSequence([self._base_seed, int(episode_seed[i])])
                else:
                    seed = int(self._seeds.integers(2**31))
                self._experts[i] = self.make_expert(order[i], seed)
            actions[i] = self._experts[i].act(obs[i], completed[i])
            current[i] = self._experts[i].current_task
        device = tensordict.device
        tensordict.set("action", torch.as_tensor(actions, device=device).reshape(*batch, self.action_dim))
        tensordict.set("current_task", torch.as_tensor(current, device=device).reshape(batch))
        return tensordict
