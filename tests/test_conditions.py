"""The condition pages: regions of one patient condition over the healthy one, from the shipped regions."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from engine.analyses.conditions import condition_result, read_region, write_condition
from engine.pages.document import PLOTLY_ASSET
from engine.pages.draw import draw_page

TRAINED = Path(__file__).parents[1] / "trained"
HEALTHY = TRAINED / "method1" / "profiles" / "healthy" / "region.json"
WEAK = TRAINED / "method1" / "profiles" / "weak30" / "region.json"
SLOW = TRAINED / "method1" / "profiles" / "slow_activation" / "region.json"


def test_a_condition_page_measures_each_region_against_the_healthy_one(tmp_path):
    regions = {"healthy": read_region(HEALTHY), "weak": read_region(WEAK), "slow": read_region(SLOW)}
    result = condition_result("weak", regions, healthy="healthy", retrained="weak")
    healthy, weak, slow = result["rows"]
    assert healthy["br_area_pct_of_healthy"] == pytest.approx(100.0)
    assert healthy["br_lost"]["total_pct"] == pytest.approx(0.0, abs=1e-9)
    assert weak["pbr_iou_with_retrained"] == pytest.approx(1.0) and weak["br_iou_with_retrained"] == pytest.approx(1.0)
    assert weak["success_rate"] == regions["weak"]["figures"]["success_rate"]
    assert weak["profile_adaptation"] == "not adapted"
    for row in (weak, slow):  # lost above and below the zero-velocity line add up to all that is lost
        lost = row["br_lost"]
        assert lost["moving_forward_pct"] + lost["moving_backward_pct"] == pytest.approx(lost["total_pct"], abs=1e-6)
    assert 0.0 < slow["pbr_iou_with_retrained"] < 1.0
    reach = regions["weak"]["figures"]["br_zero_velocity"]
    assert weak["br_reach"]["forward_cm"] == pytest.approx(100 * reach["x_max_m"])
    paths = write_condition(tmp_path, result, {"healthy": HEALTHY, "weak": WEAK, "slow": SLOW})
    page = draw_page(paths["json"], PLOTLY_ASSET)  # from condition.json and the regions it names
    assert "IoU PBR / BR with retrained" in page and page.count("<tr><th>") == 4  # the header and three regions
    assert "Plotly.newPlot" in page and "the table alone" not in page
    assert json.loads(paths["json"].read_text())["rows"][2]["label"] == "slow"
    table = paths["markdown"].read_text().splitlines()
    assert len(table) == 5 and table[3].startswith("| weak | not adapted | 67.2% |")


def test_regions_of_different_sampling_are_not_compared(tmp_path):
    reference = TRAINED / "method1" / "reference" / "region.json"  # 10,000 trials against 1000
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "engine.cli",
            "conditions",
            "--region",
            f"dense={reference}",
            "--region",
            f"weak={WEAK}",
            "--healthy",
            "dense",
            "--title",
            "t",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
    )
    assert done.returncode != 0 and "matched sampling" in done.stderr
    assert not (tmp_path / "condition.json").exists()
