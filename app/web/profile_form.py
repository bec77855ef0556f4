"""The muscle profile as a dashboard form: one strength per muscle group and side, the two time-constant
scales, the paper's conditions as presets; the form's fields back to a MuscleProfile, each error naming its
field and range."""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass

from app.services.profile_text import MUSCLE_LABELS, PRESETS, SIDE_LABELS, TAU_FIELDS
from app.web.number_input import Correction, NumberField, parse_number
from engine.model.compiled import MUSCLE_NAMES, SIDES
from engine.sim.profiles import STRENGTH_MAX, STRENGTH_MIN, TAU_SCALE_MAX, TAU_SCALE_MIN, MuscleProfile


def strength_field(muscle: str, side: str) -> str:
    return f"strength_{muscle}_{side}"


def field_label(name: str) -> str:
    if name in TAU_FIELDS:
        return TAU_FIELDS[name]
    _, rest = name.split("_", 1)
    muscle, side = rest.rsplit("_", 1)
    return f"{MUSCLE_LABELS[muscle]} ({SIDE_LABELS[side]}) strength"


def field_range(name: str) -> tuple[float, float]:
    return (TAU_SCALE_MIN, TAU_SCALE_MAX) if name in TAU_FIELDS else (STRENGTH_MIN, STRENGTH_MAX)


def profile_values(profile: MuscleProfile) -> dict[str, str]:
    """The form's fields filled from a profile (as text, the way the form sends them back)."""
    vector = profile.strength_vector()
    values = {}
    for i, (side, muscle) in enumerate((s, m) for s in SIDES for m in MUSCLE_NAMES):
        values[strength_field(muscle, side)] = f"{vector[i]:g}"
    return values | {"tau_act_scale": f"{profile.tau_act_scale:g}", "tau_deact_scale": f"{profile.tau_deact_scale:g}"}


def preset_values() -> dict[str, dict[str, str]]:
    """Each preset's field values, for the form's preset buttons."""
    return {key: profile_values(profile) for key, (_, profile) in PRESETS.items()}


@dataclass(frozen=True)
class ParsedProfile:
    profile: MuscleProfile | None
    errors: dict[str, str]  # field name -> message naming the field and its range


def number_field(name: str) -> NumberField:
    """A strength (a percentage typed for a factor is offered as the factor) or a time-constant scale."""
    lo, hi = field_range(name)
    percent = () if name in TAU_FIELDS else (Correction(10, 100 * hi, 0.01, "%"),)
    return NumberField(field_label(name), "", lo, hi, corrections=percent)


def parse_profile(form: Mapping[str, str]) -> ParsedProfile:
    """The profile the form's fields describe; every bad field is an error (none stops at the first)."""
    numbers: dict[str, float] = {}
    errors: dict[str, str] = {}
    names = [strength_field(m, s) for s in SIDES for m in MUSCLE_NAMES] + list(TAU_FIELDS)
    for name in names:
        field = number_field(name)
        parsed = parse_number(form.get(name) or "", field)
        if parsed.error:
            errors[name] = parsed.error
        elif parsed.value is None:
            errors[name] = f"{field.label}: required ({field.allowed()})"
        else:
            numbers[name] = parsed.value
    if errors:
        return ParsedProfile(None, errors)
    strengths = {(m, s): numbers[strength_field(m, s)] for s in SIDES for m in MUSCLE_NAMES}
    profile = compact_profile(strengths, numbers["tau_act_scale"], numbers["tau_deact_scale"])
    return ParsedProfile(profile, {})


def compact_profile(strengths: dict[tuple[str, str], float], tau_act: float, tau_deact: float) -> MuscleProfile:
    """The shortest profile with these strengths: the commonest value for all muscles, a side's commonest
    where it differs, then each muscle and side that still differs."""
    overall = _commonest(strengths.values())
    side_strength = {}
    for side in SIDES:
        common = _commonest(v for (_, s), v in strengths.items() if s == side)
        if common != overall:
            side_strength[side] = common
    muscle_strength = {}
    for (muscle, side), value in strengths.items():
        if value != side_strength.get(side, overall):
            muscle_strength[f"{muscle}_{side}"] = value
    return MuscleProfile(
        strength=overall,
        side_strength=side_strength,
        muscle_strength=muscle_strength,
        tau_act_scale=tau_act,
        tau_deact_scale=tau_deact,
    )


def _commonest(values) -> float:
    """The most frequent value; among equally frequent ones, the largest (the healthier)."""
    counts = Counter(values)
    return max(counts, key=lambda v: (counts[v], v))


def profile_rows(values: Mapping[str, str], errors: Mapping[str, str]) -> list[dict]:
    """One row per muscle group for the form's table: label, and per side the field's name, value, error."""
    return [
        {
            "muscle": muscle,
            "label": MUSCLE_LABELS[muscle],
            "sides": [
                {
                    "name": (name := strength_field(muscle, side)),
                    "side": SIDE_LABELS[side],
                    "value": values.get(name, ""),
                    "error": errors.get(name),
                }
                for side in SIDES
            ],
        }
        for muscle in MUSCLE_NAMES
    ]
