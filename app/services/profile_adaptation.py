"""How a region's controller relates to the patient's muscles, in plain words for clinicians: the engine's
`profile_adaptation` (one of engine.control.controller.PROFILE_ADAPTATIONS) from the region's provenance."""

from __future__ import annotations

EXTRAPOLATION = "extrapolation"
WARNINGS = {
    EXTRAPOLATION: (
        "Extrapolation: this patient's muscle profile lies outside the range of patient profiles the controller "
        "was trained on. The region is computed all the same, but it extrapolates the controller beyond the "
        "patients it learned to balance: read it with caution."
    ),
    "not adapted": (
        "The controller was not adapted to this patient's muscles: it learned to balance one other muscle profile "
        "(the healthy one, for the shipped method1), and drives the patient's muscles as it would drive those."
    ),
}
"""The adaptations a clinician must be told about, and what to tell them."""


def adaptation_fields(provenance: dict) -> dict:
    """A region's `profile_adaptation` (None for regions stored before the engine wrote it), whether it is an
    extrapolation, and the warning to show with it (None where there is nothing to warn about)."""
    adaptation = provenance.get("profile_adaptation")
    return {
        "profile_adaptation": adaptation,
        "extrapolation": adaptation == EXTRAPOLATION,
        "adaptation_warning": WARNINGS.get(adaptation) if adaptation else None,
    }
