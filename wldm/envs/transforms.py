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


def _scenes_of(transform: Transform) -> list:
    """The gymnasium scenes under ``transform``'s env, one per batch slot; each must offer ``render_frame``.

    The base env is a :class:`~torchrl.envs.GymWrapper` of one scene (batch ``[]``) or a
    :class:`~wldm.envs.batched.MultiTaskBatchEnv` (batch ``[n]``, ``.scenes``).
    """
    parent = transform.parent
    if parent is None:
        raise RuntimeError(f"{type(transform).__name__} must be appended to a TransformedEnv")
    base = parent.base_env
    if hasattr(base, "scenes"):
        scenes = list(base.scenes)
    elif base.batch_size.numel() <= 1 and hasattr(base, "_env"):
        scenes = [getattr(base._env, "unwrapped", base._env)]
    else:
        raise RuntimeError(
            f"{type(transform).__name__} renders the scenes it can reach: put it inside each worker "
            "(TransformedEnv per env, then ParallelEnv) or over a MultiTaskBatchEnv, not over a batched env"
        )
    for scene in scenes:
        if not hasattr(scene, "render_frame"):
            raise TypeError(f"{type(scene).__name__} has no render_frame(camera, width, height)")
    return scenes


def _reset_slots(tensordict: TensorDictBase | None, n: int) -> list[int]:
    """Batch slots (of ``n``) that a reset concerns: those flagged in ``"_reset"``, or all."""
    reset = None if tensordict is None else tensordict.get("_reset", None)
    if reset is None:
        return list(range(n))
    return reset.reshape(n).nonzero().flatten().tolist()


