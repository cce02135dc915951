"""Operational-space control of the Franka arm in ``FrankaKitchen-v1`` through its joint-velocity action.

The env turns an action ``a`` in ``[-1, 1]^9`` into position-servo targets
``q_obs + 0.16 a`` (2 rad/s times dt = 0.08 s) from the *observed* joint positions,
and its servos (``kp`` 870/120, damping 100/10) cover only part of that offset in one
step and sag under gravity.  So a zero action does not hold the arm; the controller
here works in closed loop on the observation instead:

1. forward kinematics of a private copy of the model at the observed state gives the
   end-effector pose, its Jacobian and the gravity torques;
2. damped least squares maps the pose error (clipped to a per-step speed) to a joint
   step, with a null-space pull towards a rest posture;
3. that step is divided by the servos' one-step response and the gravity
   feed-forward ``tau_g / kp`` is added, giving the action.
"""

from __future__ import annotations

import functools
import os

import numpy as np

import wldm  # noqa: F401  (headless OpenGL before mujoco)
import mujoco

ARM_DOF = 7
ACTION_SCALE = 0.16  # rad of servo target per unit action: 2 rad/s x 0.08 s
# Fraction of a servo-target offset that the joint covers within one env step
# (first-order servo, time constant damping / kp = 0.115 s for joints 1-4 and
# 0.083 s for joints 5-7, over dt = 0.08 s).
_SERVO_RESPONSE = np.array([0.50] * 4 + [0.62] * 3)
_KP = np.array([870.0] * 4 + [120.0] * 3)
# The env clips servo targets to these bounds (franka_config.xml); joint 6 cannot go below 0.
_TARGET_BOUNDS = np.array([[-2.9, 2.9], [-1.8, 1.8], [-2.9, 2.9], [-3.1, 0.0], [-2.9, 2.9], [0.0, 3.8], [-2.9, 2.9]])
# Joint range the controller keeps to: the model's limits intersected with the env's target bounds.
_JOINT_LIMITS = np.array(
    [[-2.8973, 2.8973], [-1.7628, 1.7628], [-2.8973, 2.8973], [-3.0718, -0.4], [-2.8973, 2.8973], [0.0, 2.1127], [-2.8973, 2.8973]]
)
_LIMIT_MARGIN = 0.03
REST_POSTURE = np.array([0.148, -1.768, 1.844, -2.477, 0.26, 0.713, 1.595])  # the env's initial arm pose

# The end effector frame in the env's initial pose: approach (z) along world +y,
# fingers closing along its y axis = world x, its x axis = world up.
FRONT = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


def kitchen_model_path() -> str:
    """Path of gymnasium-robotics' Franka Kitchen MJCF."""
    import gymnasium_robotics.envs.franka_kitchen as fk

    return os.path.join(
        os.path.dirname(fk.__file__), "..", "assets", "kitchen_franka", "kitchen_assets", "kitchen_env_model.xml"
    )


@functools.lru_cache(maxsize=1)
def kitchen_model() -> mujoco.MjModel:
    """The kitchen model, loaded once per process (read only)."""
    return mujoco.MjModel.from_xml_path(kitchen_model_path())


def rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """``[3, 3]`` rotation by ``angle`` (rad) about the unit vector ``axis``."""
    quat = np.empty(4)
    mujoco.mju_axisAngle2Quat(quat, np.asarray(axis, dtype=np.float64), float(angle))
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, quat)
    return mat.reshape(3, 3)


def orientation_error(current: np.ndarray, target: np.ndarray) -> np.ndarray:
    """``[3]`` world-frame rotation vector taking ``current`` towards ``target`` (both ``[3, 3]``)."""
    delta = target @ current.T
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, delta.reshape(9))
    if quat[0] < 0:
        quat = -quat
    vel = np.empty(3)
    mujoco.mju_quat2Vel(vel, quat, 1.0)
    return vel


