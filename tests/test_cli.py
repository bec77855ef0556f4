"""The `balance` command line as a user runs it."""

import csv
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).parents[1]


def _balance(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "engine.cli", *args], capture_output=True, text=True, cwd=ROOT)


def test_model_report_json():
    out = _balance("model", "report", "--json")
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    for key in (
        "total_mass_kg",
        "com_height_m",
        "pelvis_height_m",
        "n_muscles",
        "n_dof",
        "timestep_s",
        "knee",
        "foot_contact_points_relative_to_ankle",
    ):
        assert key in report


def test_simulate_writes_time_series_and_html(tmp_path):
    out = _balance("simulate", "--ankle-deg", "5", "--seconds", "0.5", "--out", str(tmp_path), "--json")
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert result["reason"] in ("time_limit", "fall", "slide", "lift")
    with (tmp_path / "com.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 16  # initial state + 15 control steps at 30 Hz
    assert float(rows[0]["com_x_m"]) > 0.0  # a forward lean puts the COM in front of the ankle
    with (tmp_path / "activations.csv").open() as f:
        header = next(csv.reader(f))
    assert len(header) == 19 and "soleus_r" in header
    html = (tmp_path / "trial.html").read_text()
    assert "Plotly.newPlot" in html and len(html) > 1_000_000  # plotly.js is inlined
    assert '<script src="http' not in html


def test_simulate_rejects_out_of_range_input(tmp_path):
    out = _balance("simulate", "--ankle-deg", "95", "--out", str(tmp_path))
    assert out.returncode == 2
    assert "--ankle-deg must be a finite number in [-40, 40]" in out.stderr
    assert not any(tmp_path.iterdir())
    out = _balance("simulate", "--ankle-deg", "nan", "--out", str(tmp_path))
    assert out.returncode == 2 and "--ankle-deg" in out.stderr
