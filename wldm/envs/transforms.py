"""TorchRL transforms of the multi-task envs: rendered frames, demonstration videos, success counts.

- :class:`RenderPixels` renders the current frame of the wrapped scene into
  ``"pixels"`` (``[3, H, W]`` uint8).
- :class:`DemoVideo` attaches a demonstration video at every reset as
  ``("demo", "video")`` (``[L, *frame]``, a fixed number of frames sampled along the
  demonstration), ``("demo", "mask")`` (``[L]`` bool) and ``("demo", "tasks")``.
- :class:`TaskProgress` turns the scene's latched per-task flags into the running
  ordered success count and set count of the demonstrated sequence.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import Transform

from wldm.video import video_from_frames


def _scene_of(transform: Transform):
    """The gymnasium scene under ``transform``'s env, which must offer ``render_frame``."""
    parent = transform.parent
    if parent is None:
        raise RuntimeError(f"{type(transform).__name__} must be appended to a TransformedEnv")
    base = parent.base_env
    if base.batch_size.numel() > 1 or not hasattr(base, "_env"):
        raise RuntimeError(
            f"{type(transform).__name__} renders one scene: put it inside each worker "
            "(TransformedEnv per env, then ParallelEnv), not over a batched env"
        )
    scene = getattr(base._env, "unwrapped", base._env)
    if not hasattr(scene, "render_frame"):
        raise TypeError(f"{type(scene).__name__} has no render_frame(camera, width, height)")
    return scene


class RenderPixels(Transform):
    """Render the scene's current frame into ``"pixels"``: ``[3, H, W]`` uint8, upright.

    Args:
        camera: a camera of the scene (default: the scene's own default camera).
        height, width: frame size.
        out_key: where to write the frame.
    """

    def __init__(
        self,
        camera: str | None = None,
        height: int = 64,
        width: int = 64,
        out_key: str = "pixels",
    ) -> None:
        if height <= 0 or width <= 0:
            raise ValueError(f"frame size must be positive, got {height}x{width}")
        super().__init__(in_keys=[], out_keys=[out_key])
        self.camera = camera
        self.height, self.width = int(height), int(width)

    def _frame(self) -> torch.Tensor:
        frame = _scene_of(self).render_frame(self.camera, self.width, self.height)  # [H, W, 3]
        return torch.from_numpy(frame).permute(2, 0, 1).contiguous()  # [3, H, W]

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        next_tensordict.set(self.out_keys[0], self._frame())
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        observation_spec[self.out_keys[0]] = Bounded(
            0, 255, shape=(3, self.height, self.width), dtype=torch.uint8, device=observation_spec.device
        )
        return observation_spec


