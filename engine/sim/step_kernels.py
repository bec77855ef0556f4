"""The batched environment's per-physics-step arithmetic, compiled with numba and fused per environment.

Two kernels run at every physics step (600 Hz), either side of the muscle coordinator:
`coordination_terms` (muscle Eq. 5 terms, the moment matrix, Eq. 6's A and b, stable-PD desired torques)
and `apply_excitations` (activation, muscle force and torque, activation dynamics). They loop over the
live environments `ids` and leave every other row untouched. Written as whole-batch numpy they cost about
9 us per environment-step in some forty small array operations, a third of the closed loop.
The muscle and PD arithmetic itself lives in engine.sim.muscles and engine.sim.pd, once.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from engine.sim.muscles import TAU_ACT, TAU_DEACT, fiber_terms_one, next_activation_one
from engine.sim.pd import stable_pd_one


@njit(cache=True, nogil=True)
def coordination_terms(
    ids: np.ndarray,
    sensors: np.ndarray,
    length_at: int,
    velocity_at: int,
    ten_J: np.ndarray,
    moment_entries: np.ndarray,
    moment_slots: np.ndarray,
    padded_mass: np.ndarray,
    mass_gather: np.ndarray,
    bias: np.ndarray,
    constraint: np.ndarray,
    qpos: np.ndarray,
    qvel: np.ndarray,
    target: np.ndarray,
    kp: np.ndarray,
    kv: np.ndarray,
    dt: float,
    actuated_dofs: np.ndarray,
    params: np.ndarray,
    gain: np.ndarray,
    passive: np.ndarray,
    moment: np.ndarray,
    A: np.ndarray,
    b: np.ndarray,
    tau: np.ndarray,
) -> None:
    """Fill rows `ids` of gain, passive (N, m), moment, A (N, a, m), b and tau (N, a).

    sensors (N, nsensor) with the m tendon lengths from column length_at and speeds from velocity_at;
    ten_J (N, k) the sparse tendon Jacobian entries, of which moment_entries land at the flat (a * m)
    moment_slots with their sign flipped (J_M^T = -dL/dq^T); padded_mass (N, nM + 1) the MjData.M rows
    with a zero appended, and mass_gather (nv, nv) their dense layout (engine.model.world.mass_matrix_gather);
    bias, constraint, qpos, qvel, target (N, nv); kp, kv (nv,); actuated_dofs (a,); params (N, 8, m) each
    environment's MuscleParameters.packed (a patient's muscles differ per environment when training over
    profiles).
    A = moment * gain (J_M^T dF/da), b = moment @ passive (J_M^T F(0)), tau = stable PD on actuated_dofs.
    """
    n_muscles, n_actuated = params.shape[2], actuated_dofs.shape[0]
    nv = qvel.shape[1]
    mass = np.empty((nv, nv))
    full_tau = np.empty(nv)
    for i in ids:
        for j in range(n_muscles):
            g, f0, _, _, _ = fiber_terms_one(sensors[i, length_at + j], sensors[i, velocity_at + j], params[i], j)
            gain[i, j] = g
            passive[i, j] = f0
        moment[i] = 0.0
        for e in range(moment_entries.shape[0]):
            r, j = divmod(moment_slots[e], n_muscles)
            moment[i, r, j] = -ten_J[i, moment_entries[e]]
        for r in range(n_actuated):
            total = 0.0
            for j in range(n_muscles):
                A[i, r, j] = moment[i, r, j] * gain[i, j]
                total += moment[i, r, j] * passive[i, j]
            b[i, r] = total
        for r in range(nv):
            for c in range(nv):
                mass[r, c] = padded_mass[i, mass_gather[r, c]]
        stable_pd_one(mass, bias[i], constraint[i], qpos[i], qvel[i], target[i], kp, kv, dt, full_tau)
        for r in range(n_actuated):
            tau[i, r] = full_tau[actuated_dofs[r]]


@njit(cache=True, nogil=True)
def apply_excitations(
    ids: np.ndarray,
    excitation_of_ids: np.ndarray,
    fresh: np.ndarray,
    gain: np.ndarray,
    passive: np.ndarray,
    moment: np.ndarray,
    params: np.ndarray,
    dt: float,
    activation: np.ndarray,
    excitation: np.ndarray,
    force: np.ndarray,
    muscle_torque: np.ndarray,
) -> int:
    """Drive rows `ids` with the coordinator's excitations (len(ids), m); returns how many got a
    non-finite force.

    The force uses the current activation, except on a first step after a reset (fresh), where the
    activation is the excitation (the paper's anticipation); then Eqs. 2-3 advance activation by dt.
    Writes activation, excitation, force (N, m), muscle_torque (N, a) = moment @ force and clears fresh.
    params (N, 8, m) as in `coordination_terms`.
    """
    n_muscles = params.shape[2]
    broken = 0
    for k in range(ids.shape[0]):
        i = ids[k]
        finite = True
        for j in range(n_muscles):
            u = excitation_of_ids[k, j]
            a = u if fresh[i] else activation[i, j]
            f = gain[i, j] * a + passive[i, j]
            finite = finite and np.isfinite(f)
            force[i, j] = f
            excitation[i, j] = u
            activation[i, j] = next_activation_one(a, u, params[i, TAU_ACT, j], params[i, TAU_DEACT, j], dt)
        fresh[i] = False
        for r in range(muscle_torque.shape[1]):
            total = 0.0
            for j in range(n_muscles):
                total += moment[i, r, j] * force[i, j]
            muscle_torque[i, r] = total
        broken += 0 if finite else 1
    return broken


@njit(cache=True, nogil=True)
def delay_push(ids: np.ndarray, ring: np.ndarray, head: np.ndarray, source: np.ndarray, columns: np.ndarray) -> None:
    """Write source[i, columns] (len(columns),) into rows `ids` of the delay line ring (N, L, len(columns)) at
    head[i], then advance head[i] (N,) by one, modulo L."""
    length = ring.shape[1]
    for i in ids:
        h = head[i]
        for c in range(columns.shape[0]):
            ring[i, h, c] = source[i, columns[c]]
        head[i] = (h + 1) % length


@njit(cache=True, nogil=True)
def delay_read(ids: np.ndarray, ring: np.ndarray, head: np.ndarray, delay: np.ndarray, out: np.ndarray) -> None:
    """out[i] (D,) := what rows `ids` of the ring (N, L, D) held delay[i] pushes before the latest (delay 0: the
    latest), for delays below L."""
    length = ring.shape[1]
    for i in ids:
        slot = (head[i] - 1 - delay[i]) % length
        for c in range(ring.shape[2]):
            out[i, c] = ring[i, slot, c]
