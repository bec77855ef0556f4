"""`balance outcomes` on the shipped regions' trials: methods 1-3 and the LQR ran the same 1000 method-2 test
states (seed 0), so their outcomes compare state by state."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from engine.analyses.outcomes import outcome_overlap
from engine.model.constants import upright_omega
from engine.region.run import read_trials_csv

ROOT = Path(__file__).parents[1]
TRIALS = {
    "method1": ROOT / "trained/method1/profiles/healthy/trials.csv",
    "method2": ROOT / "trained/method2/region/trials.csv",
    "method3": ROOT / "trained/method3/region/trials.csv",
    "lqr": ROOT / "trained/lqr/region/trials.csv",
}


@pytest.fixture(scope="module")
def shipped() -> dict:
    return outcome_overlap({label: read_trials_csv(path) for label, path in TRIALS.items()}, upright_omega())


def test_the_shipped_controllers_outcomes_side_by_side(shipped):
    """The figures of docs/results.md, "Where the test states are lost"."""
    assert {k: v["successes"] for k, v in shipped["controllers"].items()} == {
        "method1": 684,
        "method2": 756,
        "method3": 753,
        "lqr": 761,
    }
    assert (shipped["recovered_by_all"], shipped["recovered_by_any"], shipped["inside_lip_limits"]) == (680, 774, 827)
    pairs = {(p["a"], p["b"]): p["states"] for p in shipped["recovered_by_a_not_b"]}
    assert pairs["lqr", "method3"] == 16 and pairs["method3", "lqr"] == 8
    by_pair = {(p["a"], p["b"]): p for p in shipped["recovered_by_a_not_b"]}
    lqr_only, method3_only = by_pair["lqr", "method3"], by_pair["method3", "lqr"]
    assert np.round(lqr_only["xcom_quartiles_m"], 3).tolist() == [-0.056, -0.051, -0.045, -0.040]
    assert lqr_only["b_ended_by"] == {"lift": 16} and method3_only["b_ended_by"] == {"lift": 8}
    assert np.round(method3_only["xcom_quartiles_m"][::3], 3).tolist() == [-0.026, 0.008]


def test_every_failure_is_behind_the_ankle_or_just_ahead_of_it(shipped):
    lost = {k: v["failure_xcom_max_m"] for k, v in shipped["controllers"].items()}
    assert max(lost[k] for k in ("method1", "method2", "method3")) == pytest.approx(-0.0123, abs=1e-4)
    assert lost["lqr"] == pytest.approx(0.0077, abs=1e-4)
    assert shipped["xcom_range_m"][1] < 0.07 < shipped["lip_limits_m"]["toe"]  # the toes' limit is never tested


def test_the_xcom_uses_the_com_state_of_the_csv():
    trials = read_trials_csv(TRIALS["method2"])
    omega = upright_omega()
    x = trials["com_x_m"] + trials["com_v_m_s"] / omega
    result = outcome_overlap({"a": trials, "b": trials}, omega)
    assert result["inside_lip_limits"] == int(((x >= -0.049) & (x <= 0.15)).sum())
    assert result["recovered_by_all"] == result["recovered_by_any"] == int(trials["success"].sum())
    assert np.isclose(result["controllers"]["a"]["success_xcom_min_m"], x[trials["success"]].min())


def test_trials_of_other_states_are_refused():
    adaptive = ROOT / "trained/method1/adaptive/trials.csv"  # 241 chosen states, not the 1000 random ones
    with pytest.raises(ValueError, match="not the initial states of method2"):
        outcome_overlap({"method2": read_trials_csv(TRIALS["method2"]), "adaptive": read_trials_csv(adaptive)}, 3.15)
    command = ["outcomes", "--trials", f"m2={TRIALS['method2']}", "--trials", "x=missing"]
    out = subprocess.run(
        [sys.executable, "-m", "engine.cli", *command],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert out.returncode == 2 and "--trials x: missing is not a file" in out.stderr
    with pytest.raises(ValueError, match=r"not a trials\.csv"):
        read_trials_csv(ROOT / "trained/method2/curve.csv")
