"""`balance model strength` as a user runs it."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).parents[1]


def _balance(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "engine.cli", *args], capture_output=True, text=True, cwd=ROOT)


def test_model_strength_gives_torques_norms_and_sources(tmp_path):
    profile = tmp_path / "weak_left_calf.json"
    profile.write_text(json.dumps({"joint_strength": {"ankle_plantarflexion_l": {"fraction_of_norm": 0.5}}}))
    args = ("model", "strength", "--height-m", "1.62", "--mass-kg", "64", "--sex", "female", "--json")
    out = _balance(*args, "--profile", str(profile))
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert result["body"] == {"height_m": 1.62, "mass_kg": 64.0, "sex": "female"}
    assert "Anderson" in result["norm_source"] and "Table 3" in result["norm_source"]
    rows = {(r["action"], r["side"]): r for r in result["actions"]}
    assert len(rows) == 12
    for (action, side), row in rows.items():
        assert set(row["posture_deg"]) == {"hip_flexion", "knee_angle", "ankle_angle"}
        assert abs(row["torque_nm_per_kg"] - row["torque_nm"] / 64.0) < 1e-3
        expected = 0.5 if (action, side) == ("ankle_plantarflexion", "l") else 1.0
        if action != "knee_flexion" or side == "r":  # the left gastrocnemius also flexes the left knee
            assert abs(row["ratio"] - expected) < 0.01, (action, side, row["ratio"])
    assert rows[("ankle_plantarflexion", "r")]["paper_model_nm"] > 1.3 * rows[("ankle_plantarflexion", "r")]["norm_nm"]
    assert result["from_measures"]["soleus_l"] == ["ankle_plantarflexion_l: 0.5 of the norm = 52.9 N m"]
    assert "soleus_r" not in result["from_measures"]


def test_model_strength_rejects_a_body_out_of_range():
    out = _balance("model", "strength", "--height-m", "2.5")
    assert out.returncode == 2
    assert out.stderr.rstrip("\n").splitlines()[-1] == (
        "balance model strength: error: argument --height-m: --height-m must be a finite number in [1.4, 2.1], got 2.5"
    )
