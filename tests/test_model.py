"""The generated MJCF against the OpenSim model's own numbers."""

import csv
import json
import re
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from engine.analyses.model_report import POSE_COLUMNS, RESULT_COLUMNS, model_report, moment_arm_rows
from engine.model.compiled import model_path
from engine.model.mjcf import ModelOptions, build_mjcf
from engine.model.tables import MODELS_DIR

REFERENCE = MODELS_DIR / "reference" / "gait10dof18musc_moment_arms.csv"


@pytest.mark.parametrize("variant", ["planar", "free"])
def test_committed_xml_is_what_the_generator_writes(variant):
    """The same text, except that a number written with 5 decimals may differ by one in its last digit: the
    generator's fits round at that digit, and numpy/scipy releases move a value across a rounding boundary."""
    committed, generated = model_path(variant).read_text(), build_mjcf(ModelOptions(pelvis_joint=variant))
    number = re.compile(r"-?\d+\.\d+(?:e-?\d+)?")
    assert number.sub("#", committed) == number.sub("#", generated)
    pairs = list(zip(number.findall(committed), number.findall(generated), strict=True))
    assert max(abs(float(a) - float(b)) for a, b in pairs) <= 1.01e-5


def test_free_pelvis_variant_has_six_pelvis_dofs():
    m = mujoco.MjModel.from_xml_string(build_mjcf(ModelOptions(pelvis_joint="free")))
    assert (m.nq, m.nv, m.nu) == (13, 12, 18)


def test_mass_and_upright_com(model):
    report = model_report()
    assert report["total_mass_kg"] == pytest.approx(75.1646, abs=1e-4)
    assert report["pelvis_height_m"] == pytest.approx(0.965)
    assert report["com_height_m"] == pytest.approx(0.988, abs=0.001)
    assert (report["n_muscles"], report["n_dof"]) == (18, 9)
    assert report["timestep_s"] == pytest.approx(1 / 600)
    contacts = report["foot_contact_points_relative_to_ankle"]
    assert contacts["heel"]["forward_m"] == pytest.approx(-0.049)
    assert contacts["toe_medial"]["forward_m"] == pytest.approx(0.15)
    assert contacts["toe_medial"]["lateral_m"] != pytest.approx(contacts["toe_lateral"]["lateral_m"])


def test_joint_limits_come_from_the_osim(model):
    knee = model.joint("knee_angle_r").range
    assert knee == pytest.approx([-2.0944, 0.174533])
    assert model.joint("ankle_angle_l").range == pytest.approx([-1.5708, 1.5708])


def _reference_rows():
    with REFERENCE.open() as f:
        return list(csv.DictReader(f))


def test_moment_arms_and_lengths_within_3mm_rms():
    rows = [
        r
        for r in _reference_rows()
        if abs(float(r["hip_flexion_r_deg"])) <= 30
        and -40 <= float(r["knee_angle_r_deg"]) <= 10
        and abs(float(r["ankle_angle_r_deg"])) <= 30
    ]
    poses = np.unique(np.array([[float(r[c]) for c in POSE_COLUMNS] for r in rows]), axis=0)
    ours = {(tuple(float(r[c]) for c in POSE_COLUMNS), r["muscle"]): r for r in moment_arm_rows(poses)}
    errors: dict[str, list[np.ndarray]] = {}
    for r in rows:
        mine = ours[(tuple(float(r[c]) for c in POSE_COLUMNS), r["muscle"])]
        errors.setdefault(r["muscle"], []).append(np.array([mine[c] - float(r[c]) for c in RESULT_COLUMNS]))
    assert len(errors) == 9
    for muscle, e in errors.items():
        e = np.array(e)
        spans = (
            np.abs(np.array([[float(r[c]) for c in RESULT_COLUMNS[1:]] for r in rows if r["muscle"] == muscle])).max(
                axis=0
            )
            > 1e-4
        )
        rms = np.sqrt(np.mean(e**2, axis=0))
        assert rms[0] <= 0.003, f"{muscle} length RMS {rms[0] * 1000:.2f} mm"
        for joint, err in zip(RESULT_COLUMNS[1:], rms[1:], strict=True):
            if spans[RESULT_COLUMNS[1:].index(joint)]:
                assert err <= 0.003, f"{muscle} {joint} RMS {err * 1000:.2f} mm"


def test_report_gives_the_muscle_force_errors_alone_and_through_the_geometry():
    fidelity = model_report()["muscles_vs_opensim"]
    forces = fidelity["force_rms_pct_of_peak_at_a_0_0.5_1"]
    assert set(forces["whole_chain"]) == set(forces["muscle_alone"]) and len(forces["muscle_alone"]) == 9
    assert max(max(v) for v in forces["muscle_alone"].values()) <= 0.5
    # The MJCF's length errors (1.3 mm RMS at most) move the quadriceps along their steep ascending limbs:
    # the chain's force error is a measurement (the model report's figures), bounded here against regressions.
    assert max(max(v) for v in forces["whole_chain"].values()) <= 5.0
    assert fidelity["minimum_activation"]["osim"] == 0.01 and not fidelity["minimum_activation"]["applied"]


def test_moment_arms_cli_matches_reference_columns(tmp_path):
    poses = tmp_path / "poses.csv"
    poses.write_text(",".join(POSE_COLUMNS) + ",extra\n0,0,0,x\n15,-20,10,y\n")
    out = subprocess.run(
        [sys.executable, "-m", "engine.cli", "model", "moment-arms", "--poses", str(poses), "--json"],
        capture_output=True,
        text=True,
        check=True,
        cwd=Path(__file__).parents[1],
    )
    rows = json.loads(out.stdout)
    assert len(rows) == 18
    assert set(rows[0]) == {*POSE_COLUMNS, "muscle", *RESULT_COLUMNS}
    vasti = next(r for r in rows if r["muscle"] == "vasti_r" and r["knee_angle_r_deg"] == 0)
    assert vasti["moment_arm_knee_angle_r_m"] > 0.03  # vasti extend the knee (OpenSim sign)
