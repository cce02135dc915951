"""``wldm/MetaWorldMulti-v0``: four Meta-World tasks in one Sawyer scene, done in a given order.

Action (4-d, Meta-World's): hand displacement ``dx, dy, dz`` in [-1, 1] (scaled by
1 cm per step, applied to the mocap body) and gripper effort.  Observation (20-d,
float64)::

    [0:3]   hand position          [3]     gripper opening (0 closed .. 1 open)
    [4:7]   drawer handle position  [7]     drawer slide joint (m, -0.15 open .. 0 closed)
    [8:11]  door handle position    [11]    door hinge joint (rad, 0 closed .. -2 open)
    [12:15] button top position     [15]    button slide joint (m, 0 up .. -0.06 pressed)
    [16:19] window handle position  [19]    window slide joint (m, 0 closed .. 0.2 open)

Object positions are the points Meta-World's own v3 policies and rewards use, so
``obs[[0,1,2,3, 4+4k, 5+4k, 6+4k]]`` is what those policies read for task ``k``.

``info["task_completed"]`` is a bool array over D, O, B, W that latches a task's
first success; ``info["task_completion_step"]`` holds that step (-1 if never);
``info["task_order"]`` the demanded order and ``info["episode_seed"]`` the seed
that reproduces the episode.  The
episode terminates once every task of ``tasks`` is done and is truncated after
``max_episode_steps``.  The reward is 1 for each task completed in the demanded
order (the increase of the ordered success count).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import gymnasium as gym
import numpy as np

import wldm  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
import mujoco
from wldm.envs.multitask import MultiTaskEnv

from wldm.envs.metaworld_scene import HAND_HIGH, HAND_INIT, HAND_LOW, SceneLayout, build_model
from wldm.envs.tasks import METAWORLD

OBS_DIM = 20
N_TASKS = METAWORLD.n_tasks
DEFAULT_MAX_EPISODE_STEPS = 1000
DEFAULT_CAMERA = "wldm_front"


@dataclass(frozen=True)
class TaskJoint:
    """A task's joint, its value at reset and the joint value at which it counts as done."""

    joint: str
    initial: float
    done_end: float  # the end of the joint range that satisfies the task


TASK_JOINTS = (
    TaskJoint("goal_slidey", -0.15, 0.0),  # D: drawer starts pulled out
    TaskJoint("doorjoint", 0.0, -2.0),  # O
    TaskJoint("btnbox_joint", 0.0, -0.1),  # B: pressed past its soft limit, as in Meta-World
    TaskJoint("window_slide", 0.0, 0.2),  # W
)


def _metaworld_success(model: mujoco.MjModel, data: mujoco.MjData, task: int) -> bool:
    """Meta-World v3's own success test for ``task``, from body/site positions.

    Mirrors ``SawyerDrawerCloseEnvV3``, ``SawyerDoorEnvV3``,
    ``SawyerButtonPressTopdownEnvV3`` and ``SawyerWindowOpenEnvV3`` ``evaluate_state``.
    Used to calibrate the joint thresholds (and by the tests), not per step.
    """
    if task == 0:
        obj = data.body("drawer_link").xpos + np.array([0.0, -0.16, 0.05])
        target = model.body("drawer").pos + np.array([0.0, -0.16, 0.09])
        return bool(np.linalg.norm(obj - target) <= 0.04 + 0.015)
    if task == 1:
        target_x = model.body("door").pos[0] - 0.3
        return bool(abs(data.geom("handle").xpos[0] - target_x) <= 0.08)
    if task == 2:
        obj_z = data.body("button").xpos[2] + 0.193
        return bool(abs(data.site("hole").xpos[2] - obj_z) <= 0.024)
    if task == 3:
        target_x = model.body("window").pos[0] + 0.2
        return bool(abs(data.site("handleOpenStart").xpos[0] - target_x) <= 0.05)
    raise ValueError(f"task id {task} outside [0, {N_TASKS})")


