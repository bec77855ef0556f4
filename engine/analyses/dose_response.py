"""`balance dose-response`: balance region area against muscle strength, for all muscles, the plantarflexors
alone and the dorsiflexors alone (both sides), beside Pai and Patton (1997).

Every point is a dense region of the same initial states (same trial count and seed), so the areas are
compared at matched sampling: an alpha shape of fewer points is smaller, and here every region has the
same points to start from. Pai and Patton's feasible region (an optimisation over a four-segment model,
no controller) starts to shrink once plantarflexor strength falls by more than about 35% or dorsiflexor
strength by more than about 51%; the strengths where each curve here first falls below 95% of its
healthy area are reported beside those.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

from engine.model.compiled import MUSCLE_NAMES
from engine.region.run import compute_region
from engine.sim.profiles import MUSCLE_GROUPS, MuscleProfile

DOSE_GROUPS: dict[str, tuple[str, ...]] = {
    "all muscles": tuple(MUSCLE_NAMES),
    "plantarflexors": MUSCLE_GROUPS["plantarflexors"],
    "dorsiflexors": MUSCLE_GROUPS["dorsiflexors"],
}
"""The curves: which muscles (both sides) are weakened."""
STRENGTHS = (1.0, 0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3)
PAI_PATTON_ONSET = {"plantarflexors": 0.65, "dorsiflexors": 0.49}
"""Strength below which Pai and Patton (1997)'s feasible region shrinks: a loss of about 35% and 51%."""
SHRINK_THRESHOLD = 0.95
"""A curve has started to shrink once its area falls below this share of the healthy area."""


def group_profile(muscles: tuple[str, ...], strength: float) -> MuscleProfile:
    """Both sides of `muscles` at `strength`, every other muscle healthy."""
    if set(muscles) == set(MUSCLE_NAMES):
        return MuscleProfile(strength=strength)
    return MuscleProfile(muscle_strength=dict.fromkeys(muscles, strength))


def dose_response(
    controller: str,
    trials: int = 500,
    seed: int = 0,
    workers: int = 2,
    strengths: tuple[float, ...] = STRENGTHS,
    progress: Callable[[str], None] | None = None,
    groups: dict[str, tuple[str, ...]] | None = None,
) -> dict:
    """The curves of the module docstring: per group, one row per strength with the region's figures."""
    say = progress or (lambda message: None)
    healthy = _row(compute_region(controller, trials, seed, MuscleProfile(), workers=workers)["json"], 1.0)
    say(f"healthy: BR area {healthy['br_area']:.4f}")
    curves: dict[str, list[dict]] = {}
    for group, muscles in (groups or DOSE_GROUPS).items():
        rows = [healthy]
        for strength in (s for s in strengths if s != 1.0):
            region = compute_region(controller, trials, seed, group_profile(muscles, strength), workers=workers)
            rows.append(_row(region["json"], strength))
            say(f"{group} at {strength:.0%}: BR area {rows[-1]['br_area']:.4f}")
        for row in rows:
            row["br_area_share"] = row["br_area"] / healthy["br_area"] if healthy["br_area"] else None
            row["pbr_area_share"] = row["pbr_area"] / healthy["pbr_area"] if healthy["pbr_area"] else None
        curves[group] = rows
    return {
        "controller": controller,
        "trials_per_region": trials,
        "seed": seed,
        "matched_sampling": "every region from the same initial states",
        "curves": curves,
        "shrink_onset": {
            group: {
                "strength_below_95pct_area": _onset(rows),
                "pai_patton_1997": PAI_PATTON_ONSET.get(group),
            }
            for group, rows in curves.items()
        },
    }


def _row(region: dict, strength: float) -> dict:
    f = region["figures"]
    return {
        "strength": strength,
        "success_rate": f["success_rate"],
        "pbr_area": f["pbr_area"],
        "br_area": f["br_area"],
        "br_reach_forward_m": f["br_zero_velocity"]["x_max_m"],
        "br_reach_backward_m": f["br_zero_velocity"]["x_min_m"],
        "profile_adaptation": region["provenance"]["profile_adaptation"],
    }


def _onset(rows: list[dict]) -> float | None:
    """The highest strength whose BR area is below SHRINK_THRESHOLD of healthy (None: never)."""
    below = [r["strength"] for r in rows if r["br_area_share"] is not None and r["br_area_share"] < SHRINK_THRESHOLD]
    return max(below) if below else None


def write_dose_response(out: Path, result: dict) -> Path:
    """dose_response.json in out (`balance page` draws its page)."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / "dose_response.json"
    path.write_text(json.dumps(result, indent=2))
    return path
