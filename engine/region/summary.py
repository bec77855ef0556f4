"""A balance region read against a healthy reference, in figures a clinician can use.

Pure geometry: the PBR of a region and of a reference (shapely polygons in the (x m, v m/s) plane) in, a dict
of percentages, centimetres and a three-level reading out. Which reference is fair (the same strategy, trial
count and seed) is decided by the caller; an alpha shape of fewer sampled points is smaller, so a reference
sampled more densely than the region makes the region look worse than it is.
"""

from __future__ import annotations

from shapely.geometry import box
from shapely.geometry.base import BaseGeometry

from engine.region.geometry import area_by_velocity_sign, zero_velocity_range
from engine.region.margins import HEEL_M, TOE_M

FOOT_LENGTH_M = TOE_M - HEEL_M  # 0.199 m: heel 4.9 cm behind, toes 15 cm in front of the ankle
WITHIN_HEALTHY_PCT = 80.0  # the limiting figure at or above this share of the reference: within the healthy range
MARKEDLY_REDUCED_PCT = 50.0  # below this share: markedly reduced; in between: reduced
READINGS = (
    (WITHIN_HEALTHY_PCT, "within the healthy range"),
    (MARKEDLY_REDUCED_PCT, "reduced"),
    (0.0, "markedly reduced"),
)
THRESHOLDS = (
    "the reading follows the lowest of PBR area, forward reach and backward reach, each as a share of the "
    "reference's; "
    f"within the healthy range: at least {WITHIN_HEALTHY_PCT:.0f}% of the reference; "
    f"reduced: {MARKEDLY_REDUCED_PCT:.0f}% to {WITHIN_HEALTHY_PCT:.0f}%; "
    f"markedly reduced: below {MARKEDLY_REDUCED_PCT:.0f}%"
)
CAVEATS = (
    "A model-based estimate from simulations of an 18-muscle, 75 kg adult model with the subject's profile; "
    "not a measurement of the person and not a diagnosis.",
    "Figures are for standing on both feet after a perturbation of the centre of mass in the sagittal plane.",
)
_BOUND = 100.0


def reading(share_pct: float) -> str:
    """The three-level reading of a figure (area or reach) given as a percentage of the reference's."""
    return next(label for threshold, label in READINGS if share_pct >= threshold)


def _limiting_figure(area_pct: float, reach: dict, reference_reach: dict) -> tuple[str, float]:
    """The lowest of area and the two reaches as a share of the reference's: a region can keep its area
    and still lose most of one direction (a weakened patient recovers less from backward leans)."""
    figures = {"area": area_pct}
    for direction in ("forward", "backward"):
        if reference_reach[f"{direction}_cm"] > 0:
            figures[f"{direction} reach"] = _share(reach[f"{direction}_cm"], reference_reach[f"{direction}_cm"])
    name = min(figures, key=figures.__getitem__)
    return name, figures[name]


def zero_velocity_reach(region: BaseGeometry) -> dict:
    """Reach along the zero-velocity line: forward (toes) and backward (heel), cm and share of foot length."""
    cut = zero_velocity_range(region)
    # max(0.0, x), not max(x, 0.0): max keeps its first of equal arguments, and -0.0 printed "-0.0 cm"
    forward = max(0.0, cut["x_max_m"]) if cut["x_max_m"] is not None else 0.0
    backward = max(0.0, -cut["x_min_m"]) if cut["x_min_m"] is not None else 0.0
    return {
        "forward_cm": 100.0 * forward,
        "backward_cm": 100.0 * backward,
        "forward_foot_share": forward / FOOT_LENGTH_M,
        "backward_foot_share": backward / FOOT_LENGTH_M,
        "total_foot_share": (forward + backward) / FOOT_LENGTH_M,
    }


def _share(part: float, whole: float) -> float:
    return 100.0 * part / whole if whole > 0 else 0.0


def area_lost(region: BaseGeometry, reference: BaseGeometry) -> dict:
    """Where the reference's area is missing from the region, as % of the reference area."""
    lost = reference.difference(region)
    whole = reference.area
    by_sign = area_by_velocity_sign(lost, _BOUND)
    forward = lost.intersection(box(0.0, -_BOUND, _BOUND, _BOUND)).area
    backward = lost.intersection(box(-_BOUND, -_BOUND, 0.0, _BOUND)).area
    return {
        "total_pct": _share(lost.area, whole),
        "moving_forward_pct": _share(by_sign["v_positive"], whole),
        "moving_backward_pct": _share(by_sign["v_negative"], whole),
        "ahead_of_ankle_pct": _share(forward, whole),
        "behind_ankle_pct": _share(backward, whole),
    }


def _where_lost_text(lost: dict) -> str:
    if lost["total_pct"] < 1.0:
        return "No part of the reference region is missing."
    velocity = "forward" if lost["moving_forward_pct"] >= lost["moving_backward_pct"] else "backward"
    position = "ahead of" if lost["ahead_of_ankle_pct"] >= lost["behind_ankle_pct"] else "behind"
    return (
        f"{lost['total_pct']:.0f}% of the reference region is missing, mostly while moving {velocity} "
        f"({lost['moving_forward_pct']:.0f}% moving forward, {lost['moving_backward_pct']:.0f}% moving backward) "
        f"and {position} the ankle ({lost['ahead_of_ankle_pct']:.0f}% ahead, {lost['behind_ankle_pct']:.0f}% behind)."
    )


def clinical_summary(region: BaseGeometry, reference: BaseGeometry) -> dict:
    """PBR of a region against the PBR of a healthy reference: area %, reach, where it was lost, a reading."""
    area_pct = _share(region.area, reference.area)
    reach, reference_reach = zero_velocity_reach(region), zero_velocity_reach(reference)
    lost = area_lost(region, reference)
    limiting, limiting_pct = _limiting_figure(area_pct, reach, reference_reach)
    level = reading(limiting_pct)
    also = "" if limiting == "area" else f", and its {limiting} {limiting_pct:.0f}% of the healthy one"
    text = (
        f"The region of recoverable states is {area_pct:.0f}% of the healthy reference{also}: {level}. "
        f"Standing still, the centre of mass can be recovered from {reach['forward_cm']:.1f} cm in front of the "
        f"ankle (healthy {reference_reach['forward_cm']:.1f} cm) to {reach['backward_cm']:.1f} cm behind it "
        f"(healthy {reference_reach['backward_cm']:.1f} cm), {100 * reach['total_foot_share']:.0f}% of the foot's "
        f"length. {_where_lost_text(lost)}"
    )
    return {
        "area_pct_of_reference": area_pct,
        "area": float(region.area),
        "reference_area": float(reference.area),
        "reading": level,
        "limiting_figure": limiting,
        "limiting_pct_of_reference": limiting_pct,
        "thresholds": THRESHOLDS,
        "reach": reach,
        "reference_reach": reference_reach,
        "foot_length_cm": 100.0 * FOOT_LENGTH_M,
        "lost": lost,
        "text": text,
        "caveats": list(CAVEATS),
    }