def calibrate_success_thresholds(model: mujoco.MjModel) -> np.ndarray:
    """Joint value of each task at which Meta-World's success test first holds.

    Walks each task joint from its reset value toward the done end of its range on a
    scratch ``MjData`` and bisects the first crossing.  (The door's test is a band
    of angles; since a task counts from its first success and the joint moves
    continuously, passing the band's near edge is the same event.)
    Returns ``[N_TASKS]`` float64 thresholds.
    """
    data = mujoco.MjData(model)
    thresholds = np.empty(N_TASKS)
    for task, tj in enumerate(TASK_JOINTS):
        adr = model.joint(tj.joint).qposadr[0]

        def ok(q: float) -> bool:
            data.qpos[:] = model.qpos0
            data.qpos[adr] = q
            mujoco.mj_kinematics(model, data)
            return _metaworld_success(model, data, task)

        grid = np.linspace(tj.initial, tj.done_end, 401)
        hits = [i for i, q in enumerate(grid) if ok(q)]
        if not hits or hits[0] == 0:
            raise RuntimeError(f"task {task}: no success crossing along joint {tj.joint!r}")
        lo, hi = grid[hits[0] - 1], grid[hits[0]]  # ok(lo) is False, ok(hi) is True
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if ok(mid) else (mid, hi)
        thresholds[task] = hi
    return thresholds


