"""Scripted expert for the seven Franka Kitchen tasks, chained for any combination.

Each task is a phase machine written as a generator that yields one end-effector
command (position, rotation, gripper, speed) per env step, computed afresh from the
kinematics of the current observation, so every phase runs in closed loop:

- microwave (M), hinge cabinet (H): approach the handle near the door's normal,
  grasp it, and swing it about the door's hinge; the hand turns by only a fraction
  of the door's rotation, so the handle comes to press on the finger nearer the
  hinge instead of slipping out of a friction pinch;
- bottom / top burner (B, T): grasp the knob's grip bar from the front (aligned
  sideways before moving in) and twist it about its axis with the wrist;
- kettle (K): grasp the handle with vertical fingers, lift, carry it onto the top-left
  burner, lower, release;
- light switch (L), slide cabinet (S): push the lever / handle sideways with the
  closed fingers, the target leading the object along its joint.

Articulations track the object (the grasp is kept fixed in the moving part's frame
and the part's pose is advanced along its joint) or, for twists, the hand; they aim
past the success threshold towards the goal, then release and back off along the
approach direction.  Between tasks the arm homes in joint space towards the env's
initial pose, from which every task's motion works, and passes via points in front
of the panel.  The module constants below are the tuned geometry.
Each episode draws its speed, waypoint offsets, articulation aims and a slowly
varying action noise from a seeded generator (see :class:`KitchenExpertConfig`).

Labels and perturbations (DART, Laskey et al. 2017): the action executed in the env
carries the episode's noise (transit targets and, with ``dart_std``, a perturbation of
the hand's velocity), while :attr:`KitchenExpert.label` is the clean action the expert
computes from the state it is in. A learner sees only the state, so the noise itself is
unpredictable and is left out of the label; the states it drives the arm into, from which
the expert recovers, are what a learner's own errors lead to.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Iterator

import numpy as np

from wldm.envs.kitchen_control import (
    ARM_DOF,
    FRONT,
    REST_POSTURE,
    KitchenKinematics,
    PoseController,
    orientation_error,
    rotation,
)
from wldm.envs.scripted import ScriptedExpertPolicy
from wldm.envs.tasks import KITCHEN

OPEN, CLOSED = 1.0, -1.0
_Z = np.array([0.0, 0.0, 1.0])
_Y = np.array([0.0, 1.0, 0.0])
# Kettle goal (gymnasium-robotics OBS_ELEMENT_GOALS["kettle"]): on the top-left burner.
KETTLE_GOAL = np.array([-0.23, 0.75, 1.62])
BOTTOM_KNOB_PITCH = -0.3  # rad about the finger axis: keeps wrist joint 6 off its limit at the low knob
HOME_STEP = 0.09  # rad per step of the joint-space homing between tasks
HOME_TOL = 0.25  # homing stops within this many rad of the initial pose on every joint
TRANSIT_Y = 0.5  # hand depth (m) of the via point between tasks near the panel
# Doors: approach angle off the normal (rad), hand turn as a fraction of the door's, lead of the target (rad).
MICROWAVE_ANGLE = 0.35
MICROWAVE_TURN = 0.3
MICROWAVE_VIA = np.array([-0.06, -0.28, 0.05])  # detour left of and in front of the kettle, from the pre-grasp
HINGE_ANGLE = 0.0
DOOR_LEAD = 0.2
HINGE_TURN = 0.4
STALL_RAD = 0.01  # arm motion (rad, norm over the 7 joints) in one step below which a reach counts as stalled


@dataclass(frozen=True)
class KitchenExpertConfig:
    """Per-episode randomness of the Kitchen expert, and where it approaches the doors.

    Attributes:
        speed_range: factor on the controller's speed limits, drawn per episode.
        offset_std: std (m) of per-episode offsets of grasp and pre-grasp points.
        aim_jitter: half-width of the uniform jitter of articulation aims (fraction of the motion).
        noise_std: std (m) of the slowly varying noise added to position targets (transit moves).
        noise_corr: AR(1) correlation of that noise from step to step.
        dart_std: std (m per step) of the perturbation of the hand's velocity added to the
            executed command (DART), through the arm's Jacobian: the hand is pushed off its path
            without turning, and the arm's posture (its null space) is left alone; the gripper is
            never perturbed.
        dart_corr: AR(1) correlation of that perturbation from step to step.
        dart_scope: ``"free"``: perturb only free-space moves (transits, coarse reaches, homing), where
            the expert recovers before it touches anything; ``"all"``: every step, grasps and
            articulations included.
        dart_fade: distances (m) between which the perturbation fades in linearly, measured from
            the hand to the nearer of the free-space move's target and the last place the hand was
            unperturbed (the object it just left): none nearer than the first (a perturbed hand
            knocks the doors, knobs and kettle it is near), in full beyond the second.
        posture_dart_std: std (rad per step) of a perturbation of the arm's posture added to the executed
            command on every step: a joint step projected into the null space of the hand's Jacobian, so
            the hand's pose does not move (to first order) while the elbow wanders off the expert's
            posture; the clean label carries the controller's pull back towards the rest posture. It
            covers postures a learner's imprecise fit drifts into (its joints leave the demonstrations
            while its hand stays within centimetres of them). 0: off (results/notes/kitchen.md gives what
            other values did).
        posture_dart_corr: AR(1) correlation of that perturbation from step to step.
        clean_labels: label each step with the expert's action without noise (``False``: the
            executed, noisy action).
        microwave_pregrasp: range (m) of the microwave's pre-grasp distance from its handle, drawn
            per episode. Beyond about 8 cm the arm meets its shoulder and wrist limits and stops short,
            and the expert pushes on with a still arm: a wait the state does not show, which a learner
            copies as a stall.
        hinge_grasp_tol: how close (m) the hand comes to the hinge cabinet's handle before it closes
            the fingers. Too tight a tolerance makes the hand creep the last millimetre at a fraction of
            a millimetre per step, the same hidden wait.
        door_settle: at the doors' pre-grasp, slow down and settle within 6 mm before turning in to
            the handle (``False``: turn in once within 3 cm, without slowing; when to turn in then
            no longer hangs on millimetres of a per-episode point).
        light_aim: the light switch lever's aim (rad, from 0), pushed at full lead. The task is done
            past about -0.39; the articulation stops within 0.02 rad of the aim (jittered by ``aim_jitter``),
            so an aim nearer than -0.45 could stop short of it. A far aim with a lead that shrinks near it
            makes the lever creep after the task is done, the arm nearly still: a push that a learner
            copies where it moves nothing.
    """

    speed_range: tuple[float, float] = (0.85, 1.1)
    offset_std: float = 0.003
    aim_jitter: float = 0.05
    noise_std: float = 0.004
    noise_corr: float = 0.9
    dart_std: float = 0.0
    dart_corr: float = 0.8
    dart_scope: str = "free"
    dart_fade: tuple[float, float] = (0.05, 0.15)
    posture_dart_std: float = 0.0
    posture_dart_corr: float = 0.9
    microwave_pregrasp: tuple[float, float] = (0.05, 0.07)
    hinge_grasp_tol: float = 0.01
    door_settle: bool = True
    light_aim: float = -0.5

    def __post_init__(self) -> None:
        if self.dart_scope not in ("free", "all"):
            raise ValueError(f"dart_scope must be 'free' or 'all', got {self.dart_scope!r}")
        if self.dart_std < 0 or not 0 <= self.dart_corr < 1:
            raise ValueError(f"dart_std must be >= 0 and dart_corr in [0, 1), got {self.dart_std}, {self.dart_corr}")
        if self.posture_dart_std < 0 or not 0 <= self.posture_dart_corr < 1:
            raise ValueError(f"posture_dart_std must be >= 0 and posture_dart_corr in [0, 1), got "
                             f"{self.posture_dart_std}, {self.posture_dart_corr}")
        lo, hi = self.microwave_pregrasp
        if not 0 < lo <= hi:
            raise ValueError(f"microwave_pregrasp must be (low, high) distances with 0 < low <= high, got "
                             f"{self.microwave_pregrasp}")
        if self.hinge_grasp_tol <= 0:
            raise ValueError(f"hinge_grasp_tol must be > 0 (m), got {self.hinge_grasp_tol}")
        if not -0.7 <= self.light_aim <= -0.45:
            raise ValueError(f"light_aim must be in [-0.7, -0.45] rad (the task is done past about -0.39, "
                             f"the lever ends near -0.7), got {self.light_aim}")
    clean_labels: bool = True


@dataclass
class Command:
    """One step's end-effector command."""

    pos: np.ndarray
    rot: np.ndarray
    grip: float
    speed: float = 1.0
    free_axis: int | None = None  # hand axis left free to rotate about
    noisy: bool = False  # add the episode's action noise (transit moves only)
    perturb: bool = False  # a free-space move that DART may perturb (approaches, transits; not leaving an object)
    joints: np.ndarray | None = None  # joint-space target [7] instead of the pose (homing)


