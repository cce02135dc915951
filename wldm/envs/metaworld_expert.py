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
from metaworld.policies.sawyer_button_press_topdown_v3_policy import (
    SawyerButtonPressTopdownV3Policy,
)
from metaworld.policies.sawyer_door_open_v3_policy import SawyerDoorOpenV3Policy
from metaworld.policies.sawyer_drawer_close_v3_policy import SawyerDrawerCloseV3Policy
from metaworld.policies.sawyer_window_open_v3_policy import SawyerWindowOpenV3Policy

from wldm.envs.scripted import ScriptedExpertPolicy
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
        clean_labels: label each step with the expert's action before its noise, and keep the
            executed (noisy) one beside it as ``"executed_action"`` (``False``: the label is the
            executed action). The noise is AR(1), so the previous executed action predicts most
            of an executed label's noise: a signal that no observation carries.
    """

    gain_range: tuple[float, float] = (0.8, 1.2)
    noise_std: float = 0.1
    noise_corr: float = 0.8
    retreat_height_range: tuple[float, float] = (0.28, 0.36)
    clean_labels: bool = False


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
        tasks: the order to perform, e.g. ``"DOBW"`` or task ids (one or more of the scene's four).
        seed: seed of this episode's randomness.
        config: randomness settings.
    """

    def __init__(self, tasks: str | np.ndarray, seed: int | np.random.SeedSequence | None = None, config: ExpertConfig = ExpertConfig()):
        # one or more of the scene's tasks: a suite of a few of them reuses this expert (README "Add a suite")
        ids = METAWORLD.parse(tasks if isinstance(tasks, str) else [int(t) for t in tasks], any_length=True)
        self.tasks = np.asarray(ids, dtype=np.int64)
        self.config = config
        rng = np.random.default_rng(seed)
        self._rng = rng
        self.gain = _MW_GAIN * rng.uniform(*config.gain_range)
        self.retreat_height = rng.uniform(*config.retreat_height_range)
        self._noise = np.zeros(3)
        self._pointer = 0  # index into tasks of the task being worked on
        self._retreating = False
        self.label: np.ndarray | None = None  # [4] the label of the last step (see ExpertConfig.clean_labels)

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
        clean = np.clip(self.gain * (target - hand), -1.0, 1.0)
        executed = np.concatenate([np.clip(clean + self._noise, -1.0, 1.0), [1.0]]).astype(np.float32)
        self.label = np.concatenate([clean, [1.0]]).astype(np.float32) if cfg.clean_labels else executed
        return executed


class MetaWorldExpertPolicy(ScriptedExpertPolicy):
    """The Meta-World expert as a TorchRL policy (``td -> td`` writing ``"action"`` [4] and
    ``"current_task"``): keys, seeding and per-episode resets as :class:`~wldm.envs.scripted.ScriptedExpertPolicy`.

    Args:
        seed: seed of the per-episode seeds.
        config: the expert's randomness.
    """

    action_dim = 4
    config_class = ExpertConfig

    def __init__(self, seed: int | None = None, config: ExpertConfig | None = None) -> None:
        super().__init__(seed=seed, config=config)

    @property
    def separate_labels(self) -> bool:
        return self.config.clean_labels

    def make_expert(self, order: np.ndarray, seed: int | np.random.SeedSequence) -> MetaWorldExpert:
        return MetaWorldExpert(order, seed=seed, config=self.config)
