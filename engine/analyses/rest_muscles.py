"""`balance rest-muscles`: which muscles Eq. 7 chooses to hold the model still at rest, and why a
controller's resting activations differ from that.

Static part (no controller, no PD): Eq. 7 is solved exactly for the holding torques of a standing pose
(engine.sim.statics), with the muscle terms A and b at the pose and zero fibre velocity, once per
regularisation weighting (ACTIVATION_WEIGHTINGS).

Controller part (optional). One trial of the controller from the reference ankle angle at rest, with the
exact coordinator, separates the causes over its last 2 s: Eq. 7 for the holding torques of its own
resting pose, for the mean of its desired torques, the mean of Eq. 7 solved for each desired torque
(static optimisation along the trajectory), and the trial's own mean activations (activation dynamics
included). A large gap between the first two and the last two is the controller's chatter, not the
objective.
"""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np

from engine.control.controller import load_controller
from engine.model.compiled import (
    SIDED_JOINT_NAMES,
    SIDED_MUSCLE_NAMES,
    dense_tendon_jacobian,
    load_model,
    model_index,
    named,
)
from engine.model.constants import GRAVITY
from engine.sim.balance_env import TERMINATION_REASONS, BatchedBalanceEnv
from engine.sim.coordination import ACTIVATION_WEIGHTINGS, ExactCoordinator, activation_weights
from engine.sim.muscles import MuscleParameters, muscle_state
from engine.sim.rsi import REFERENCE_ANKLE_RAD
from engine.sim.statics import contact_geoms, standing_qpos, static_holding
from engine.trials.episodes import SWAY_WINDOW_S, ActivationWindow
from engine.trials.evaluate import rest_targets

TARGET_POSE_DEG = (0.0, 0.0, float(np.degrees(REFERENCE_ANKLE_RAD)))
"""Hip, knee, ankle (deg) of the default static pose: straight legs at the reference ankle angle."""


