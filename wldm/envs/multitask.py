"""Bookkeeping shared by the multi-task scenes: the demanded order, episode plans and
seeds, latched first successes, the ordered count, termination, and cached renderers.

A scene subclasses :class:`MultiTaskEnv`, sets ``suite``, implements
:meth:`task_success` and its physics, and calls :meth:`_start_episode` /
:meth:`_start_counting` in ``reset`` and :meth:`_count_step` after each physics step.
"""

from __future__ import annotations

from typing import Any, Sequence

import gymnasium as gym
import numpy as np

import wldm  # noqa: F401  (headless OpenGL before mujoco)
import mujoco
from wldm._gl import check_render_backend
from wldm.envs.tasks import Suite, ordered_success_count


class MultiTaskEnv(gym.Env):
    """Base class of ``wldm/MetaWorldMulti-v0`` and ``wldm/KitchenMulti-v0``."""

    suite: Suite
    metadata = {"render_modes": ["rgb_array"]}

    def _init_multitask(
        self,
        tasks: str,
        max_episode_steps: int,
        episode_plan: Sequence[tuple[str, int]] | None,
        render_mode: str | None,
        width: int,
        height: int,
    ) -> None:
        self.task_ids = np.asarray(self.suite.parse(tasks), dtype=np.int64)
        if max_episode_steps <= 0:
            raise ValueError(f"max_episode_steps must be positive, got {max_episode_steps}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.max_episode_steps = int(max_episode_steps)
        self.render_mode = render_mode
        self.width, self.height = int(width), int(height)
        self._plan = [(self.suite.format(self.suite.parse(c)), int(s)) for c, s in (episode_plan or [])]
        self._plan_pos = 0
        self.episode_seed = -1
        self._steps = 0
        self._ordered_count = 0
        self._completion_step = np.full(self.suite.n_tasks, -1, dtype=np.int64)
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}

    def task_success(self) -> np.ndarray:
        """``[n_tasks]`` bool: which tasks satisfy their success test right now."""
        raise NotImplementedError

    # -------------------------------------------------------------- episodes
    def _start_episode(self, seed: int | None, options: dict[str, Any] | None) -> int:
        """Seed, take the next planned episode (or draw an episode seed), apply ``options``."""
        gym.Env.reset(self, seed=seed)
        if self._plan:
            combo, self.episode_seed = self._plan[self._plan_pos % len(self._plan)]
            self._plan_pos += 1
            self.task_ids = np.asarray(self.suite.parse(combo), dtype=np.int64)
        else:
            self.episode_seed = int(self.np_random.integers(2**31 - 1))
        if options and "tasks" in options:
            self.task_ids = np.asarray(self.suite.parse(options["tasks"]), dtype=np.int64)
        return self.episode_seed

    def _start_counting(self) -> None:
        """Clear the latched successes (call once the reset state is set)."""
        self._steps = 0
        self._completion_step[:] = -1
        self._latch()
        self._ordered_count = self.ordered_success_count()

    def _latch(self) -> np.ndarray:
        newly = self.task_success() & (self._completion_step < 0)
        self._completion_step[newly] = self._steps
        return newly

    def _count_step(self) -> tuple[float, bool, bool]:
        """After a physics step: latch successes; ``(reward, terminated, truncated)``."""
        before = self._ordered_count
        self._steps += 1
        if self._latch().any():
            self._ordered_count = self.ordered_success_count()
        terminated = bool(np.all(self._completion_step[self.task_ids] >= 0))
        truncated = self._steps >= self.max_episode_steps and not terminated
        return float(self._ordered_count - before), terminated, truncated

    def ordered_success_count(self) -> int:
        """Tasks of the demanded order completed so far in that order."""
        return int(ordered_success_count(self._completion_step, self.task_ids))

    def _info(self) -> dict[str, Any]:
        return {
            "task_completed": self._completion_step >= 0,
            "task_completion_step": self._completion_step.copy(),
            "episode_seed": np.int64(self.episode_seed),
            "task_order": self.task_ids.copy(),
        }

    # ------------------------------------------------------------- rendering
    def _renderer(self, model: mujoco.MjModel, height: int, width: int) -> mujoco.Renderer:
        key = (height, width)
        if key not in self._renderers:
            check_render_backend()
            self._renderers[key] = mujoco.Renderer(model, height=height, width=width)
        return self._renderers[key]

    def _close_renderers(self) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()
