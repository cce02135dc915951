"""``MultiTaskBatchEnv``: a native TorchRL env stepping a list of multi-task scenes in one process.

``SerialEnv`` over per-scene ``GymWrapper`` + transforms pays the TorchRL
machinery (spec checks, tensordict building, transforms, stacking) once per scene
and step. This env steps the gymnasium scenes in a plain loop, writes their
outputs into preallocated numpy buffers and builds one TensorDict per batch step,
so the transforms (:func:`wldm.envs.factory.env_transforms`) run once per batch.
Keys, shapes and dtypes are those of :func:`wldm.envs.make_env` with a leading
batch dimension ``[n]``, and each slot's trajectory is bit-identical to the same
scene in a ``GymWrapper``.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase, TransformedEnv
from torchrl.envs.libs.gym import _gym_to_torchrl_spec_transform

from wldm.envs.multitask import MultiTaskEnv
from wldm.envs.registry import DEFAULT_SUITE, SuiteDefinition

INFO_KEYS = ("task_completed", "task_completion_step", "task_order", "episode_seed")


class MultiTaskBatchEnv(EnvBase):
    """``n`` gymnasium multi-task scenes as one TorchRL env of batch size ``[n]``.

    Args:
        scenes: the scenes (all of one suite: same spaces and task counts).
        device: device of the tensordicts.

    Partial resets (``"_reset"`` ``[n, 1]``, as a collector sends) reset only the
    flagged scenes; ``set_seed(s)`` resets scene ``i`` with seed ``s + i`` (as
    ``GymWrapper.set_seed`` does for one scene).
    """

    _batch_locked = True

    def __init__(self, scenes: Sequence[MultiTaskEnv], device: str | torch.device = "cpu") -> None:
        if len(scenes) == 0:
            raise ValueError("MultiTaskBatchEnv needs at least one scene")
        self.scenes = list(scenes)
        n = len(self.scenes)
        super().__init__(device=device, batch_size=torch.Size([n]))
        first = self.scenes[0]
        n_tasks, combo = first.suite.n_tasks, len(first.task_ids)
        for scene in self.scenes[1:]:
            if scene.suite.name != first.suite.name or len(scene.task_ids) != combo:
                raise ValueError("all scenes of a MultiTaskBatchEnv must be of one suite")
        obs_space, act_space = first.observation_space, first.action_space
        obs_spec = _gym_to_torchrl_spec_transform(obs_space, device=self.device)
        act_spec = _gym_to_torchrl_spec_transform(act_space, device=self.device)
        self.observation_spec = Composite(
            observation=obs_spec.expand(n, *obs_spec.shape),
            task_completed=Binary(n=n_tasks, shape=(n, n_tasks), dtype=torch.bool, device=self.device),
            task_completion_step=Unbounded(shape=(n, n_tasks), dtype=torch.int64, device=self.device),
            task_order=Unbounded(shape=(n, combo), dtype=torch.int64, device=self.device),
            episode_seed=Unbounded(shape=(n,), dtype=torch.int64, device=self.device),
            shape=(n,),
            device=self.device,
        )
        self.action_spec = act_spec.expand(n, *act_spec.shape)
        self.reward_spec = Unbounded(shape=(n, 1), dtype=torch.float32, device=self.device)
        self.full_done_spec = Composite(
            done=Categorical(2, shape=(n, 1), dtype=torch.bool, device=self.device),
            terminated=Categorical(2, shape=(n, 1), dtype=torch.bool, device=self.device),
            truncated=Categorical(2, shape=(n, 1), dtype=torch.bool, device=self.device),
            shape=(n,),
            device=self.device,
        )
        self._obs_dtype = obs_space.dtype
        self._act_dtype = act_space.dtype
        # the latest output of every scene, [n, ...] (partial resets return it for the others)
        self._obs = np.zeros((n, *obs_space.shape), dtype=obs_space.dtype)
        self._info = {
            "task_completed": np.zeros((n, n_tasks), dtype=bool),
            "task_completion_step": np.full((n, n_tasks), -1, dtype=np.int64),
            "task_order": np.zeros((n, combo), dtype=np.int64),
            "episode_seed": np.full(n, -1, dtype=np.int64),
        }

    # --------------------------------------------------------------- helpers
    def _record(self, i: int, obs: np.ndarray, info: dict) -> None:
        self._obs[i] = obs
        for key, buf in self._info.items():
            buf[i] = info[key]

    def _output(self) -> dict[str, torch.Tensor]:
        """Copies of the buffers as tensors (the buffers are reused next step)."""
        out = {"observation": torch.from_numpy(self._obs.copy())}
        for key, buf in self._info.items():
            out[key] = torch.from_numpy(buf.copy())
        return out

    # --------------------------------------------------------------- EnvBase
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        n = self.batch_size[0]
        reset = None if tensordict is None else tensordict.get("_reset", None)
        slots = range(n) if reset is None else reset.reshape(n).nonzero().flatten().tolist()
        for i in slots:
            obs, info = self.scenes[i].reset()
            self._record(i, obs, info)
        out = self._output()
        false = torch.zeros(n, 1, dtype=torch.bool)
        out.update(done=false, terminated=false.clone(), truncated=false.clone())
        return TensorDict(out, batch_size=self.batch_size, device=self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        n = self.batch_size[0]
        actions = tensordict.get("action").detach().cpu().numpy().astype(self._act_dtype, copy=False)  # [n, A]
        reward = np.empty((n, 1), dtype=np.float32)
        terminated = np.empty((n, 1), dtype=bool)
        truncated = np.empty((n, 1), dtype=bool)
        for i, scene in enumerate(self.scenes):
            obs, r, term, trunc, info = scene.step(actions[i])
            self._record(i, obs, info)
            reward[i, 0], terminated[i, 0], truncated[i, 0] = r, term, trunc
        out = self._output()
        out["reward"] = torch.from_numpy(reward)
        out["terminated"] = torch.from_numpy(terminated)
        out["truncated"] = torch.from_numpy(truncated)
        out["done"] = out["terminated"] | out["truncated"]
        return TensorDict(out, batch_size=self.batch_size, device=self.device)

    def _set_seed(self, seed: int | None) -> None:
        """Reset scene ``i`` with seed ``seed + i`` now (as ``GymWrapper.set_seed`` resets its env)."""
        if seed is not None:
            for i, scene in enumerate(self.scenes):
                self._record(i, *scene.reset(seed=int(seed) + i))

    def close(self, *, raise_if_closed: bool = True) -> None:
        for scene in self.scenes:
            scene.close()
        super().close(raise_if_closed=raise_if_closed)


def make_batched_env(
    envs: Sequence[dict],
    *,
    suite: str | SuiteDefinition = DEFAULT_SUITE,
    pixels: bool = False,
    image_size: int = 64,
    camera: str | None = None,
    max_episode_steps: int | None = None,
    demo_frames: int = 64,
    demo_seed: int | None = None,
    demo_sequential: bool = False,
    seed: int | None = None,
    device: str | torch.device = "cpu",
) -> TransformedEnv:
    """``len(envs)`` scenes of ``suite`` in one :class:`MultiTaskBatchEnv`, with :func:`make_env`'s transforms.

    Each entry of ``envs`` holds one slot's ``tasks`` and optionally its ``episode_plan``,
    ``layout`` and ``demos`` (a pool as in :func:`make_env`; give it to all slots or none).
    The other arguments are :func:`make_env`'s, shared by all slots. Slot ``i`` behaves as
    ``make_env(**envs[i], ...)`` does, batch dimension ``[n]`` in front.
    """
    from wldm.envs.factory import env_transforms, make_scene

    if len(envs) == 0:
        raise ValueError("make_batched_env needs at least one env")
    scenes = [
        make_scene(suite, e.get("tasks", "DOBW"), image_size=image_size, camera=camera,
                   max_episode_steps=max_episode_steps, layout=e.get("layout"), episode_plan=e.get("episode_plan"))
        for e in envs
    ]
    with_demos = [e.get("demos") is not None for e in envs]
    if any(with_demos) and not all(with_demos):
        raise ValueError("give demos to every slot or to none")
    base = MultiTaskBatchEnv(scenes, device=device)
    transforms = env_transforms(
        suite, pixels=pixels, image_size=image_size, camera=camera,
        demos=[e["demos"] for e in envs] if all(with_demos) else None,
        demo_frames=demo_frames, demo_seed=demo_seed, demo_sequential=demo_sequential, per_env_demos=True,
    )
    env = TransformedEnv(base, transforms)
    if seed is not None:
        env.set_seed(seed)
    return env
