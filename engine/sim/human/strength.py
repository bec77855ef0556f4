"""The model's maximum isometric torque of each joint action, per side, from its own muscles and moment arms.

At a posture both legs are set to (engine.model.compiled.pose_legs), each agonist's Eq. 1 force at full
activation and zero fibre velocity (its active part, engine.sim.muscles.muscle_state's gain) times its moment
arm about the action's joint (r = -dL/dq, from MuJoCo's tendon Jacobian), signed so that the action's
direction is positive. Passive forces are left out: a dynamometer is zeroed (gravity-corrected) with the limb
relaxed in the same posture, so the maximal voluntary torque it reads is the active torque.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from engine.model.compiled import MUSCLE_NAMES, SIDES, dense_tendon_jacobian, model_index, pose_legs
from engine.sim.human.body import Sex
from engine.sim.human.norms import ACTIONS, action_norm
from engine.sim.muscles import MuscleParameters, muscle_state


@dataclass(frozen=True)
class JointAction:
    joint: int  # 0 hip flexion, 1 knee angle, 2 ankle angle: the model's leg coordinates
    sign: float  # +1 when the action turns the coordinate positive (hip flexion, knee extension, dorsiflexion)
    agonists: tuple[str, ...]  # the muscles (MUSCLE_NAMES) whose maximal effort the action's torque is


JOINT_ACTIONS: dict[str, JointAction] = {
    "ankle_plantarflexion": JointAction(2, -1.0, ("soleus", "gastroc")),
    "ankle_dorsiflexion": JointAction(2, 1.0, ("tib_ant",)),
    "knee_extension": JointAction(1, 1.0, ("vasti", "rect_fem")),
    "knee_flexion": JointAction(1, -1.0, ("hamstrings", "bifemsh", "gastroc")),
    "hip_extension": JointAction(0, -1.0, ("glut_max", "hamstrings")),
    "hip_flexion": JointAction(0, 1.0, ("iliopsoas", "rect_fem")),
}
"""ACTIONS' joints, directions and agonists; biarticular muscles (gastrocnemius, rectus femoris, hamstrings)
serve two actions each, which couples the actions' torques."""
assert tuple(JOINT_ACTIONS) == ACTIONS


def agonist_mask() -> np.ndarray:
    """(6, 9) bool: which muscles (MUSCLE_NAMES) are agonists of each action (ACTIONS)."""
    return np.array([[mu in JOINT_ACTIONS[a].agonists for mu in MUSCLE_NAMES] for a in ACTIONS])


def norm_postures(sex: Sex) -> np.ndarray:
    """(6, 3) the model's hip, knee, ankle angles (deg) of each action's norm (engine.sim.human.norms)."""
    return np.array([action_norm(a, sex).posture_deg() for a in ACTIONS])


def torque_contributions(m: mujoco.MjModel, muscles: MuscleParameters, postures_deg: np.ndarray) -> np.ndarray:
    """(2, 6, 9) torque (N m) of each agonist of each action at full activation, isometric, at the action's
    posture (postures_deg (6, 3), both legs posed alike), right side then left; zero for non-agonists.
    Linear in each muscle's peak force: scaling muscle j by k scales [..., j] by k."""
    d = mujoco.MjData(m)
    dofs = model_index(m).actuated_dofs
    mask = agonist_mask()
    n = len(MUSCLE_NAMES)
    out = np.zeros((len(SIDES), len(ACTIONS), n))
    for a, name in enumerate(ACTIONS):
        action = JOINT_ACTIONS[name]
        pose_legs(m, d, postures_deg[a], legs=2)
        arm = -dense_tendon_jacobian(m, d)[:, dofs]  # (18, 6) OpenSim-signed moment arms
        gain = muscle_state(muscles, d.ten_length.copy(), np.zeros(m.ntendon)).gain  # (18,) N at a = 1
        for side in range(len(SIDES)):
            rows = side * n + np.arange(n)
            torque = gain[rows] * action.sign * arm[rows, 3 * side + action.joint]
            out[side, a] = np.where(mask[a], torque, 0.0)
    return out


def isometric_torques(m: mujoco.MjModel, muscles: MuscleParameters, sex: Sex) -> np.ndarray:
    """(2, 6) the maximum isometric torque (N m) of each action (ACTIONS), right side then left, at the
    postures of the sex's norms."""
    return torque_contributions(m, muscles, norm_postures(sex)).sum(axis=-1)
