"""The transcribed tables and our OpenSim kinematics reproduce OpenSim's own lengths."""

import csv

import numpy as np

from engine.model import leg_kinematics as lk
from engine.model.tables import MODELS_DIR, load_tables


def test_opensim_lengths_reproduced_from_the_tables():
    t = load_tables()
    with (MODELS_DIR / "reference" / "gait10dof18musc_moment_arms.csv").open() as f:
        rows = list(csv.DictReader(f))
    knee = lk.opensim_tibia_origin(t)
    for muscle in t.muscles:
        mine = [r for r in rows if r["muscle"] == f"{muscle.name}_r"]
        pose = np.radians(
            [[float(r[c]) for c in ("hip_flexion_r_deg", "knee_angle_r_deg", "ankle_angle_r_deg")] for r in mine]
        )
        length = lk.path_length(t, t.points_of(muscle.name), pose, knee)
        assert np.abs(length - [float(r["mtu_length_m"]) for r in mine]).max() < 1e-5, muscle.name


def test_knee_spline_matches_the_tabulated_tibia_path():
    t = load_tables()
    origin = lk.opensim_tibia_origin(t)(np.radians([-45.0, -90.0]))
    assert np.allclose(origin[:, :2], [[0.00273, -0.40188], [0.00326, -0.41399]], atol=1e-5)