class KitchenKinematics:
    """Forward kinematics of the kitchen at an observed state (its own ``MjData``).

    ``update(obs)`` sets robot joints (``obs[0:9]``) and object joints (``obs[18:39]``)
    from the 59-d observation; afterwards sites, bodies, joint anchors and axes,
    the end-effector Jacobian and gravity torques are those of that state.
    """

    def __init__(self) -> None:
        self.model = kitchen_model()
        self.data = mujoco.MjData(self.model)
        self._ee = self.model.site("end_effector").id
        self._jacp = np.zeros((3, self.model.nv))
        self._jacr = np.zeros((3, self.model.nv))
        self._bias = np.zeros(self.model.nv)

    def update(self, obs: np.ndarray) -> None:
        self.data.qpos[0:9] = obs[0:9]
        self.data.qpos[9:30] = obs[18:39]
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)

    @property
    def arm_q(self) -> np.ndarray:
        return self.data.qpos[:ARM_DOF].copy()

    def ee_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """End-effector position ``[3]`` and rotation ``[3, 3]``."""
        return self.data.site_xpos[self._ee].copy(), self.data.site_xmat[self._ee].reshape(3, 3).copy()

    def site(self, name: str) -> np.ndarray:
        return self.data.site(name).xpos.copy()

    def joint_q(self, name: str) -> float:
        return float(self.data.qpos[self.model.joint(name).qposadr[0]])

    def joint_frame(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """World anchor ``[3]`` and axis ``[3]`` of a joint."""
        j = self.model.joint(name).id
        return self.data.xanchor[j].copy(), self.data.xaxis[j].copy()

    def body_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        b = self.model.body(name).id
        return self.data.xpos[b].copy(), self.data.xmat[b].reshape(3, 3).copy()

    def jacobian(self) -> np.ndarray:
        """``[6, 7]`` end-effector Jacobian (linear rows first) w.r.t. the arm joints."""
        mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, self._ee)
        return np.vstack([self._jacp[:, :ARM_DOF], self._jacr[:, :ARM_DOF]])

    def gravity(self) -> np.ndarray:
        """``[7]`` joint torques that hold the arm against gravity at this state."""
        mujoco.mj_rne(self.model, self.data, 0, self._bias)
        return self._bias[:ARM_DOF].copy()


