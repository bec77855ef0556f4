"""The model standing still: a standing pose on the ground and the joint torques that hold it (inverse
dynamics at rest), for the rest-muscles analysis and the classical controller's feedforward.

At a standing pose with both feet flat on the ground, zero velocity and zero acceleration, the joint torques
that hold the pose are the model's inverse dynamics:
    tau + J_c^T f = g(q)    (M qacc + c = 0: only gravity is left of the bias forces),
with g(q) from MuJoCo's mj_inverse (qvel = qacc = 0, the ground left out) and f the ground's vertical forces
at the six contact points. MuJoCo's own contact forces are not used: its soft contacts give, at qacc = 0, the
spring-damper force of whatever penetration the pose was placed at, which need not carry the body's weight
(the pelvis dofs would then need a force no actuator has). At rest the ground carries exactly the weight and
puts the centre of pressure under the COM; with feet flat and the pose symmetric, the least-norm vertical
forces that balance the three pelvis dofs are that, statically determinate: each foot carries half, split
between heel and toes by the moment (no friction is needed at rest). The six actuated rows of
g(q) - J_c^T f are the holding torques.
"""

from __future__ import annotations

import copy

import mujoco
import numpy as np

from engine.model.compiled import model_index
from engine.model.pelvis import set_pelvis_pitch


def standing_qpos(m: mujoco.MjModel, hip: float, knee: float, ankle: float) -> np.ndarray:
    """qpos (nq,) of the model (either pelvis) standing with both legs at hip, knee, ankle (rad), feet flat and
    their contact spheres touching the ground: the pelvis tilts by -(hip + knee + ankle) (every joint turns
    about the same axis) and moves down onto the floor."""
    ix = model_index(m)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("upright").id)
    d.qpos[ix.actuated_qpos] = np.tile([hip, knee, ankle], 2)
    set_pelvis_pitch(d.qpos, ix, -(hip + knee + ankle))
    mujoco.mj_kinematics(m, d)
    contacts = contact_geoms(m)
    lowest = min(d.geom_xpos[g, 2] - m.geom_size[g, 0] for g in contacts)
    d.qpos[ix.pelvis_height_qpos] -= lowest
    return d.qpos.copy()


def contact_geoms(m: mujoco.MjModel) -> np.ndarray:
    """Ids of the feet's contact spheres (the geoms that collide), right foot first."""
    ix = model_index(m)
    return np.array([g for b in ix.foot_bodies for g in range(m.ngeom) if m.geom_bodyid[g] == b and m.geom_contype[g]])


def static_holding(m: mujoco.MjModel, qpos: np.ndarray) -> dict[str, np.ndarray]:
    """Inverse dynamics at rest (see the module docstring) at qpos standing on the ground.

    Returns tau (6,) the actuated joints' holding torques (N m, right then left), ground (k,) the vertical
    force at each contact sphere (N, contact_geoms order), gravity (nv,) g(q), and root_residual (3,) of the
    pelvis dofs (N, N, N m; zero when the ground can hold the pose without pulling)."""
    ix = model_index(m)
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    d.qvel[:] = 0.0
    d.qacc[:] = 0.0
    m = _without_constraints(m)
    mujoco.mj_inverse(m, d)
    gravity = d.qfrc_inverse.copy()
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    jac = np.zeros((3, m.nv))
    rows = []
    for g in contact_geoms(m):
        point = d.geom_xpos[g] - np.array([0.0, 0.0, m.geom_size[g, 0]])
        mujoco.mj_jac(m, d, jac, None, point, m.geom_bodyid[g])
        rows.append(jac[2].copy())
    Jc = np.array(rows)  # (k, nv): vertical force at each contact point -> generalised force
    root = np.setdiff1d(np.arange(m.nv), ix.actuated_dofs)
    ground = np.linalg.lstsq(Jc[:, root].T, gravity[root], rcond=None)[0]
    held = gravity - Jc.T @ ground
    return {"tau": held[ix.actuated_dofs], "ground": ground, "gravity": gravity, "root_residual": held[root]}


def _without_constraints(m: mujoco.MjModel) -> mujoco.MjModel:
    """A copy of m with contacts and joint limits left out (the ground is added by hand)."""
    bare = copy.copy(m)
    bare.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    return bare
