"""Reference state initialisation (the paper's Algorithm 1), for the planar and the free pelvis."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from engine.model.compiled import ModelIndex
from engine.model.constants import upright_omega
from engine.model.pelvis import set_pelvis_pitch, set_pelvis_pitch_rate

REFERENCE_ANKLE_RAD = 0.09745
"""Mean initial ankle angle of every training and test distribution (rad, dorsiflexion positive): the
model's resting ankle angle, where the COM sits over the feet."""


@dataclass(frozen=True)
class InitialStateDistribution:
    """Ankle angle ~ N(angle_mean, angle_sd); ankle velocity ~ N(velocity_slope * angle, velocity_sd).

    Method 1 of the paper: slope 0 and velocity SD 0. Method 2: slope -omega, velocity SD 0.1 rad/s.
    """

    angle_mean: float = REFERENCE_ANKLE_RAD
    """Mean initial ankle angle (rad, dorsiflexion positive): the target ankle angle."""
    angle_sd: float = 0.1
    """SD of the initial ankle angle (rad)."""
    velocity_slope: float = 0.0
    """s: the velocity mean is s times the sampled angle (1/s); the paper's method 2 uses -omega."""
    velocity_sd: float = 0.0
    """SD of the initial ankle angular velocity (rad/s)."""

    def sample(self, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
        angle = rng.normal(self.angle_mean, self.angle_sd, n)
        velocity = rng.normal(self.velocity_slope * angle, self.velocity_sd) if n else np.zeros(0)
        return angle, velocity


def method_distribution(
    method: int,
    phase: int = 2,
    angle_mean: float = REFERENCE_ANKLE_RAD,
    angle_sd: float = 0.1,
    velocity_sd: float = 0.1,
    velocity_slope: float | None = None,
) -> InitialStateDistribution:
    """Initial states of the paper's methods: 1 zero velocity; 2 velocity N(s theta, sd); 3 is 1 then 2."""
    if method == 1 or (method == 3 and phase == 1):
        return InitialStateDistribution(angle_mean, angle_sd, 0.0, 0.0)
    slope = -upright_omega() if velocity_slope is None else velocity_slope
    return InitialStateDistribution(angle_mean, angle_sd, slope, velocity_sd)


def initialise_state(
    m: mujoco.MjModel,
    d: mujoco.MjData,
    index: ModelIndex,
    ankle_angle: float,
    ankle_velocity: float,
    tolerance: float = 1e-8,
    max_iter: int = 100,
    step: float = 0.25,
) -> int:
    """Algorithm 1 in place on `d`; returns the iterations used.

    Straight legs, both ankles at the sampled angle and velocity, pelvis pitch and its rate opposite (feet
    level, not rotating), pelvis shifted so the feet stay where they stand upright, then gradient descent
    on the pelvis translation velocities until both foot COMs are at rest. The planar pelvis pitches by its
    tilt hinge, the free one by the quaternion of the same turn (engine.model.pelvis); either way the whole
    body turns about the ankles as one.
    """
    mujoco.mj_resetDataKeyframe(m, d, m.key("upright").id)
    mujoco.mj_kinematics(m, d)
    feet = index.foot_bodies
    upright_ankles = np.array([d.xpos[b] for b in feet])
    r_ankle, l_ankle = index.actuated_qpos[2], index.actuated_qpos[5]
    d.qpos[[r_ankle, l_ankle]] = ankle_angle
    set_pelvis_pitch(d.qpos, index, -ankle_angle)
    mujoco.mj_kinematics(m, d)
    shift = (upright_ankles - np.array([d.xpos[b] for b in feet])).mean(axis=0)
    d.qpos[index.pelvis_translation_qpos] += shift[index.pelvis_translation_axes]
    d.qvel[:] = 0.0
    d.qvel[index.actuated_dofs[[2, 5]]] = ankle_velocity
    set_pelvis_pitch_rate(d.qvel, index, -ankle_velocity)
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    jac = np.zeros((3, m.nv))
    jacobians = []
    for b in feet:
        mujoco.mj_jacBodyCom(m, d, jac, None, b)
        jacobians.append(jac.copy())
    translation = index.pelvis_translation_dofs
    for iteration in range(1, max_iter + 1):
        error = 0.0
        delta = np.zeros(m.nv)
        for J in jacobians:
            v = J @ d.qvel
            error += float(v @ v)
            delta -= 2.0 * step * (J.T @ v)
        if error < tolerance:
            return iteration
        d.qvel[translation] += delta[translation]
    return max_iter
