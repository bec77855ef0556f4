"""Weakness thresholds against Pai and Patton (1997): the plantarflexor and dorsiflexor strength at which a
controller's balance region starts to shrink (issue 32, section 6).

Pai and Patton's one-link model ("Center of mass velocity-position predictions for balance control", J
Biomech 30:347-354) keeps its feasible region until the dorsiflexors lose about 51% of their strength or the
plantarflexors about 35% (../shared/notes/human-balance-data.md). Here each group (both sides) is scaled down
step by step and the adaptive region measured; a group "binds" at the first scale whose area or
zero-velocity length falls by more than `SHRINK` of the healthy region's.

`python -m engine.analyses.weakness_thresholds --controller C --out docs/data/weakness-thresholds.json`
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from engine.region.run import compute_region
from engine.sim.profiles import MUSCLE_GROUPS, MuscleProfile

SCALES = (1.0, 0.8, 0.65, 0.5, 0.35, 0.2)
"""Strength scales tried, of the healthy reference (the norm)."""
GROUPS = ("plantarflexors", "dorsiflexors")
SHRINK = 0.05
"""A fall larger than this share of the healthy figure counts as the region shrinking (above the seed
floor of an adaptive region's area, about 1-2% between seeds)."""
PAI_PATTON_LOSS = {"plantarflexors": 0.35, "dorsiflexors": 0.51}
"""The strength losses at which Pai and Patton's feasible region starts to shrink."""


def group_profile(group: str, scale: float) -> MuscleProfile:
    return MuscleProfile(muscle_strength={m: scale for m in MUSCLE_GROUPS[group]})


def region_figures(controller: str, profile: MuscleProfile, seed: int, workers: int) -> dict:
    """Area (m x m/s) and zero-velocity reaches (m) of the adaptive region; {"error"} when it cannot stand."""
    try:
        figures = compute_region(controller, 0, seed, profile, "adaptive", workers)["json"]["figures"]
    except RuntimeError as e:
        return {"error": str(e)}
    reach = figures.get("adaptive_zero_velocity") or {}
    return {
        "area": figures.get("adaptive_area"),
        "forward_m": reach.get("x_max_m"),
        "backward_m": reach.get("x_min_m"),
    }


def shrinks(figures: dict, healthy: dict, shrink: float = SHRINK) -> bool:
    """Whether a region is smaller than the healthy one by more than `shrink` in area or in the length of its
    zero-velocity cut (forward minus backward reach: the backward reach alone sits near the ankle, where a
    share of it means nothing)."""
    if "error" in figures or figures.get("area") is None:
        return True
    if figures["area"] < (1 - shrink) * healthy["area"]:
        return True
    return _length(figures) < (1 - shrink) * _length(healthy)


def _length(figures: dict) -> float:
    forward, backward = figures.get("forward_m"), figures.get("backward_m")
    return 0.0 if forward is None or backward is None else forward - backward


def first_shrinking_scale(by_scale: dict[str, dict], healthy: dict) -> float | None:
    """The highest scale (of by_scale's, keyed by str(scale)) whose region shrinks (None: none does)."""
    for scale in sorted((float(k) for k in by_scale), reverse=True):
        if scale < 1.0 and shrinks(by_scale[str(scale)], healthy):
            return scale
    return None


def thresholds(controller: str, seed: int = 0, workers: int = 2, scales=SCALES) -> dict:
    """Per group: the figures at each scale, and the first scale at which the region shrinks (None: none)."""
    healthy = region_figures(controller, MuscleProfile(), seed, workers)
    out: dict = {"healthy": healthy, "shrink": SHRINK, "groups": {}}
    for group in GROUPS:
        rows = {
            str(scale): healthy
            if scale == 1.0
            else region_figures(controller, group_profile(group, scale), seed, workers)
            for scale in scales
        }
        out["groups"][group] = {
            "by_scale": rows,
            "first_shrinking_scale": first_shrinking_scale(rows, healthy),
            "pai_patton_loss": PAI_PATTON_LOSS[group],
        }
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m engine.analyses.weakness_thresholds", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--controller", required=True)
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    result = {"controller": args.controller, **thresholds(args.controller, workers=args.workers)}
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
