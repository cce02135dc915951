"""The seven Franka Kitchen tasks' motions, built from :class:`~wldm.envs.kitchen_expert.KitchenExpert`'s
motion primitives, and the tuned geometry they use (the module doc of :mod:`wldm.envs.kitchen_expert`
describes each)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

import numpy as np

from wldm.envs.kitchen_control import FRONT, rotation
from wldm.envs.tasks import KITCHEN

OPEN, CLOSED = 1.0, -1.0
_Z = np.array([0.0, 0.0, 1.0])
_Y = np.array([0.0, 1.0, 0.0])
# Kettle goal (gymnasium-robotics OBS_ELEMENT_GOALS["kettle"]): on the top-left burner.
KETTLE_GOAL = np.array([-0.23, 0.75, 1.62])
BOTTOM_KNOB_PITCH = -0.3  # rad about the finger axis: keeps wrist joint 6 off its limit at the low knob
# Doors: approach angle off the normal (rad), hand turn as a fraction of the door's, lead of the target (rad).
MICROWAVE_ANGLE = 0.35
MICROWAVE_TURN = 0.3
MICROWAVE_VIA = np.array([-0.06, -0.28, 0.05])  # detour left of and in front of the kettle, from the pre-grasp
HINGE_ANGLE = 0.0
DOOR_LEAD = 0.2
HINGE_TURN = 0.4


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


class KitchenTaskMotions:
    """One generator of :class:`Command` per task, for :class:`~wldm.envs.kitchen_expert.KitchenExpert`,
    whose primitives (``_reach``, ``_pregrasp``, ``_insert``, ``_hold``, ``_articulate``, ``_retreat``,
    ``_transit``, ``_jitter``, ``_aim``) and state (``kin``, ``_rng``, ``config``) they use."""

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
