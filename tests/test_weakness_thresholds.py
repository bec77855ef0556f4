"""The Pai-Patton comparison's rule for when a region starts to shrink (engine.analyses.weakness_thresholds)."""

from engine.analyses.weakness_thresholds import first_shrinking_scale, group_profile, shrinks

HEALTHY = {"area": 0.16, "forward_m": 0.127, "backward_m": -0.004}


def test_a_region_shrinks_by_area_or_by_its_zero_velocity_length_not_by_a_reach_near_the_ankle():
    assert not shrinks({"area": 0.155, "forward_m": 0.127, "backward_m": 0.0}, HEALTHY)  # -3%, length -3%
    assert shrinks({"area": 0.15, "forward_m": 0.127, "backward_m": -0.004}, HEALTHY)  # area -6%
    assert shrinks({"area": 0.16, "forward_m": 0.115, "backward_m": -0.004}, HEALTHY)  # length -9%
    assert shrinks({"error": "cannot stand"}, HEALTHY)


def test_the_threshold_is_the_highest_scale_that_shrinks():
    rows = {
        "1.0": HEALTHY,
        "0.8": {"area": 0.165, "forward_m": 0.13, "backward_m": -0.006},
        "0.5": {"area": 0.14, "forward_m": 0.127, "backward_m": 0.007},
        "0.2": {"error": "cannot stand"},
    }
    assert first_shrinking_scale(rows, HEALTHY) == 0.5
    assert first_shrinking_scale({"1.0": HEALTHY, "0.8": rows["0.8"]}, HEALTHY) is None
    assert group_profile("dorsiflexors", 0.5).muscle_strength == {"tib_ant": 0.5}
