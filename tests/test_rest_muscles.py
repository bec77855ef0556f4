"""Muscle use at rest: Eq. 7 for the torques that hold a standing pose (static inverse dynamics, weightings),
and the activations trials come to rest with (evaluate, report, rest-muscles). Real model, shipped controllers."""

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pytest
from scipy.optimize import lsq_linear

from engine.analyses.rest_muscles import muscle_terms_at_rest, static_rest_solution
from engine.control.controller import load_controller
from engine.model.compiled import SIDED_MUSCLE_NAMES, load_model, model_index
from engine.model.constants import GRAVITY
from engine.sim.balance_env import BatchedBalanceEnv
from engine.sim.coordination import (
    ExactCoordinator,
    activation_weights,
)
from engine.sim.muscles import MuscleParameters, activation_step
from engine.sim.rsi import REFERENCE_ANKLE_RAD
from engine.sim.statics import contact_geoms, standing_qpos, static_holding
from engine.trials.episodes import ActivationWindow
from engine.trials.evaluate import rest_targets

ROOT = Path(__file__).parents[1]
SOLEUS_R, SOLEUS_L = SIDED_MUSCLE_NAMES.index("soleus_r"), SIDED_MUSCLE_NAMES.index("soleus_l")


# ----------------------------------------------------------------------------------------- Eq. 7 at rest
def test_holding_torques_balance_the_feet_by_hand():
    m = load_model()
    qpos = standing_qpos(m, 0.0, 0.0, REFERENCE_ANKLE_RAD)
    held = static_holding(m, qpos)
    weight = m.body_subtreemass[1] * GRAVITY
    assert held["ground"].sum() == pytest.approx(weight, rel=1e-9)
    assert np.all(held["ground"] > 0) and np.abs(held["root_residual"]).max() < 1e-8
    np.testing.assert_allclose(held["tau"][:3], held["tau"][3:], atol=1e-9)  # symmetric pose, symmetric torques
    # Each foot is in equilibrium on its own: ankle torque + ground moment about the ankle - foot weight's = 0.
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(m, d)
    ix = model_index(m)
    for side, foot in enumerate(ix.foot_bodies):
        ankle_x = d.xpos[foot, 0]
        geoms = [g for g in contact_geoms(m) if m.geom_bodyid[g] == foot]
        forces = held["ground"][[list(contact_geoms(m)).index(g) for g in geoms]]
        ground_moment = sum(f * (d.geom_xpos[g, 0] - ankle_x) for g, f in zip(geoms, forces, strict=True))
        foot_moment = m.body_mass[foot] * GRAVITY * (d.xipos[foot, 0] - ankle_x)
        assert held["tau"][3 * side + 2] == pytest.approx(-ground_moment + foot_moment, abs=1e-6)
    # The COM is in front of the ankle: the ankles must plantarflex (negative), about 24 N m each.
    assert -30 < held["tau"][2] < -15


