"""``make_env``: the TorchRL env of a suite, with the project's transforms."""

from __future__ import annotations

import inspect
from typing import Sequence

import torch
from torchrl.data import Binary, Composite, Unbounded
from torchrl.envs import Compose, DoubleToFloat, InitTracker, TransformedEnv
from torchrl.envs.gym_like import default_info_dict_reader
from torchrl.envs.libs.gym import GymWrapper

from wldm.envs.metaworld_scene import SceneLayout
from wldm.envs.multitask import MultiTaskEnv
from wldm.envs.registry import DEFAULT_SUITE, SuiteDefinition, suite_definition
from wldm.envs.transforms import DemoVideo, RenderPixels, TaskProgress


def _info_reader(n_tasks: int, combo_length: int) -> default_info_dict_reader:
    spec = Composite(
        task_completed=Binary(n=n_tasks, shape=(n_tasks,), dtype=torch.bool),
        task_completion_step=Unbounded(shape=(n_tasks,), dtype=torch.int64),
        task_order=Unbounded(shape=(combo_length,), dtype=torch.int64),
        episode_seed=Unbounded(shape=(), dtype=torch.int64),
        shape=(),
    )
    return default_info_dict_reader(list(spec.keys()), spec=spec)


def make_scene(
    suite: str | SuiteDefinition = DEFAULT_SUITE,
    tasks: str = "DOBW",
    *,
    image_size: int = 64,
    camera: str | None = None,
    max_episode_steps: int | None = None,
    layout: SceneLayout | None = None,
    episode_plan: Sequence[tuple[str, int]] | None = None,
) -> MultiTaskEnv:
    """The gymnasium scene of one task combination of ``suite`` (arguments as :func:`make_env`)."""
    definition = suite_definition(suite)
    definition.tasks.parse(tasks)
    scene = definition.scene_class()
    kwargs = dict(tasks=tasks, max_episode_steps=max_episode_steps or definition.max_episode_steps,
                  width=image_size, height=image_size, episode_plan=episode_plan)
    if (camera or definition.camera) is not None:
        kwargs["camera"] = camera or definition.camera
    if layout is not None:
        if "layout" not in inspect.signature(scene).parameters:
            raise ValueError(f"layout applies to scenes that take one (Meta-World's), not to {definition.name}'s")
        kwargs["layout"] = layout
    return scene(**kwargs)


def env_transforms(
    suite: str | SuiteDefinition,
    *,
    pixels: bool = False,
    image_size: int = 64,
    camera: str | None = None,
    demos=None,
    demo_frames: int = 64,
    demo_seed: int | None = None,
    demo_sequential: bool = False,
    per_env_demos: bool = False,
) -> Compose:
    """The project's transforms over a base env (a :class:`GymWrapper` or a :class:`MultiTaskBatchEnv`).

    ``per_env_demos``: ``demos`` holds one pool per batch slot (see :class:`DemoVideo`).
    """
    transforms = [InitTracker(), DoubleToFloat(in_keys=["observation"])]
    if pixels:
        camera = camera or suite_definition(suite).camera
        transforms.append(RenderPixels(camera=camera, height=image_size, width=image_size))
    if demos is not None:
        transforms.append(
            DemoVideo(demos, num_frames=demo_frames, seed=demo_seed, sequential=demo_sequential, per_env=per_env_demos)
        )
    transforms.append(TaskProgress())
    return Compose(*transforms)


def make_env(
    suite: str | SuiteDefinition = DEFAULT_SUITE,
    tasks: str = "DOBW",
    *,
    pixels: bool = False,
    image_size: int = 64,
    camera: str | None = None,
    seed: int | None = None,
    max_episode_steps: int | None = None,
    demos: Sequence[tuple[torch.Tensor, torch.Tensor]] | None = None,
    demo_frames: int = 64,
    demo_seed: int | None = None,
    demo_sequential: bool = False,
    layout: SceneLayout | None = None,
    episode_plan: Sequence[tuple[str, int]] | None = None,
    device: str | torch.device = "cpu",
) -> TransformedEnv:
    """A TorchRL env of one task combination of ``suite``.

    Keys: ``"observation"`` (float32), ``"episode_seed"`` (reproduces the episode), ``"task_completed"`` / ``"task_completion_step"``
    (latched per-task success), ``"task_order"`` (the demanded combination, for
    experts and metrics; never a policy input), ``"success_count"`` / ``"set_count"``
    (from :class:`TaskProgress`), ``"is_init"``, and optionally ``"pixels"``
    (``[3, image_size, image_size]`` uint8) and ``("demo", ...)``.

    Args:
        suite: a registered suite's name (``"metaworld"``, ``"kitchen"``: Franka Kitchen), or its
            :class:`~wldm.envs.registry.SuiteDefinition` (what worker processes are given, so that they
            import a user's suite module by unpickling it).
        tasks: the combination, e.g. ``"DOBW"``.
        pixels: render a frame into ``"pixels"`` at every step.
        image_size: side of the rendered frame.
        camera: render camera (default: the suite's, ``"wldm_front"`` for Meta-World).
        seed: seed of the object jitter (``env.set_seed``).
        max_episode_steps: step budget (default: the suite's, 1000 for Meta-World).
        demos: if given, a :class:`DemoVideo` attaches one of them at every reset.
        demo_frames: frames per demonstration video.
        demo_seed: seed of the choice of demonstration.
        demo_sequential: take the demonstrations in order, one per reset (aligned
            with ``episode_plan``), instead of at random.
        layout: object placement of the Meta-World scene.
        episode_plan: ``[(combo, episode_seed), ...]`` run one per reset, cycling
            (``tasks`` is then only the first episode's combination).
        device: device of the tensordicts.
    """
    spec = suite_definition(suite).tasks
    scene = make_scene(suite, tasks, image_size=image_size, camera=camera, max_episode_steps=max_episode_steps,
                       layout=layout, episode_plan=episode_plan)
    base = GymWrapper(scene, device=device)
    base.set_info_dict_reader(_info_reader(spec.n_tasks, spec.combo_length))
    env = TransformedEnv(
        base,
        env_transforms(suite, pixels=pixels, image_size=image_size, camera=camera, demos=demos,
                       demo_frames=demo_frames, demo_seed=demo_seed, demo_sequential=demo_sequential),
    )
    if seed is not None:
        env.set_seed(seed)
    return env