class DemoVideo(Transform):
    """Attach a demonstration video at each reset, and keep it for the whole episode.

    Args:
        demos: the pool of demonstrations, each a pair ``(frames [T, *frame], tasks [N])``
            where frames are state vectors or pixel frames and ``tasks`` the demo's task ids.
        num_frames: ``L``, frames sampled evenly along each demonstration.
        seed: seed of the choice of demonstration at each reset.
        sequential: cycle through ``demos`` in order instead of drawing at random.
    """

    def __init__(
        self,
        demos: Sequence[tuple[torch.Tensor, torch.Tensor]],
        num_frames: int = 64,
        seed: int | None = None,
        sequential: bool = False,
    ) -> None:
        if len(demos) == 0:
            raise ValueError("DemoVideo needs at least one demonstration")
        if num_frames <= 0:
            raise ValueError(f"num_frames must be positive, got {num_frames}")
        frame_shapes = {tuple(f.shape[1:]) for f, _ in demos}
        dtypes = {f.dtype for f, _ in demos}
        if len(frame_shapes) != 1 or len(dtypes) != 1:
            raise ValueError(f"all demo frames must share shape and dtype, got {frame_shapes}, {dtypes}")
        n_tasks = {int(torch.as_tensor(t).numel()) for _, t in demos}
        if len(n_tasks) != 1:
            raise ValueError(f"all demos must have the same number of tasks, got {n_tasks}")
        super().__init__(
            in_keys=[], out_keys=[("demo", "video"), ("demo", "mask"), ("demo", "tasks")]
        )
        self.num_frames = int(num_frames)
        self._videos = [video_from_frames(torch.as_tensor(f), self.num_frames) for f, _ in demos]
        self._tasks = [torch.as_tensor(t, dtype=torch.int64).reshape(-1) for _, t in demos]
        self._frame_shape = frame_shapes.pop()
        self._dtype = dtypes.pop()
        self._n_tasks = n_tasks.pop()
        self._rng = np.random.default_rng(seed)
        self.sequential = sequential
        self._next = 0
        self._current: int | None = None

    @property
    def current_demo(self) -> int | None:
        """Index (into ``demos``) of the demonstration of the running episode."""
        return self._current

    def _write(self, td: TensorDictBase) -> TensorDictBase:
        video, mask = self._videos[self._current]
        td.set(("demo", "video"), video)
        td.set(("demo", "mask"), mask)
        td.set(("demo", "tasks"), self._tasks[self._current])
        return td

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        if self.sequential:
            self._current = self._next % len(self._videos)
            self._next += 1
        else:
            self._current = int(self._rng.integers(len(self._videos)))
        return self._write(tensordict_reset)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        if self._current is None:
            raise RuntimeError("DemoVideo: step called before reset")
        return self._write(next_tensordict)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        device = observation_spec.device
        L = self.num_frames
        if self._dtype == torch.uint8:
            video = Bounded(0, 255, shape=(L, *self._frame_shape), dtype=torch.uint8, device=device)
        else:
            video = Unbounded(shape=(L, *self._frame_shape), dtype=self._dtype, device=device)
        observation_spec["demo"] = Composite(
            video=video,
            mask=Categorical(2, shape=(L,), dtype=torch.bool, device=device),
            tasks=Unbounded(shape=(self._n_tasks,), dtype=torch.int64, device=device),
            device=device,
        )
        return observation_spec


def success_counts(
    completion_step: torch.Tensor, completed: torch.Tensor, demo_tasks: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Torch twin of :func:`wldm.envs.tasks.ordered_success_count` / ``set_success_count``.

    ``completion_step`` ``[*B, n_tasks]`` (negative: never), ``completed`` ``[*B, n_tasks]``,
    ``demo_tasks`` ``[*B, N]`` -> ``(ordered [*B], set [*B])`` int64, without leaving torch.
    """
    demo_tasks = demo_tasks.long()
    steps = completion_step.gather(-1, demo_tasks)  # [*B, N]
    prev = torch.cat([torch.zeros_like(steps[..., :1]), steps[..., :-1]], -1)
    in_order = (steps >= 0) & (steps >= prev)
    ordered = in_order.long().cumprod(-1).sum(-1)
    return ordered, completed.gather(-1, demo_tasks).long().sum(-1)


class TaskProgress(Transform):
    """Running ordered and set success counts of the demonstrated task sequence.

    Reads the scene's latched ``"task_completed"`` flags and
    ``"task_completion_step"`` and the demonstrated sequence (``("demo", "tasks")``
    when a :class:`DemoVideo` precedes this transform, else the env's own
    ``"task_order"``), and writes ``"success_count"`` (ordered) and ``"set_count"``.
    """

    def __init__(
        self,
        demo_tasks_key: tuple[str, str] = ("demo", "tasks"),
        fallback_tasks_key: str = "task_order",
    ) -> None:
        super().__init__(in_keys=[], out_keys=["success_count", "set_count"])
        self.demo_tasks_key = demo_tasks_key
        self.fallback_tasks_key = fallback_tasks_key

    def _counts(self, source: TensorDictBase, td: TensorDictBase) -> TensorDictBase:
        tasks = source.get(self.demo_tasks_key, None)
        if tasks is None:
            tasks = td.get(self.demo_tasks_key, None)
        if tasks is None:
            tasks = td.get(self.fallback_tasks_key)
        ordered, sets = success_counts(td.get("task_completion_step"), td.get("task_completed"), tasks)
        td.set("success_count", ordered)
        td.set("set_count", sets)
        return td

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        return self._counts(tensordict, next_tensordict)

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._counts(tensordict_reset, tensordict_reset)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        shape = observation_spec.shape
        for key in self.out_keys:
            observation_spec[key] = Unbounded(shape=shape, dtype=torch.int64, device=observation_spec.device)
        return observation_spec