class MetaWorldMultiEnv(MultiTaskEnv):
    """Drawer, door, button and window in one Sawyer scene; the tasks in a given order.

    Args:
        tasks: the demanded order, e.g. ``"DOBW"`` (all four letters of ``DOBW``).
        max_episode_steps: step budget before truncation.
        layout: object placement and reset jitter.
        frame_skip: MuJoCo steps per env step (Meta-World: 5, i.e. 12.5 ms).
        render_mode: ``"rgb_array"`` to enable :meth:`render`.
        camera: camera for :meth:`render` (``"wldm_front"`` shows the whole table;
            Meta-World's ``corner*`` cameras work too, returned upright).
        width, height: rendered frame size.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 80}
    suite = METAWORLD

    def __init__(
        self,
        tasks: str = "DOBW",
        max_episode_steps: int = DEFAULT_MAX_EPISODE_STEPS,
        layout: SceneLayout = SceneLayout(),
        frame_skip: int = 5,
        render_mode: str | None = None,
        camera: str = DEFAULT_CAMERA,
        width: int = 64,
        height: int = 64,
        episode_plan: Sequence[tuple[str, int]] | None = None,
    ) -> None:
        self._init_multitask(tasks, max_episode_steps, episode_plan, render_mode, width, height)
        self.layout = layout
        self.frame_skip = int(frame_skip)
        self.camera = camera

        self.model = build_model(layout)
        self.data = mujoco.MjData(self.model)
        self._nominal = layout.nominal()
        self._body_ids = {name: self.model.body(name).id for name in self._nominal}
        self._task_qpos = np.array([self.model.joint(t.joint).qposadr[0] for t in TASK_JOINTS])
        self._task_qvel = np.array([self.model.joint(t.joint).dofadr[0] for t in TASK_JOINTS])
        self._thresholds = calibrate_success_thresholds(self.model)
        self._done_sign = np.sign([t.done_end - t.initial for t in TASK_JOINTS])
        self._mocap_id = self.model.body_mocapid[self.model.body("mocap").id]
        self._hand_id = self.model.body("hand").id
        self._claw_ids = (self.model.body("rightclaw").id, self.model.body("leftclaw").id)
        self._drawer_link = self.model.body("drawer_link").id
        self._door_handle = self.model.geom("handle").id
        self._button = self.model.body("button").id
        self._window_handle = self.model.site("handleOpenStart").id
        self._object_of_body = self._object_roots()
        self._scene_option = mujoco.MjvOption()
        # Fast offscreen defaults: no shadows (also off in the model), no reflections.
        self._scene_option.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        self._scene_option.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False

        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(OBS_DIM,), dtype=np.float64)

    # ------------------------------------------------------------------ state
    @property
    def success_thresholds(self) -> np.ndarray:
        """``[4]`` joint values at which D, O, B, W count as done (Meta-World's thresholds)."""
        return self._thresholds.copy()

    def task_joint_positions(self) -> np.ndarray:
        """``[4]`` current joint values of the drawer, door, button and window."""
        return self.data.qpos[self._task_qpos].copy()

    def task_success(self) -> np.ndarray:
        """``[4]`` bool: which tasks satisfy their success threshold right now."""
        q = self.data.qpos[self._task_qpos]
        return self._done_sign * (q - self._thresholds) >= 0.0

    def _observation(self) -> np.ndarray:
        d = self.data
        hand = d.xpos[self._hand_id]
        claws = d.xpos[list(self._claw_ids)]
        gripper = np.clip(np.linalg.norm(claws[0] - claws[1]) / 0.1, 0.0, 1.0)
        q = d.qpos[self._task_qpos]
        return np.concatenate(
            [
                hand,
                [gripper],
                d.xpos[self._drawer_link] + (0.0, -0.16, 0.05),
                q[0:1],
                d.geom_xpos[self._door_handle],
                q[1:2],
                d.xpos[self._button] + (0.0, 0.0, 0.193),
                q[2:3],
                d.site_xpos[self._window_handle],
                q[3:4],
            ]
        )

    # -------------------------------------------------------------- gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset with fresh object offsets.

        Every episode draws an ``episode_seed`` (from the env's generator, seeded by
        ``seed``; or from the episode plan) that alone fixes its object offsets, and
        reports it in ``info["episode_seed"]``: ``episode_plan=[(combo, seed)]``
        reproduces the episode.  ``options={"tasks": "ODWB"}`` changes the demanded
        order for this and later episodes.
        """
        rng = np.random.default_rng(self._start_episode(seed, options))
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        j = self.layout.jitter
        for name, pos in self._nominal.items():
            offset = np.zeros(3)
            offset[:2] = rng.uniform(-j, j, size=2)
            m.body_pos[self._body_ids[name]] = pos + offset
        d.qpos[self._task_qpos] = [t.initial for t in TASK_JOINTS]
        d.qvel[self._task_qvel] = 0.0
        d.mocap_pos[self._mocap_id] = HAND_INIT
        d.mocap_quat[self._mocap_id] = (1.0, 0.0, 1.0, 0.0)
        mujoco.mj_forward(m, d)
        d.ctrl[:] = (-1.0, 1.0)
        for _ in range(50):  # settle the arm under the mocap weld, as Meta-World does
            mujoco.mj_step(m, d, nstep=self.frame_skip)
        mujoco.mj_kinematics(m, d)
        self._start_counting()
        return self._observation(), self._info()

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        action = np.clip(np.asarray(action, dtype=np.float64).reshape(4), -1.0, 1.0)
        m, d = self.model, self.data
        d.mocap_pos[self._mocap_id] = np.clip(
            d.mocap_pos[self._mocap_id] + action[:3] * 0.01, HAND_LOW, HAND_HIGH
        )
        d.mocap_quat[self._mocap_id] = (1.0, 0.0, 1.0, 0.0)
        d.ctrl[:] = (action[3], -action[3])
        mujoco.mj_step(m, d, nstep=self.frame_skip)
        mujoco.mj_kinematics(m, d)
        reward, terminated, truncated = self._count_step()
        return self._observation(), reward, terminated, truncated, self._info()

    def _object_roots(self) -> np.ndarray:
        """``[nbody]`` index of the task object (0..3) each body belongs to, or -1."""
        roots = np.full(self.model.nbody, -1, dtype=np.int64)
        for task, name in enumerate(("drawer", "door", "box", "window")):
            root = self.model.body(name).id
            for b in range(self.model.nbody):
                p = b
                while p not in (0, root):
                    p = self.model.body_parentid[p]
                if p == root:
                    roots[b] = task
        return roots

    def object_contacts(self) -> list[tuple[int, int]]:
        """Pairs of distinct task objects (task ids) in contact right now.

        Empty throughout a sound episode: no task's motion touches another object.
        """
        d, m = self.data, self.model
        pairs = set()
        for c in d.contact[: d.ncon]:
            a = self._object_of_body[m.geom_bodyid[c.geom1]]
            b = self._object_of_body[m.geom_bodyid[c.geom2]]
            if a >= 0 and b >= 0 and a != b:
                pairs.add((int(min(a, b)), int(max(a, b))))
        return sorted(pairs)

    # ------------------------------------------------------------ rendering
    def render_frame(
        self, camera: str | None = None, width: int | None = None, height: int | None = None
    ) -> np.ndarray:
        """The current frame, ``[H, W, 3]`` uint8, upright, from ``camera``."""
        camera = self.camera if camera is None else camera
        width = self.width if width is None else int(width)
        height = self.height if height is None else int(height)
        renderer = self._renderer(self.model, height, width)
        renderer.update_scene(self.data, camera=camera, scene_option=self._scene_option)
        frame = renderer.render()
        if camera.startswith("corner"):
            # Meta-World's corner cameras look at the table upside down.
            frame = frame[::-1, ::-1]
        return np.ascontiguousarray(frame)

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        return self.render_frame()

    def close(self) -> None:
        self._close_renderers()
