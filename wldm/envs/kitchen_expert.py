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
from typing import Iterator

import numpy as np

from wldm.envs.kitchen_control import (
    ARM_DOF,
    REST_POSTURE,
    KitchenKinematics,
    PoseController,
    orientation_error,
    rotation,
)
from wldm.envs.kitchen_expert_config import KitchenExpertConfig
from wldm.envs.kitchen_tasks import OPEN, Command, KitchenTaskMotions
from wldm.envs.scripted import ScriptedExpertPolicy
from wldm.envs.tasks import KITCHEN

HOME_STEP = 0.09  # rad per step of the joint-space homing between tasks
HOME_TOL = 0.25  # homing stops within this many rad of the initial pose on every joint
TRANSIT_Y = 0.5  # hand depth (m) of the via point between tasks near the panel
STALL_RAD = 0.01  # arm motion (rad, norm over the 7 joints) in one step below which a reach counts as stalled


class KitchenExpert(KitchenTaskMotions):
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


class KitchenExpertPolicy(ScriptedExpertPolicy):
    """The Kitchen expert as a TorchRL policy (``td -> td`` writing the executed ``"action"`` [9], its clean
    label ``"expert_action"`` [9] and ``"current_task"``): keys, seeding and per-episode resets as
    :class:`~wldm.envs.scripted.ScriptedExpertPolicy`."""

    action_dim = 9
    config_class = KitchenExpertConfig
    separate_labels = True

    def __init__(self, seed: int | None = None, config: KitchenExpertConfig | None = None) -> None:
        super().__init__(seed=seed, config=config)

    def make_expert(self, order: np.ndarray, seed: int | np.random.SeedSequence) -> KitchenExpert:
        return KitchenExpert(order, seed=seed, config=self.config)