class RenderPixels(Transform):
    """Render the scene's current frame into ``"pixels"``: ``[*B, 3, H, W]`` uint8, upright.

    Works over one wrapped scene (batch ``[]``) and over a
    :class:`~wldm.envs.batched.MultiTaskBatchEnv` (batch ``[n]``, one frame per scene;
    a partial reset renders only the reset scenes).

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
        self._last: torch.Tensor | None = None  # [n, 3, H, W], the latest frame of each scene

    def _render(self, scene) -> torch.Tensor:
        frame = scene.render_frame(self.camera, self.width, self.height)  # [H, W, 3]
        return torch.from_numpy(frame).permute(2, 0, 1)  # [3, H, W]

    def _frames(self, td: TensorDictBase, slots: list[int] | None = None) -> torch.Tensor:
        scenes = _scenes_of(self)
        if slots is None or self._last is None or self._last.shape[0] != len(scenes):
            slots = list(range(len(scenes)))
            frames = torch.empty(len(scenes), 3, self.height, self.width, dtype=torch.uint8)
        else:
            frames = self._last.clone()
        for i in slots:
            frames[i] = self._render(scenes[i])
        self._last = frames
        return frames.reshape(*td.batch_size, 3, self.height, self.width)  # [*B, 3, H, W]

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        next_tensordict.set(self.out_keys[0], self._frames(next_tensordict))
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        slots = _reset_slots(tensordict, max(tensordict_reset.batch_size.numel(), 1))
        tensordict_reset.set(self.out_keys[0], self._frames(tensordict_reset, slots))
        return tensordict_reset

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        observation_spec[self.out_keys[0]] = Bounded(
            0, 255, shape=(*observation_spec.shape, 3, self.height, self.width), dtype=torch.uint8,
            device=observation_spec.device,
        )
        return observation_spec


Demo = tuple[torch.Tensor, torch.Tensor]


class DemoVideo(Transform):
    """Attach a demonstration video at each reset, and keep it for the whole episode.

    Over a batched base env (batch ``[n]``) every slot keeps its own demonstration,
    cursor and generator (as ``n`` separate envs built with the same arguments), and a
    partial reset changes only the reset slots.

    Args:
        demos: the pool of demonstrations, each a pair ``(frames [T, *frame], tasks [N])``
            where frames are state vectors or pixel frames and ``tasks`` the demo's task ids;
            with ``per_env=True``, one such pool per batch slot.
        num_frames: ``L``, frames sampled evenly along each demonstration.
        seed: seed of the choice of demonstration at each reset.
        sequential: cycle through ``demos`` in order instead of drawing at random.
        per_env: ``demos`` holds one pool per batch slot.
    """

    def __init__(
        self,
        demos: Sequence[Demo] | Sequence[Sequence[Demo]],
        num_frames: int = 64,
        seed: int | None = None,
        sequential: bool = False,
        per_env: bool = False,
    ) -> None:
        pools = [list(p) for p in demos] if per_env else [list(demos)]
        if len(pools) == 0 or any(len(p) == 0 for p in pools):
            raise ValueError("DemoVideo needs at least one demonstration")
        if num_frames <= 0:
            raise ValueError(f"num_frames must be positive, got {num_frames}")
        every = [d for p in pools for d in p]
        frame_shapes = {tuple(f.shape[1:]) for f, _ in every}
        dtypes = {f.dtype for f, _ in every}
        if len(frame_shapes) != 1 or len(dtypes) != 1:
            raise ValueError(f"all demo frames must share shape and dtype, got {frame_shapes}, {dtypes}")
        n_tasks = {int(torch.as_tensor(t).numel()) for _, t in every}
        if len(n_tasks) != 1:
            raise ValueError(f"all demos must have the same number of tasks, got {n_tasks}")
        super().__init__(
            in_keys=[], out_keys=[("demo", "video"), ("demo", "mask"), ("demo", "tasks")]
        )
        self.num_frames = int(num_frames)
        self.per_env = per_env
        # per pool: [(video [L, *frame], mask [L], tasks [N])]
        self._pools = [
            [(*video_from_frames(torch.as_tensor(f), self.num_frames), torch.as_tensor(t, dtype=torch.int64).reshape(-1))
             for f, t in p]
            for p in pools
        ]
        self._frame_shape = frame_shapes.pop()
        self._dtype = dtypes.pop()
        self._n_tasks = n_tasks.pop()
        self._seed = seed
        self.sequential = sequential
        self._rngs = [np.random.default_rng(seed)]
        self._next: list[int] = [0]
        self._current: list[int] | None = None
        self._batch: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None  # [n, ...] each

    @property
    def current_demo(self) -> int | list[int] | None:
        """Index (into its pool) of the demonstration of the running episode (a list over a batch)."""
        if self._current is None:
            return None
        return self._current[0] if len(self._current) == 1 and not self.per_env else list(self._current)

    def _pool(self, slot: int) -> list:
        return self._pools[slot if self.per_env else 0]

    def _slots(self, n: int) -> None:
        """Size the per-slot state for a batch of ``n`` (the first reset)."""
        if self.per_env and n != len(self._pools):
            raise ValueError(f"DemoVideo has {len(self._pools)} pools for a batch of {n}")
        while len(self._rngs) < n:
            self._rngs.append(np.random.default_rng(self._seed))
            self._next.append(0)
        if self._current is None or len(self._current) != n:
            self._current = [0] * n

    def _write(self, td: TensorDictBase) -> TensorDictBase:
        video, mask, tasks = self._batch
        batch = td.batch_size
        td.set(("demo", "video"), video.reshape(*batch, *video.shape[1:]))
        td.set(("demo", "mask"), mask.reshape(*batch, *mask.shape[1:]))
        td.set(("demo", "tasks"), tasks.reshape(*batch, *tasks.shape[1:]))
        return td

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        n = max(tensordict_reset.batch_size.numel(), 1)
        fresh = self._current is None or len(self._current) != n
        self._slots(n)
        for i in range(n) if fresh else _reset_slots(tensordict, n):
            pool = self._pool(i)
            if self.sequential:
                self._current[i] = self._next[i] % len(pool)
                self._next[i] += 1
            else:
                self._current[i] = int(self._rngs[i].integers(len(pool)))
        chosen = [self._pool(i)[c] for i, c in enumerate(self._current)]
        if n == 1:  # no copy: the demo's own tensors, with a leading slot dim
            self._batch = tuple(x.unsqueeze(0) for x in chosen[0])
        else:
            self._batch = tuple(torch.stack(xs) for xs in zip(*chosen))  # rebuilt, never written in place
        return self._write(tensordict_reset)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        if self._batch is None:
            raise RuntimeError("DemoVideo: step called before reset")
        return self._write(next_tensordict)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        device = observation_spec.device
        B, L = tuple(observation_spec.shape), self.num_frames
        if self._dtype == torch.uint8:
            video = Bounded(0, 255, shape=(*B, L, *self._frame_shape), dtype=torch.uint8, device=device)
        else:
            video = Unbounded(shape=(*B, L, *self._frame_shape), dtype=self._dtype, device=device)
        observation_spec["demo"] = Composite(
            video=video,
            mask=Categorical(2, shape=(*B, L), dtype=torch.bool, device=device),
            tasks=Unbounded(shape=(*B, self._n_tasks), dtype=torch.int64, device=device),
            shape=B,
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