class KitchenExpert:
    """One episode's scripted expert (observation in, action out).

    Args:
        tasks: the combination to perform in order, e.g. ``"MKBT"`` or task ids.
        seed: seed of this episode's randomness.
        config: randomness settings.
    """

    def __init__(
        self,
        tasks: str | np.ndarray,
        seed: int | np.random.SeedSequence | None = None,
        config: KitchenExpertConfig = KitchenExpertConfig(),
    ) -> None:
        ids = KITCHEN.parse(tasks if isinstance(tasks, str) else [int(t) for t in tasks], any_length=True)
        self.tasks = np.asarray(ids, dtype=np.int64)
        self.config = config
        sequence = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        self._rng = np.random.default_rng(sequence)
        # the perturbation's own stream: the episode's plan does not depend on dart_std
        self._dart_rng = np.random.default_rng(
            np.random.SeedSequence(sequence.entropy, spawn_key=(*sequence.spawn_key, 1)))
        self._dart = np.zeros(3)
        self._posture_rng = np.random.default_rng(
            np.random.SeedSequence(sequence.entropy, spawn_key=(*sequence.spawn_key, 2)))
        self._posture = np.zeros(ARM_DOF)
        self._left_at: np.ndarray | None = None  # [3] where the hand last moved unperturbed
        self.label: np.ndarray | None = None  # [9] the clean action of the last step (see the module doc)
        self.speed = float(self._rng.uniform(*config.speed_range))
        self.kin = KitchenKinematics()
        self.controller = PoseController()
        self._noise = np.zeros(3)
        self._pointer = 0
        self._plan: Iterator[Command] | None = None
        self._last: Command | None = None
        self.phase = ""  # name of the current motion, for tracing
        # [n_tasks] by position in the order: reach steps after which the arm had moved less than STALL_RAD,
        # waits for a no-progress count that the observation does not show
        self.stalled_steps = np.zeros(len(self.tasks), dtype=np.int64)
        self._stall_probe: tuple[np.ndarray, int] | None = None  # (arm q, task position) of the last reach step

    @property
    def current_task(self) -> int:
        """Task id being worked on (the last one once all are done)."""
        return int(self.tasks[min(self._pointer, len(self.tasks) - 1)])

    # ------------------------------------------------------------------ acting
    def act(self, obs: np.ndarray, completed: np.ndarray) -> np.ndarray:
        """The action ``[9]`` float32 to execute for the 59-d observation ``obs`` (noise included);
        its label is then :attr:`label`.

        Args:
            obs: the env's observation.
            completed: ``[7]`` bool latched completion flags (M, K, B, T, L, S, H).
        """
        self.kin.update(np.asarray(obs, dtype=np.float64))
        if self._stall_probe is not None:
            q, position = self._stall_probe
            self.stalled_steps[position] += np.linalg.norm(self.kin.arm_q - q) < STALL_RAD
        command = None
        while command is None:
            if self._plan is None:
                if self._pointer >= len(self.tasks):
                    pos, rot = self.kin.ee_pose()
                    command = self._last or Command(pos, rot, OPEN)
                    break
                self._plan = self._task_plan(int(self.tasks[self._pointer]))
            command = next(self._plan, None)
            if command is None:  # the task's motion is over: on to the next task
                self._plan = None
                self._pointer += 1
        self._last = command
        # a reach whose step leaves the arm still (blocked, or creeping): counted at the next step, for the check
        moving_on = self.phase == "reach" and self._pointer < len(self.tasks)
        self._stall_probe = (self.kin.arm_q.copy(), self._pointer) if moving_on else None
        cfg = self.config
        self._noise = cfg.noise_corr * self._noise + np.sqrt(1 - cfg.noise_corr**2) * self._rng.normal(
            0.0, cfg.noise_std, 3
        )
        clean_step = self._joint_step(command, noisy=False)
        clean = self.controller.action(self.kin, clean_step, command.grip)
        step = self._joint_step(command, noisy=True) if command.noisy and command.joints is None else clean_step
        if cfg.dart_std > 0:
            self._dart = cfg.dart_corr * self._dart + np.sqrt(1 - cfg.dart_corr**2) * self._dart_rng.normal(
                0.0, cfg.dart_std, 3)
            share = self._dart_share(command)
            if share > 0:
                step = step + self.controller.velocity_step(self.kin, share * self._dart)
        if cfg.posture_dart_std > 0:
            self._posture = cfg.posture_dart_corr * self._posture + np.sqrt(
                1 - cfg.posture_dart_corr**2) * self._posture_rng.normal(0.0, cfg.posture_dart_std, ARM_DOF)
            step = step + self.controller.null_step(self.kin, self._posture)
        executed = clean.copy() if step is clean_step else self.controller.action(self.kin, step, command.grip)
        self.label = clean if cfg.clean_labels else executed.copy()
        return executed

    def _dart_share(self, command: Command) -> float:
        """Share of the perturbation that ``command``'s step executes (see ``dart_scope``, ``dart_fade``)."""
        if self.config.dart_scope == "all":
            return 1.0
        hand = self.kin.ee_pose()[0]
        if not command.perturb and command.joints is None:
            self._left_at = hand
            return 0.0
        distance = np.inf if command.joints is not None else float(np.linalg.norm(command.pos - hand))
        if self._left_at is not None:
            distance = min(distance, float(np.linalg.norm(hand - self._left_at)))
        near, far = self.config.dart_fade
        return float(np.clip((distance - near) / max(far - near, 1e-9), 0.0, 1.0))

    def _joint_step(self, command: Command, noisy: bool) -> np.ndarray:
        """``[7]`` joint step realising ``command``, with the episode's target noise if ``noisy``."""
        if command.joints is not None:
            return np.clip(0.6 * (command.joints - self.kin.arm_q), -HOME_STEP * self.speed, HOME_STEP * self.speed)
        noise = self._noise if noisy and command.noisy else 0.0
        return self.controller.joint_step(self.kin, command.pos + noise, command.rot, command.speed * self.speed,
                                          command.free_axis)

    # --------------------------------------------------------------- primitives
    def _jitter(self, scale: float = 1.0) -> np.ndarray:
        return self._rng.normal(0.0, self.config.offset_std * scale, 3)

    def _aim(self, start: float, goal: float) -> float:
        j = self.config.aim_jitter
        return start + (goal - start) * float(self._rng.uniform(1.0 - j, 1.0 + j))

    def _reach(
        self, pos: np.ndarray, rot: np.ndarray, grip: float, tol: float = 0.01, ang_tol: float = 0.08,
        speed: float = 1.0, max_steps: int = 60, free_axis: int | None = None, perturb: bool | None = None,
    ) -> Iterator[Command]:
        """Move to a fixed pose until within ``tol`` (m) and ``ang_tol`` (rad). ``perturb``: whether DART may
        perturb the move (default: coarse moves, ``tol`` >= 2 cm)."""
        perturb = tol >= 0.02 if perturb is None else perturb
        self.phase = "reach"
        best, since_best = np.inf, 0
        for _ in range(max_steps):
            p, r = self.kin.ee_pose()
            err = orientation_error(r, rot)
            if free_axis is not None:
                err = err - r[:, free_axis] * (r[:, free_axis] @ err)
            dist, ang = float(np.linalg.norm(pos - p)), float(np.linalg.norm(err))
            if dist < tol and ang < ang_tol:
                return
            score = dist + 0.05 * ang  # stop when no longer improving (blocked, or at the edge of reach)
            if score < best - 0.001:
                best, since_best = score, 0
            else:
                since_best += 1
                if since_best >= 6:
                    return
            yield Command(pos, rot, grip, speed, free_axis, noisy=tol >= 0.02, perturb=perturb)

    def _transit(self, pre: np.ndarray, rot: np.ndarray, grip: float, free_axis: int | None = None) -> Iterator[Command]:
        """Between tasks, pass through a point in front of the cabinets and the stove panel.

        Moving sideways close to the panel catches the fingers on knobs and handles;
        the via point sits at the pre-grasp's x and z but at most ``TRANSIT_Y`` deep.
        """
        hand, _ = self.kin.ee_pose()
        depth = min(hand[1], pre[1], TRANSIT_Y)
        if max(hand[1], pre[1]) > TRANSIT_Y and np.linalg.norm(hand - pre) > 0.08:
            via = np.array([pre[0], depth, pre[2]]) + self._jitter(2.0)
            yield from self._reach(via, rot, grip, tol=0.04, ang_tol=0.3, free_axis=free_axis)

    def _pregrasp(
        self, pre: np.ndarray, rot: np.ndarray, grip: float, free_axis: int | None = None, tol: float = 0.006,
        settle: bool = True,
    ) -> Iterator[Command]:
        """Transit to the pre-grasp pose, then (``settle``) settle there within ``tol`` (m; 10 ``tol`` rad)
        before the final approach."""
        yield from self._transit(pre, rot, grip, free_axis)
        yield from self._reach(pre, rot, grip, tol=0.03, ang_tol=0.2, free_axis=free_axis)
        if settle:
            yield from self._reach(pre, rot, grip, tol=tol, ang_tol=10 * tol, free_axis=free_axis, max_steps=15)

    def _insert(
        self, goal: np.ndarray, rot: np.ndarray, grip: float, lateral_tol: float = 0.004,
        free_axis: int | None = None, max_steps: int = 30,
    ) -> Iterator[Command]:
        """Final approach from the pre-grasp: advance along the hand's approach axis only
        while the sideways error is within ``lateral_tol``, otherwise correct sideways first
        (fingers straddle handles and knob bars with a few millimetres to spare)."""
        self.phase = "insert"
        approach = rot[:, 2]
        best, since_best = np.inf, 0
        closest, since_closest = np.inf, 0
        aligned_once = False
        for _ in range(max_steps):
            hand, r = self.kin.ee_pose()
            err = goal - hand
            forward = float(err @ approach)
            lateral = float(np.linalg.norm(err - forward * approach))
            dist = float(np.linalg.norm(err))
            if dist < 0.006:
                return
            if lateral < best - 0.0005:
                best, since_best = lateral, 0
            else:
                since_best += 1
            if dist < closest - 0.001:
                closest, since_closest = dist, 0
            else:
                since_closest += 1
                if since_closest >= 8 and aligned_once:  # blocked (fingertips on the knob's base): as deep as it goes
                    return
            aligned = lateral < lateral_tol or since_best >= 4  # aligned, or as aligned as it gets
            aligned_once = aligned_once or aligned
            target = goal if aligned else hand + (err - forward * approach)
            yield Command(target, rot, grip, 0.6, free_axis)

    def _hold(self, grip: float, steps: int) -> Iterator[Command]:
        """Stay in place for ``steps`` steps while the fingers open or close."""
        self.phase = "open" if grip > 0 else "close"
        pos, rot = self.kin.ee_pose()
        for _ in range(steps):
            yield Command(pos, rot, grip, 0.5)

    def _retreat(self, distance: float, grip: float = OPEN, free_axis: int | None = None) -> Iterator[Command]:
        """Back off along the hand's approach axis."""
        pos, rot = self.kin.ee_pose()
        yield from self._reach(pos - rot[:, 2] * distance, rot, grip, tol=0.02, ang_tol=0.3, max_steps=15, perturb=False,
                               free_axis=free_axis)

    def _articulate(
        self, joint: str, body: str, aim: float, grip: float, lead: float, hinge: bool = True,
        follow: str = "object", tol: float = 0.02, max_steps: int = 60, free_axis: int | None = None,
        turn_fraction: float = 1.0, full_lead: bool = False,
    ) -> Iterator[Command]:
        """Drive ``joint`` to ``aim`` by moving the hand along the joint's motion.

        ``follow="object"``: the hand's pose in ``body``'s frame is fixed when the
        motion starts, and each step's target is that pose on the body advanced by
        ``lead`` along the joint (rad for a hinge, m for a slide): right for pushing,
        where the hand must lead the part.  ``follow="hand"``: each step's target is
        the hand's own pose advanced by ``lead`` along the joint: right for a grasp,
        whose compliance would otherwise absorb the lead.  Both stop at ``aim``.
        ``turn_fraction`` < 1 (object mode, hinges) turns the hand by only that
        fraction of the part's rotation, so that a grasped handle comes to press on
        the finger nearer the hinge as a door opens.  The lead shrinks to what is left
        of the motion near ``aim``, unless ``full_lead``: a pushed part that resists
        (the light switch's spring) then creeps to its aim for tens of steps with a
        nearly still arm.
        """
        self.phase = f"articulate {joint}"
        kin = self.kin
        hand_p, hand_r = kin.ee_pose()
        body_p, body_r = kin.body_pose(body)
        offset_p, offset_r = body_r.T @ (hand_p - body_p), body_r.T @ hand_r
        q0 = kin.joint_q(joint)
        sign = 1.0 if aim >= q0 else -1.0
        for _ in range(max_steps):
            q = kin.joint_q(joint)
            if sign * (aim - q) < tol:
                return
            delta = sign * (lead if full_lead else min(lead, sign * (aim - q) + 0.5 * tol))
            anchor, axis = kin.joint_frame(joint)
            if follow == "object":
                body_p, body_r = kin.body_pose(body)
                pos, rot = body_p + body_r @ offset_p, body_r @ offset_r
            else:
                pos, rot = kin.ee_pose()
            if hinge:
                turn = rotation(axis, delta)
                pos, rot = anchor + turn @ (pos - anchor), turn @ rot
                if follow == "object" and turn_fraction != 1.0:
                    rot = rotation(axis, turn_fraction * (q + delta - q0)) @ hand_r
            else:
                pos = pos + axis * delta
            yield Command(pos, rot, grip, 1.0, free_axis)

    # -------------------------------------------------------------------- tasks
    def _home(self, tol: float = HOME_TOL, max_steps: int = 30) -> Iterator[Command]:
        """Joint-space move back towards the env's initial arm pose, from which every task's
        motion is known to work, until within ``tol`` rad on every joint."""
        self.phase = "home"
        home = REST_POSTURE + self._rng.normal(0.0, 0.03, ARM_DOF)
        for _ in range(max_steps):
            if np.abs(home - self.kin.arm_q).max() < tol:
                return
            pos, rot = self.kin.ee_pose()
            yield Command(pos, rot, OPEN, joints=home)

    def _task_plan(self, task: int) -> Iterator[Command]:
        if self._pointer > 0:
            return itertools.chain(self._home(), self._task_motion(task))
        return self._task_motion(task)

    def _task_motion(self, task: int) -> Iterator[Command]:
        name = KITCHEN.task_names[task]
        return {
            "microwave": self._microwave,
            "kettle": self._kettle,
            "bottom burner": lambda: self._burner("knob_Joint_2", "knob 2", "knob2_site", BOTTOM_KNOB_PITCH),
            "top burner": lambda: self._burner("knob_Joint_4", "knob 4", "knob4_site"),
            "light switch": self._light,
            "slide cabinet": self._slide,
            "hinge cabinet": self._hinge,
        }[name]()

    def _door(
        self, joint: str, body: str, handle_site: str, aim: float, side: float, angle: float,
        free_axis: int | None = 1, turn_fraction: float = 1.0, via: np.ndarray | None = None,
        pre_range: tuple[float, float] = (0.08, 0.11), grasp_tol: float = 0.006,
    ) -> Iterator[Command]:
        """Grasp a door's vertical handle and swing the door about its hinge.

        The hand approaches at ``angle`` (rad) from the door's inward normal, turned
        towards the hinge (``side`` = +1 when the hinge is at the door's -x end, -1 at
        its +x end), and while the door swings it turns by ``turn_fraction`` of the
        door's rotation, so the pull comes to press on a finger instead of relying on
        friction alone.  ``free_axis`` leaves that hand axis free (1: pitch about the
        fingers); ``via`` is a detour (offset from the pre-grasp) passed on the way; ``pre_range``:
        the pre-grasp's distance (m) from the handle, drawn per episode; ``grasp_tol``: how close (m)
        to the grasp point the hand comes before the fingers close.
        """
        kin = self.kin
        handle = kin.site(handle_site) + self._jitter()
        _, door_r = kin.body_pose(body)
        inward = door_r[:, 1]  # into the door's face, away from the robot
        yaw0 = float(np.arctan2(-inward[0], inward[1]))  # rotation about z taking +y (FRONT's approach) to it
        rot = rotation(_Z, yaw0 + side * angle) @ FRONT
        approach = rot[:, 2]
        center = handle - approach * 0.012
        pre = center - approach * self._rng.uniform(*pre_range)
        if via is not None:  # a fixed detour, e.g. around the kettle on the way to the microwave
            yield from self._reach(pre + via + self._jitter(2.0), rot, OPEN, tol=0.04, ang_tol=0.4, free_axis=free_axis)
        yield from self._pregrasp(pre, rot, OPEN, free_axis, settle=self.config.door_settle)
        yield from self._reach(center, rot, OPEN, tol=grasp_tol, ang_tol=0.06, speed=0.6, free_axis=free_axis)
        yield from self._hold(CLOSED, 3)
        yield from self._articulate(joint, body, aim, CLOSED, lead=DOOR_LEAD, follow="object", free_axis=free_axis,
                                    turn_fraction=turn_fraction)
        yield from self._hold(OPEN, 2)
        yield from self._retreat(0.08)

    def _microwave(self) -> Iterator[Command]:
        start = self.kin.joint_q("microwave")
        yield from self._door("microwave", "microdoorroot", "microhandle_site", self._aim(start, -0.8), side=1.0,
                              angle=MICROWAVE_ANGLE, turn_fraction=MICROWAVE_TURN, via=MICROWAVE_VIA,
                              pre_range=self.config.microwave_pregrasp)

    def _hinge(self) -> Iterator[Command]:
        start = self.kin.joint_q("right_hinge_cabinet")
        yield from self._door("right_hinge_cabinet", "hingerightdoor", "hinge_site2", self._aim(start, 1.4), side=-1.0,
                              angle=HINGE_ANGLE, free_axis=None, turn_fraction=HINGE_TURN,
                              grasp_tol=self.config.hinge_grasp_tol)

    def _burner(self, joint: str, body: str, site: str, pitch: float = 0.0) -> Iterator[Command]:
        kin = self.kin
        knob = kin.site(site) + self._jitter()
        rot = rotation(np.array([1.0, 0.0, 0.0]), pitch) @ FRONT  # pitched about the finger axis
        pre = knob - rot[:, 2] * self._rng.uniform(0.08, 0.11)
        yield from self._pregrasp(pre, rot, OPEN, tol=0.005)
        yield from self._insert(knob - rot[:, 2] * 0.045, rot, OPEN)
        yield from self._hold(CLOSED, 3)
        yield from self._articulate(joint, body, self._aim(kin.joint_q(joint), -1.0), CLOSED, lead=0.12, follow="hand")
        yield from self._hold(OPEN, 2)
        yield from self._retreat(0.08)
        hand, _ = kin.ee_pose()  # clear of the knob: untwist the wrist before the next task
        yield from self._reach(hand, rot, OPEN, tol=0.03, ang_tol=0.25, max_steps=12, perturb=False)

    def _light(self) -> Iterator[Command]:
        kin = self.kin
        tip = kin.site("light_site") + self._jitter()
        rot = FRONT
        side = np.array([0.045, -0.03, 0.0])  # right of the lever, fingertips at its tip
        pre = tip + side + np.array([0.03, -0.06, 0.0])
        yield from self._transit(pre, rot, CLOSED)
        yield from self._reach(pre, rot, CLOSED, tol=0.02, ang_tol=0.12)
        yield from self._insert(tip + side, rot, CLOSED)
        aim = self._aim(kin.joint_q("light_switch"), self.config.light_aim)
        yield from self._articulate("light_switch", "lightswitchroot", aim, CLOSED, lead=0.3, full_lead=True)
        yield from self._retreat(0.06, CLOSED)

    def _slide(self) -> Iterator[Command]:
        kin = self.kin
        handle = kin.site("slide_site") + self._jitter()
        rot = FRONT
        side = np.array([-0.05, -0.02, 0.0])  # left of the handle
        pre = handle + side + np.array([-0.02, -0.06, 0.0])
        yield from self._transit(pre, rot, CLOSED, free_axis=2)
        yield from self._reach(pre, rot, CLOSED, tol=0.02, ang_tol=0.12, free_axis=2)
        yield from self._insert(handle + side, rot, CLOSED, free_axis=2)
        yield from self._articulate("slide_cabinet", "slidelink", self._aim(kin.joint_q("slide_cabinet"), 0.38),
                                    CLOSED, lead=0.05, hinge=False, free_axis=2)
        yield from self._retreat(0.06, CLOSED, free_axis=2)

    def _kettle(self) -> Iterator[Command]:
        kin = self.kin
        handle = kin.site("kettle_site") + self._jitter()
        rot = rotation(_Y, -np.pi / 2) @ FRONT  # fingers close vertically around the horizontal handle
        pre = handle - _Y * self._rng.uniform(0.08, 0.11)
        yield from self._pregrasp(pre, rot, OPEN)
        yield from self._insert(handle - _Y * 0.02, rot, OPEN)
        yield from self._hold(CLOSED, 4)
        kettle_p, _ = kin.body_pose("kettle")
        hand_p, _ = kin.ee_pose()
        grasp = hand_p - kettle_p  # hand relative to the kettle's base
        lift = np.array([0.0, 0.0, self._rng.uniform(0.05, 0.07)])
        goal = KETTLE_GOAL + np.array([*self._jitter(2.0)[:2], 0.0])
        yield from self._reach(hand_p + lift, rot, CLOSED, tol=0.015, ang_tol=0.1, speed=0.6)
        yield from self._reach(goal + grasp + lift, rot, CLOSED, tol=0.015, ang_tol=0.1, speed=0.8)
        yield from self._reach(goal + grasp + np.array([0, 0, 0.01]), rot, CLOSED, tol=0.01, ang_tol=0.1, speed=0.5)
        yield from self._hold(OPEN, 2)
        yield from self._retreat(0.12)
        hand, _ = kin.ee_pose()  # clear the kettle's handle before the arm moves on
        yield from self._reach(hand + _Z * 0.12, rot, OPEN, tol=0.03, ang_tol=0.3, max_steps=12, perturb=False)


class KitchenExpertPolicy(ScriptedExpertPolicy):
    """The Kitchen expert as a TorchRL policy (``td -> td`` writing the executed ``"action"`` [9], its clean
    label ``"expert_action"`` [9] and ``"current_task"``): keys, seeding and per-episode resets as
    :class:`~wldm.envs.scripted.ScriptedExpertPolicy`."""

    action_dim = 9
    separate_labels = True

    def __init__(self, seed: int | None = None, config: KitchenExpertConfig | None = None) -> None:
        super().__init__(seed=seed, config=KitchenExpertConfig() if config is None else config)

    def make_expert(self, order: np.ndarray, seed: int | np.random.SeedSequence) -> KitchenExpert:
        return KitchenExpert(order, seed=seed, config=self.config)