class PoseController:
    """Pose target -> joint-velocity action, in closed loop on each observation.

    Args:
        gain: fraction of the pose error to remove per step.
        max_linear: end-effector speed limit (m per step).
        max_angular: rotation speed limit (rad per step).
        damping: damped-least-squares damping.
        posture_gain: null-space pull per step towards :data:`REST_POSTURE`.
        limit_gain: null-space push per step (rad) away from a joint limit at the limit.
        limit_zone: distance (rad) from a limit where that push starts.
    """

    def __init__(
        self,
        gain: float = 0.6,
        max_linear: float = 0.04,
        max_angular: float = 0.15,
        damping: float = 0.05,
        posture_gain: float = 0.05,
        limit_gain: float = 0.05,
        limit_zone: float = 0.3,
    ) -> None:
        self.gain = gain
        self.max_linear = max_linear
        self.max_angular = max_angular
        self.damping = damping
        self.posture_gain = posture_gain
        self.limit_gain = limit_gain
        self.limit_zone = limit_zone

    def joint_step(
        self,
        kin: KitchenKinematics,
        target_pos: np.ndarray,
        target_rot: np.ndarray,
        speed: float = 1.0,
        free_axis: int | None = None,
    ) -> np.ndarray:
        """Joint step ``[7]`` towards the target pose.

        ``free_axis`` (0, 1 or 2) leaves rotation about that axis of the hand free
        (e.g. pitch about the finger axis while holding a vertical handle).
        """
        pos, rot = kin.ee_pose()
        e_pos = np.asarray(target_pos) - pos
        e_rot = orientation_error(rot, np.asarray(target_rot))
        project = np.eye(3)
        if free_axis is not None:
            axis = rot[:, free_axis]
            project = project - np.outer(axis, axis)
            e_rot = project @ e_rot
        v = self.gain * e_pos
        w = self.gain * e_rot
        lim_v, lim_w = self.max_linear * speed, self.max_angular * speed
        if np.linalg.norm(v) > lim_v:
            v *= lim_v / np.linalg.norm(v)
        if np.linalg.norm(w) > lim_w:
            w *= lim_w / np.linalg.norm(w)
        q = kin.arm_q
        jac = kin.jacobian()  # [6, 7]
        jac[3:] = project @ jac[3:]
        twist = np.concatenate([v, w])
        lo, hi = _JOINT_LIMITS[:, 0] + _LIMIT_MARGIN, _JOINT_LIMITS[:, 1] - _LIMIT_MARGIN
        secondary = self._secondary(q)  # [7]
        free = np.ones(ARM_DOF, dtype=bool)
        for _ in range(3):  # lock joints that the step would push past their limits, and solve again
            j = jac * free  # [6, 7], locked columns zeroed
            jjt = j @ j.T + self.damping**2 * np.eye(6)
            pinv = j.T @ np.linalg.solve(jjt, np.eye(6))  # [7, 6]
            dq = pinv @ twist + (np.eye(ARM_DOF) - pinv @ j) @ secondary * free
            blocked = free & (((q + dq < lo) & (dq < 0)) | ((q + dq > hi) & (dq > 0)))
            if not blocked.any():
                break
            free &= ~blocked
        dq = np.where(free, dq, np.clip(dq, lo - q, hi - q))
        return dq

    def velocity_step(self, kin: KitchenKinematics, velocity: np.ndarray) -> np.ndarray:
        """Joint step ``[7]`` that moves the hand by ``velocity`` ``[3]`` (m per step) without turning it
        (damped least squares, no null-space motion)."""
        twist = np.concatenate([np.asarray(velocity, dtype=np.float64), np.zeros(3)])
        return self._damped_inverse(kin.jacobian()) @ twist

    def null_step(self, kin: KitchenKinematics, step: np.ndarray) -> np.ndarray:
        """The part of joint step ``step`` ``[7]`` that leaves the hand's pose unchanged to first order: its
        projection into the null space of the hand's Jacobian (the same damped inverse as the pose steps)."""
        jac = kin.jacobian()  # [6, 7]
        return (np.eye(ARM_DOF) - self._damped_inverse(jac) @ jac) @ np.asarray(step, dtype=np.float64)

    def _damped_inverse(self, jac: np.ndarray) -> np.ndarray:
        """``[7, 6]`` damped least-squares inverse of the hand's Jacobian ``jac`` ``[6, 7]``."""
        return jac.T @ np.linalg.solve(jac @ jac.T + self.damping**2 * np.eye(6), np.eye(6))

    def _secondary(self, q: np.ndarray) -> np.ndarray:
        """``[7]`` null-space joint step: towards the rest posture, and away from joint limits
        within ``limit_zone`` rad of them."""
        step = self.posture_gain * (REST_POSTURE - q)
        lo, hi = _JOINT_LIMITS[:, 0], _JOINT_LIMITS[:, 1]
        zone = self.limit_zone
        step += self.limit_gain * np.clip((lo + zone - q) / zone, 0.0, 1.0)
        step -= self.limit_gain * np.clip((q - (hi - zone)) / zone, 0.0, 1.0)
        return step

    @staticmethod
    def action(kin: KitchenKinematics, dq: np.ndarray, grip: float) -> np.ndarray:
        """``[9]`` env action realising joint step ``dq`` ``[7]`` with gravity feed-forward; ``grip`` +1 opens, -1 closes."""
        q = kin.arm_q
        offset = dq / _SERVO_RESPONSE + kin.gravity() / _KP
        target = np.clip(q + offset, _TARGET_BOUNDS[:, 0], _TARGET_BOUNDS[:, 1])
        arm = np.clip((target - q) / ACTION_SCALE, -1.0, 1.0)
        return np.concatenate([arm, [grip, grip]]).astype(np.float32)
