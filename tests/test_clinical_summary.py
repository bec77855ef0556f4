"""The clinical summary on real regions: the first-generation method 1's profile regions at matched
1000-trial sampling (trained/experiments/gen1_method1, frozen, so that the figures below stay theirs)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from shapely.geometry import box

from engine.region.geometry import from_geojson
from engine.region.summary import FOOT_LENGTH_M, clinical_summary, reading

METHOD1 = Path(__file__).parents[1] / "trained" / "experiments" / "gen1_method1"


def pbr(directory: Path):
    return from_geojson(json.loads((directory / "region.json").read_text())["polygons"]["pbr"])


@pytest.fixture(scope="module")
def healthy():
    return pbr(METHOD1 / "profiles" / "healthy")


def test_foot_length_is_heel_to_toe():
    assert pytest.approx(0.199) == FOOT_LENGTH_M


def test_healthy_against_itself_is_complete(healthy):
    s = clinical_summary(healthy, healthy)
    assert s["area_pct_of_reference"] == pytest.approx(100.0)
    assert s["reading"] == "within the healthy range"
    assert s["lost"]["total_pct"] == pytest.approx(0.0, abs=1e-9)
    assert "No part of the reference region is missing" in s["text"]


def test_weak30_loses_its_backward_reach(healthy):
    s = clinical_summary(pbr(METHOD1 / "profiles" / "weak30"), healthy)
    assert s["area_pct_of_reference"] == pytest.approx(89.1, abs=0.1)
    assert s["reach"]["forward_cm"] == pytest.approx(4.77, abs=0.01)
    assert s["reach"]["backward_cm"] == pytest.approx(2.65, abs=0.01)
    assert s["reference_reach"]["backward_cm"] == pytest.approx(4.4, abs=0.05)
    assert s["reach"]["backward_foot_share"] == pytest.approx(0.0265 / 0.199, abs=1e-3)
    lost = s["lost"]
    assert lost["moving_backward_pct"] > 4 * lost["moving_forward_pct"]  # lost while moving backward
    assert lost["moving_forward_pct"] + lost["moving_backward_pct"] == pytest.approx(lost["total_pct"])
    assert lost["ahead_of_ankle_pct"] + lost["behind_ankle_pct"] == pytest.approx(lost["total_pct"])
    assert "89% of the healthy reference" in s["text"] and "2.7 cm behind" in s["text"]
    # The area alone would read "within the healthy range"; 61% of the backward reach left reads reduced.
    assert s["limiting_figure"] == "backward reach"
    assert s["limiting_pct_of_reference"] == pytest.approx(100 * 2.65 / 4.4, abs=1.0)
    assert s["reading"] == "reduced" and "backward reach 61% of the healthy one: reduced" in s["text"]
    assert any("not a diagnosis" in c for c in s["caveats"]) and any("75 kg" in c for c in s["caveats"])


def test_unmatched_reference_makes_a_healthy_region_look_reduced(healthy):
    """The 10,000-trial reference's alpha shape is larger than a 1000-trial healthy region's."""
    s = clinical_summary(healthy, pbr(METHOD1 / "reference"))
    assert s["area_pct_of_reference"] == pytest.approx(61.3, abs=0.1)
    assert s["reading"] == "reduced"


def test_reading_thresholds():
    assert [reading(p) for p in (120, 80, 79.9, 50, 49.9, 0)] == [
        "within the healthy range",
        "within the healthy range",
        "reduced",
        "reduced",
        "markedly reduced",
        "markedly reduced",
    ]


def test_region_off_the_zero_velocity_line_has_no_reach(healthy):
    s = clinical_summary(box(-0.02, 0.1, 0.02, 0.2), healthy)
    assert s["reach"]["forward_cm"] == 0.0 and s["reach"]["backward_cm"] == 0.0
    assert s["reading"] == "markedly reduced"


def test_a_region_that_starts_at_the_ankle_reads_no_minus_zero(healthy):
    """A region whose zero-velocity edge is the ankle itself (x_min = -0.0 after rounding) reads 0.0 cm."""
    s = clinical_summary(box(-0.0, -0.3, 0.08, 0.3), healthy)
    assert s["reach"]["backward_cm"] == 0.0 and "to 0.0 cm behind it" in s["text"] and "-0.0" not in s["text"]