def muscle_terms_at_rest(
    m: mujoco.MjModel, qpos: np.ndarray, muscles: MuscleParameters | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 6's A (6, 18) and b (6,) at qpos with every fibre at rest (zero velocity)."""
    ix = model_index(m)
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    mujoco.mj_fwdPosition(m, d)
    moment = -dense_tendon_jacobian(m, d)[:, ix.actuated_dofs].T  # (6, 18) J_M^T
    state = muscle_state(muscles or MuscleParameters.from_tables(), d.ten_length.copy(), np.zeros(m.ntendon))
    return moment * state.gain, moment @ state.passive


def solve_rest(
    A: np.ndarray, b: np.ndarray, tau: np.ndarray, weighting: str, muscles: MuscleParameters | None = None
) -> np.ndarray:
    """Eq. 7 solved exactly with a named regularisation weighting: A (K, 6, 18), b and tau (K, 6) -> (K, 18)."""
    p = muscles or MuscleParameters.from_tables()
    weights = activation_weights(weighting, p.max_force, p.optimal_length)
    return ExactCoordinator(weights=weights).excitations(A, b, tau)


def static_rest_solution(
    hip_deg: float = TARGET_POSE_DEG[0],
    knee_deg: float = TARGET_POSE_DEG[1],
    ankle_deg: float = TARGET_POSE_DEG[2],
    weightings: tuple[str, ...] = ACTIVATION_WEIGHTINGS,
    muscles: MuscleParameters | None = None,
) -> dict:
    """The holding torques of a symmetric standing pose (deg) and Eq. 7's activations for them, per weighting."""
    m = load_model()
    qpos = standing_qpos(m, *np.radians([hip_deg, knee_deg, ankle_deg]))
    held = static_holding(m, qpos)
    A, b = muscle_terms_at_rest(m, qpos, muscles)
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    ix = model_index(m)
    ankle_x = float(np.mean([d.xpos[f, 0] for f in ix.foot_bodies]))
    weight = float(m.body_subtreemass[1] * GRAVITY)
    geoms = contact_geoms(m)
    result: dict = {
        "pose_deg": {
            "pelvis_tilt": round(-(hip_deg + knee_deg + ankle_deg), 4),
            "hip": hip_deg,
            "knee": knee_deg,
            "ankle": ankle_deg,
        },
        "com_x_relative_to_ankle_m": round(float(d.subtree_com[1, 0]) - ankle_x, 5),
        "holding_torque_nm": named(SIDED_JOINT_NAMES, held["tau"]),
        "passive_torque_nm": named(SIDED_JOINT_NAMES, b),
        "ground_force_n": {m.geom(g).name: round(float(f), 2) for g, f in zip(geoms, held["ground"], strict=True)},
        "ground_force_sum_over_weight": round(float(held["ground"].sum()) / weight, 6),
        "pelvis_residual": [round(float(v), 9) for v in held["root_residual"]],
        "weightings": {},
    }
    for weighting in weightings:
        a = solve_rest(A[None], b[None], held["tau"][None], weighting, muscles)[0]
        result["weightings"][weighting] = {
            "activation": named(SIDED_MUSCLE_NAMES, a),
            "sum": round(float(a.sum()), 4),
            "torque_error_nm": named(SIDED_JOINT_NAMES, A @ a + b - held["tau"]),
            "targets": rest_targets(a),
        }
    return result


def controller_rest(spec: str, seconds: float = 10.0, weighting: str = "uniform") -> dict:
    """The controller part of the module docstring, for a controller directory (or 'baseline')."""
    controller = load_controller(spec)
    if hasattr(controller, "exact_coordination"):
        controller = replace(controller, exact_coordination=True)
    config = replace(controller.env_config, episode_seconds=seconds)
    env = BatchedBalanceEnv(1, config, controller.coordinator(), seed=0)
    env.coordination_log = []
    steps = round(SWAY_WINDOW_S * config.control_hz)
    window = ActivationWindow(1, steps, env.step_activation.shape[1])
    obs = env.reset(initial_ankle=np.array([[REFERENCE_ANKLE_RAD, 0.0]]))
    while env.alive[0]:
        obs, *_ = env.step(controller.targets(obs))
        window.add(np.array([0]), env.step_activation)
    reason = TERMINATION_REASONS[int(env.reason[0])]
    if reason != "time_limit":
        return {"controller": spec, "seconds": seconds, "reason": reason}
    A, b, tau = (np.concatenate([e[j] for e in env.coordination_log[-steps:]]).astype(float) for j in range(3))
    joints = np.degrees(env.joint_angles()[0])  # pelvis tilt, then hip, knee, ankle right and left
    pose = 0.5 * (joints[1:4] + joints[4:7])
    static = static_rest_solution(*pose, weightings=(weighting,))
    mean_tau = solve_rest(A.mean(0)[None], b.mean(0)[None], tau.mean(0)[None], weighting)[0]
    along = solve_rest(A, b, tau, weighting).mean(0)
    trial = window.mean(0)
    return {
        "controller": spec,
        "coordinator": "exact",
        "weighting": weighting,
        "seconds": seconds,
        "reason": reason,
        "window_s": SWAY_WINDOW_S,
        "resting_pose_deg": {"pelvis_tilt": round(float(joints[0]), 3), **named(("hip", "knee", "ankle"), pose)},
        "desired_torque_nm": {
            "mean": named(SIDED_JOINT_NAMES, tau.mean(0)),
            "sd": named(SIDED_JOINT_NAMES, tau.std(0)),
        },
        "static_holding_torque_nm": static["holding_torque_nm"],
        "activation": {
            "static_at_resting_pose": static["weightings"][weighting]["activation"],
            "for_mean_desired_torque": named(SIDED_MUSCLE_NAMES, mean_tau),
            "mean_of_per_step_solutions": named(SIDED_MUSCLE_NAMES, along),
            "trial": named(SIDED_MUSCLE_NAMES, trial),
        },
        "sum": {
            "static_at_resting_pose": static["weightings"][weighting]["sum"],
            "for_mean_desired_torque": round(float(mean_tau.sum()), 4),
            "mean_of_per_step_solutions": round(float(along.sum()), 4),
            "trial": round(float(trial.sum()), 4),
        },
        "samples": len(A),
    }


def rest_muscles(
    pose_deg: tuple[float, float, float] = TARGET_POSE_DEG,
    controllers: tuple[str, ...] = (),
    seconds: float = 10.0,
) -> dict:
    """`balance rest-muscles`: the static solution at pose_deg (hip, knee, ankle) for every weighting and,
    for each controller, its resting pose's static solution beside its own activations."""
    return {
        "static": static_rest_solution(*pose_deg),
        "controllers": {spec: controller_rest(spec, seconds) for spec in controllers},
    }
