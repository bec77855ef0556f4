"""The subject's numbers sent with a recording (multipart form fields), checked with the field's name and range."""

from __future__ import annotations

import math

from starlette.datastructures import FormData

from app.core.errors import InputError
from engine.recordings.platform import RecordingError
from engine.recordings.trace import ANKLE_RANGE_M, HEIGHT_RANGE_M, MASS_RANGE_KG, METHODS, Subject

SUBJECT_FIELDS = {"mass_kg": MASS_RANGE_KG, "ankle_ap_m": ANKLE_RANGE_M, "height_m": HEIGHT_RANGE_M}
DESCRIPTIONS = {
    "mass_kg": "body mass (kg); within 15% of what the platform weighs",
    "ankle_ap_m": "the ankle (lateral malleolus) on the platform's AP axis, in the platform's coordinates (m)",
    "height_m": "optional: standing height (m), to scale the COP filter's pendulum frequency",
    "method": "COM method: cop_filter (Caron et al. 1997) or force_integration (Zatsiorsky & King 1998)",
}


def allowed(bounds: tuple[float, float]) -> str:
    return f"[{bounds[0]:g}, {bounds[1]:g}]"


def subject_properties(prefix: str = "") -> dict:
    """OpenAPI properties of the subject's form fields and the COM method."""
    numbers = {
        name: {"type": "number", "description": f"{prefix}{DESCRIPTIONS[name]}, in {allowed(bounds)}"}
        for name, bounds in SUBJECT_FIELDS.items()
    }
    method = {"type": "string", "enum": list(METHODS), "default": METHODS[0]}
    return {**numbers, "method": {**method, "description": prefix + DESCRIPTIONS["method"]}}


def form_text(form: FormData, name: str, default: str | None = None) -> str | None:
    value = form.get(name)
    if value is None or (isinstance(value, str) and not value.strip()):
        return default
    if not isinstance(value, str):
        raise InputError(name, "expected a form field, got a file")
    return value.strip()


def form_number(form: FormData, name: str, bounds: tuple[float, float], required: bool) -> float | None:
    """The finite number in `bounds` sent as form field `name` (None when absent and not required)."""
    text = form_text(form, name)
    if text is None:
        if required:
            raise InputError(name, "field required", allowed(bounds))
        return None
    try:
        value = float(text)
    except ValueError:
        raise InputError(name, f"{text[:40]!r} is not a number", allowed(bounds)) from None
    if not (math.isfinite(value) and bounds[0] <= value <= bounds[1]):
        raise InputError(name, f"{text[:40]} is out of range", allowed(bounds))
    return value


def subject_from_form(form: FormData, required: bool) -> Subject | None:
    """Subject(mass_kg, ankle_ap_m, height_m) from the form; None when neither number is sent and not required."""
    if not required and form_text(form, "mass_kg") is None and form_text(form, "ankle_ap_m") is None:
        return None
    mass, ankle, height = (form_number(form, n, b, required=n != "height_m") for n, b in SUBJECT_FIELDS.items())
    return Subject(mass, ankle, height)


def method_from_form(form: FormData) -> str:
    method = form_text(form, "method", METHODS[0])
    if method not in METHODS:
        raise InputError("method", f"unknown method {method!r}", ", ".join(METHODS))
    return method


def as_422(error: RecordingError):
    """The engine's RecordingError as the API's 422 (naming the same field)."""
    return InputError(error.field, error.message, error.allowed)
