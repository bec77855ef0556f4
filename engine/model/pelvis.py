"""The pelvis's pitch (the planar model's tilt), read and written the same way for both root joints.

The planar pelvis has a tilt hinge; the free pelvis holds its orientation as a unit quaternion (w, x, y, z)
and its angular velocity in its own body frame (MuJoCo's convention for free joints). Pitch is a turn about
PITCH_AXIS, the axis of every hinge of the model, positive leaning back, as the tilt hinge's qpos.
"""

from __future__ import annotations

import mujoco
import numpy as np

from engine.model.compiled import ModelIndex
from engine.model.mjcf import HINGE_AXIS

PITCH_AXIS = np.array([float(v) for v in HINGE_AXIS.split()])
"""The axis (world and body frames at the upright pose) that every hinge of the model turns about."""


def pitch_quaternion(angle: float) -> np.ndarray:
    """The unit quaternion (4,) of a turn by `angle` (rad) about PITCH_AXIS."""
    quat = np.zeros(4)
    mujoco.mju_axisAngle2Quat(quat, PITCH_AXIS, angle)
    return quat


def set_pelvis_pitch(qpos: np.ndarray, index: ModelIndex, angle: float) -> None:
    """Turn the pelvis to `angle` (rad) about PITCH_AXIS in qpos (nq,), with no roll or yaw."""
    if index.pelvis_quat_qpos is None:
        qpos[index.pelvis_tilt_qpos] = angle
    else:
        qpos[index.pelvis_quat_qpos : index.pelvis_quat_qpos + 4] = pitch_quaternion(angle)


def set_pelvis_pitch_rate(qvel: np.ndarray, index: ModelIndex, rate: float) -> None:
    """Give the pelvis an angular velocity of `rate` (rad/s) about PITCH_AXIS in qvel (nv,). The free joint's
    angular velocity is in the pelvis frame; a pelvis turned about PITCH_AXIS alone has that axis in common
    with the world, so the same vector serves both frames."""
    if index.pelvis_quat_qpos is None:
        qvel[index.pelvis_rotation_dofs[0]] = rate
    else:
        qvel[index.pelvis_rotation_dofs] = rate * PITCH_AXIS


def pelvis_pitch(qpos: np.ndarray, index: ModelIndex) -> np.ndarray:
    """Pelvis pitch (N,) of qpos (N, nq): the tilt hinge's angle, or for the free pelvis the elevation of its
    forward (x) axis, which is the same angle when the pelvis neither rolls nor yaws."""
    if index.pelvis_quat_qpos is None:
        return qpos[:, index.pelvis_tilt_qpos]
    w, x, y, z = qpos[:, index.pelvis_quat_qpos : index.pelvis_quat_qpos + 4].T
    forward = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)], axis=1)
    return np.arctan2(forward[:, 2], np.hypot(forward[:, 0], forward[:, 1]))
