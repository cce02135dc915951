"""``wldm/KitchenMulti-v0``: Franka Kitchen (gymnasium-robotics ``FrankaKitchen-v1``) with ordered task combinations.

A combination is four of the seven tasks in the canonical order M<K<B<T<L<S<H
(``tasks="MKBT"``).  The wrapped env tracks all seven tasks, never removes or
terminates on them itself; this wrapper latches each task's first success (object
joints within 0.3, L2, of the goal: gymnasium-robotics' own test, on the true
state), records its step, and terminates once the demanded tasks are done.

Observation: the 59-d state (robot qpos 9, qvel 9, object qpos 21, object qvel 20).
Action: 9 joint velocities in [-1, 1].  ``info`` carries ``task_completed`` /
``task_completion_step`` over the 7 tasks, ``task_order`` and ``episode_seed``, as
the Meta-World env does, so the same TorchRL transforms apply.

The scripted expert is :mod:`wldm.envs.kitchen_expert`.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

import wldm  # noqa: F401  (headless OpenGL before mujoco)
import mujoco
from wldm.envs.multitask import MultiTaskEnv
from wldm.envs.tasks import KITCHEN

DEFAULT_MAX_EPISODE_STEPS = 500  # FrankaKitchen-v1 gives 280; our scripted expert needs 378 on average (p95 428)
OBS_DIM = 59
CAMERA = {"distance": 2.2, "azimuth": 70.0, "elevation": -35.0, "lookat": (-0.2, 0.5, 2.0)}  # the env's default view


class KitchenMultiEnv(MultiTaskEnv):
    """Four Franka Kitchen tasks in canonical order; see the module docstring."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 12}
    suite = KITCHEN

    def __init__(
        self,
        tasks: str = "MKBT",
        max_episode_steps: int = DEFAULT_MAX_EPISODE_STEPS,
        render_mode: str | None = None,
        width: int = 64,
        height: int = 64,
        episode_plan: list[tuple[str, int]] | None = None,
        camera: str | None = None,
    ) -> None:
        import gymnasium_robotics  # noqa: F401  (registers FrankaKitchen-v1)
        from gymnasium_robotics.envs.franka_kitchen.kitchen_env import (
            BONUS_THRESH,
            OBS_ELEMENT_GOALS,
            OBS_ELEMENT_INDICES,
            KitchenEnv,
        )

        self._init_multitask(tasks, max_episode_steps, episode_plan, render_mode, width, height)
        self._env = KitchenEnv(
            tasks_to_complete=list(KITCHEN.task_names),
            terminate_on_tasks_completed=False,
            remove_task_when_completed=False,
        )
        self.model, self.data = self._env.model, self._env.data
        self._indices = [np.asarray(OBS_ELEMENT_INDICES[n]) for n in KITCHEN.task_names]
        self._goals = [np.asarray(OBS_ELEMENT_GOALS[n]) for n in KITCHEN.task_names]
        self._threshold = float(BONUS_THRESH)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(9,), dtype=np.float32)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(OBS_DIM,), dtype=np.float64)
        self._scene_option = mujoco.MjvOption()
        self._scene_option.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        self._scene_option.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        self.model.vis.quality.shadowsize = 0
        self.model.vis.quality.offsamples = 0

    def task_distances(self) -> np.ndarray:
        """``[7]`` L2 distance of each task's object joints to their goal (true state)."""
        q = self.data.qpos
        return np.array([np.linalg.norm(q[i] - g) for i, g in zip(self._indices, self._goals)])

    def task_success(self) -> np.ndarray:
        """``[7]`` bool: tasks within the success threshold right now."""
        return self.task_distances() < self._threshold

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, _ = self._env.reset(seed=self._start_episode(seed, options))
        self._start_counting()
        return np.asarray(obs["observation"], dtype=np.float64), self._info()

    def step(self, action: np.ndarray):
        obs, _, _, _, _ = self._env.step(np.clip(np.asarray(action, dtype=np.float64).reshape(9), -1.0, 1.0))
        reward, terminated, truncated = self._count_step()
        return np.asarray(obs["observation"], dtype=np.float64), reward, terminated, truncated, self._info()

    def render_frame(self, camera: str | None = None, width: int | None = None, height: int | None = None) -> np.ndarray:
        """``[H, W, 3]`` uint8 from the env's default viewpoint (fast settings: no shadows, no multisampling)."""
        width = self.width if width is None else int(width)
        height = self.height if height is None else int(height)
        renderer = self._renderer(self.model, height, width)
        cam = mujoco.MjvCamera()
        cam.distance, cam.azimuth, cam.elevation = CAMERA["distance"], CAMERA["azimuth"], CAMERA["elevation"]
        cam.lookat[:] = CAMERA["lookat"]
        renderer.update_scene(self.data, camera=cam, scene_option=self._scene_option)
        return np.ascontiguousarray(renderer.render())

    def render(self):
        return self.render_frame() if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        self._close_renderers()
        self._env.close()
