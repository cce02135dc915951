"""The Kitchen expert's settings: its per-episode randomness and the perturbations (DART) of what it executes."""

from __future__ import annotations

from dataclasses import dataclass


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
