"""Whether a recording that reads is one of a person standing on a force platform: the COP on the platform,
forces within a few body weights, and (for C3D) as many samples as its header declares at the rate it
declares. The readers already refuse non-finite numbers, uneven or implausible sampling and short files.
Every refusal names the field and says where in the recording it is; numbers are rounded."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from app.core.errors import InputError
from engine.recordings.platform import PlatformRecording

if TYPE_CHECKING:
    from engine.recordings.trace import ComTrace

BDS_PLATFORM_HALF_M = 0.30
"""Half the longer side of the Balance Data Set's platform (AMTI OPT400600: 0.40 m x 0.60 m), about its
centre, the origin of its COP."""
EDGE_TOLERANCE_M = 0.01
"""How far past the platform's edge a COP may be (noise at the edge, corners rounded in the parameters)."""
VERTICAL_BODY_WEIGHTS = 3.0
"""Largest vertical force, in body weights: quiet standing stays near 1; a hop to regain balance reaches 2-3."""
HORIZONTAL_BODY_WEIGHTS = 1.0
"""Largest horizontal force, in body weights (quiet standing: a few percent; walking: about 0.2)."""


def number(value: float) -> str:
    """A number for a message: 4 significant digits, whatever its size (never hundreds of digits)."""
    return f"{value:.4g}"


def check_cop(recording: PlatformRecording, bounds_m: tuple[float, float]) -> None:
    """The AP COP lies within bounds_m (the platform's extent along the AP axis, in its coordinates)."""
    lo, hi = bounds_m[0] - EDGE_TOLERANCE_M, bounds_m[1] + EDGE_TOLERANCE_M
    outside = np.flatnonzero((recording.cop_ap_m < lo) | (recording.cop_ap_m > hi))
    if outside.size:
        k = outside[0]
        raise InputError(
            "file",
            f"the COP is off the platform: {number(recording.cop_ap_m[k])} m at {number(recording.time_s[k])} s "
            f"({outside.size} of {recording.samples} samples)",
            f"[{number(bounds_m[0])}, {number(bounds_m[1])}] m along the AP axis",
        )


def check_forces(recording: PlatformRecording, mass_kg: float, gravity: float) -> None:
    """Vertical and horizontal forces within VERTICAL_ and HORIZONTAL_BODY_WEIGHTS of the stated body weight."""
    weight = mass_kg * gravity
    for name, values, limit in (
        ("vertical", recording.force_vertical_n, VERTICAL_BODY_WEIGHTS),
        ("horizontal", recording.force_ap_n, HORIZONTAL_BODY_WEIGHTS),
    ):
        k = int(np.argmax(np.abs(values)))
        if abs(values[k]) > limit * weight:
            raise InputError(
                "file",
                f"{name} force of {number(values[k])} N at {number(recording.time_s[k])} s is "
                f"{number(abs(values[k]) / weight)} body weights ({number(mass_kg)} kg)",
                f"at most {limit:g} body weights ({number(limit * weight)} N)",
            )


def check_recording(
    recording: PlatformRecording, cop_bounds_m: tuple[float, float], mass_kg: float | None, gravity: float
) -> None:
    check_cop(recording, cop_bounds_m)
    if mass_kg is not None:
        check_forces(recording, mass_kg, gravity)


def check_traces(traces: dict[str, ComTrace]) -> None:
    """Every COM estimate finite (the readers' checks make that so; this keeps an infinite margin out of the
    store, its pages and its reports whatever slips through)."""
    for method, trace in traces.items():
        if not (np.isfinite(trace.states).all() and np.isfinite(trace.time_s).all()):
            raise InputError("file", f"the {method} COM estimate of this recording is not finite", "finite numbers")