def test_static_muscle_terms_are_the_environments():
    env = BatchedBalanceEnv(1, seed=0)
    env.reset(initial_ankle=np.array([[REFERENCE_ANKLE_RAD, 0.0]]))
    A_env, b_env, _ = env.coordination_terms(np.array([0]))
    A, b = muscle_terms_at_rest(env.model, env.qpos[0])
    np.testing.assert_allclose(A, A_env[0], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(b, b_env[0], rtol=1e-9, atol=1e-9)


def test_eq7_at_rest_uses_no_antagonist_and_weightings_move_load_between_plantarflexors():
    straight = static_rest_solution(0.0, 0.0, float(np.degrees(REFERENCE_ANKLE_RAD)))
    uniform = straight["weightings"]["uniform"]
    a = np.array([uniform["activation"][n] for n in SIDED_MUSCLE_NAMES])
    np.testing.assert_allclose(a[:9], a[9:], atol=1e-6)
    assert uniform["activation"]["tib_ant_r"] < 1e-3  # no dorsiflexor against the plantarflexors
    assert 0.1 < uniform["sum"] < 1.0 and uniform["targets"]["sum"]["met"]
    assert max(abs(e) for e in uniform["torque_error_nm"].values()) < 0.5  # the torques are produced
    # Straight knees need a knee flexion torque: gastrocnemius (knee flexor and plantarflexor) takes the
    # ankle load ahead of soleus.
    assert straight["holding_torque_nm"]["knee_angle_r"] < -5
    assert uniform["activation"]["gastroc_r"] > uniform["activation"]["soleus_r"] > 0.005
    # Weighting by volume penalises soleus (257 against 150 N m of peak force x fibre length) more; by peak
    # force the cheapest muscle, biceps femoris short head (804 N), takes over the knee flexion.
    by = straight["weightings"]
    ratio = {w: v["activation"]["soleus_r"] / v["activation"]["gastroc_r"] for w, v in by.items()}
    assert ratio["volume"] < ratio["uniform"]
    assert by["peak_force"]["activation"]["bifemsh_r"] > 2 * by["uniform"]["activation"]["bifemsh_r"]
    # At method 1's resting posture (its evaluation's mean final joint angles) the knee needs little torque:
    # with OpenSim's Millard curves the paper's objective shares the ankle load almost evenly between
    # soleus and gastrocnemius (0.038 against 0.044), uses no dorsiflexor and stays far below a summed
    # activation of 1; either weighting moves more of it to gastrocnemius.
    rest = static_rest_solution(-1.74, -1.35, 5.198)["weightings"]
    targets = rest["uniform"]["targets"]
    assert targets["sum"]["met"] and targets["tib_ant_max"]["met"] and targets["largest_side_difference"]["met"]
    share = {w: v["activation"]["soleus_r"] / v["activation"]["gastroc_r"] for w, v in rest.items()}
    assert 0.7 < share["uniform"] < 1.0
    assert share["volume"] < share["uniform"] and share["peak_force"] < share["uniform"]


def test_exact_coordinator_weights_solve_the_weighted_problem(rng):
    p = MuscleParameters.from_tables()
    weights = activation_weights("volume", p.max_force, p.optimal_length)
    assert weights.mean() == pytest.approx(1.0) and weights[SOLEUS_R] > weights[SIDED_MUSCLE_NAMES.index("gastroc_r")]
    A = rng.normal(0.0, 40.0, (4, 6, 18))
    b = rng.normal(0.0, 5.0, (4, 6))
    tau = rng.normal(0.0, 30.0, (4, 6))
    a = ExactCoordinator(weights=weights).excitations(A, b, tau)
    for i in range(4):
        stacked = np.vstack([A[i] / 100.0, np.diag(np.sqrt(0.01 * weights))])
        target = np.concatenate([(tau[i] - b[i]) / 100.0, np.zeros(18)])
        np.testing.assert_allclose(a[i], lsq_linear(stacked, target, bounds=(0.0, 1.0)).x, atol=1e-6)
    assert np.abs(a - ExactCoordinator().excitations(A, b, tau)).max() > 0.01  # the weighting matters


def test_rest_targets_on_hand_made_activations():
    a = np.zeros(18)
    a[[SOLEUS_R, SOLEUS_L]] = 0.05
    assert rest_targets(a)["all_met"]
    a[SIDED_MUSCLE_NAMES.index("gastroc_l")] = 0.06  # left gastrocnemius above soleus, and 0.06 off its right
    checks = rest_targets(a)
    assert not checks["soleus_lead_over_other_plantarflexors"]["met"]
    assert checks["soleus_lead_over_other_plantarflexors"]["value"] == {"r": 0.05, "l": -0.01}
    assert not checks["largest_side_difference"]["met"] and checks["sum"]["met"] and not checks["all_met"]


def test_rest_muscles_cli_finds_the_shipped_method1_resting_as_eq7_would(tmp_path):
    """The first generation's chatter made Eq. 7 spend 2-4 times the static activation at rest; the second
    generation's desired torques at rest are steady, so the trial's activations are the static solution's."""
    out = tmp_path / "rest.json"
    args = ["rest-muscles", "--controller", "trained/method1", "--seconds", "3", "--out", str(out), "--json"]
    run = subprocess.run([sys.executable, "-m", "engine.cli", *args], capture_output=True, text=True, cwd=ROOT)
    assert run.returncode == 0, run.stderr
    result = json.loads(out.read_text())
    assert set(result["static"]["weightings"]) == {"uniform", "volume", "peak_force"}
    method1 = result["controllers"]["trained/method1"]
    assert method1["reason"] == "time_limit"
    sums = method1["sum"]
    assert sums["trial"] < 0.5
    for name in ("for_mean_desired_torque", "mean_of_per_step_solutions", "trial"):
        assert abs(sums[name] - sums["static_at_resting_pose"]) < 0.03, name
    assert method1["activation"]["trial"]["tib_ant_r"] < 0.01


# ----------------------------------------------------------------------------------------- resting activations
class StepCoordinator:
    """Excitation 0.2 for every muscle during the first control step, 0.8 after it."""

    def __init__(self, substeps: int):
        self.calls, self.substeps = 0, substeps

    def excitations(self, A: np.ndarray, b: np.ndarray, tau: np.ndarray) -> np.ndarray:
        self.calls += 1
        return np.full((A.shape[0], 18), 0.2 if self.calls <= self.substeps else 0.8)

    def reset(self, mask: np.ndarray) -> None:
        pass


def test_step_activation_is_the_mean_over_the_physics_steps():
    env = BatchedBalanceEnv(1, seed=0, coordinator=StepCoordinator(20))
    obs = env.reset(initial_ankle=np.array([[REFERENCE_ANKLE_RAD, 0.0]]))
    target = np.tile(env.config.target_posture, (1, 1))
    env.step(target)
    np.testing.assert_allclose(env.step_activation[0], 0.2)  # the first step starts at its excitation
    env.step(target)
    p, a, expected = env.muscles, np.full(18, 0.2), []
    for _ in range(env.substeps):
        a = activation_step(p, a, np.full(18, 0.8), env.dt)
        expected.append(a)
    np.testing.assert_allclose(env.step_activation[0], np.mean(expected, axis=0), rtol=1e-12)
    assert 0.5 < env.step_activation[0, 0] < 0.8 and obs.shape == (1, 28)


def test_activation_window_keeps_the_latest_steps():
    window = ActivationWindow(2, 3, 1)
    for k in range(5):
        window.add(np.array([0]), np.array([[float(k)], [0.0]]))
    window.add(np.array([1]), np.array([[0.0], [7.0]]))
    assert window.mean(0)[0] == pytest.approx(3.0)  # steps 2, 3, 4
    assert window.mean(1)[0] == pytest.approx(7.0)
    window.clear(np.array([0]))
    assert window.mean(0)[0] == 0.0


@pytest.fixture(scope="module")
def short_method1_trials():
    from engine.trials.episodes import run_trials

    controller = load_controller("trained/method1")
    timed = replace(controller, env_config=replace(controller.env_config, episode_seconds=3.0))
    initial = np.array([[np.radians(5.0), 0.0], [np.radians(6.0), 0.0]])
    return run_trials(timed, initial, n_envs=2, keep_trajectories=True, full_history=True)


def test_shipped_method1_rests_on_both_soleus_without_co_contraction(short_method1_trials):
    from engine.trials.evaluate import summarise

    rest = summarise(short_method1_trials)["rest_activation"]
    median = rest["median"]
    assert rest["successes"] == 2 and set(median) == set(SIDED_MUSCLE_NAMES)
    assert median["soleus_l"] > 0.02 and median["soleus_r"] > 0.02  # the first generation's left soleus was 0
    assert rest["sum_median"] < 1.0 and max(median["tib_ant_r"], median["tib_ant_l"]) < 0.05
    assert rest["targets"]["largest_side_difference"]["met"]


def test_report_plots_the_resting_activations_beside_the_recovery(short_method1_trials):
    from engine.analyses.paper_report import lean_series
    from engine.pages.report import lean_figure

    series = json.loads(json.dumps(lean_series(short_method1_trials)))  # as report.json holds it
    fig = lean_figure(series, "two short trials")
    bars = [t for t in fig.data if t.type == "bar"]
    assert [b.name for b in bars] == ["at rest, r", "at rest, l"]
    median = np.median(short_method1_trials.final_activation, axis=0)
    np.testing.assert_allclose(bars[0].x, median[:9], rtol=1e-4)  # report.json keeps 5 significant digits
    np.testing.assert_allclose(bars[1].x, median[9:], rtol=1e-4)
