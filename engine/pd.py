"""Stable PD control (Tan, Liu and Turk 2011) in the form MASS uses, batched over environments."""

from __future__ import annotations

import numpy as np


def stable_pd_torques(
    mass_matrix: np.ndarray,
    bias: np.ndarray,
    constraint: np.ndarray,
    qpos: np.ndarray,
    qvel: np.ndarray,
    target: np.ndarray,
    kp: np.ndarray,
    kv: np.ndarray,
    dt: float,
) -> np.ndarray:
    """Desired generalised forces (N, nv).

    tau = -kp (q + dt qdot - target) - kv (qdot + dt qddot), with qddot predicted from
    (M + dt Kv) qddot = -bias + p + d + constraint, so the damping acts on the next step's velocity.
    mass_matrix (N, nv, nv); bias, constraint, qpos, qvel, target (N, nv) in dof space; kp, kv (nv,),
    zero on unactuated dofs.
    """
    p = -kp * (qpos + dt * qvel - target)
    d = -kv * qvel
    lhs = mass_matrix.copy()
    lhs[..., np.arange(kv.size), np.arange(kv.size)] += dt * kv
    qacc = np.linalg.solve(lhs, (p + d - bias + constraint)[..., None])[..., 0]
    return p + d - dt * kv * qacc
