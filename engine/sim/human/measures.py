"""A profile's strength as measured on a dynamometer: per joint action and side, in N m, N m/kg, or as a
fraction of the norm (engine.sim.human.norms). Validation only; engine.sim.human.measured turns these into muscles."""

from __future__ import annotations

import math

from pydantic import BaseModel, ConfigDict, field_validator, model_validator

from engine.model.compiled import SIDES
from engine.sim.human.norms import ACTIONS

MEASURE_RANGES = {"nm": (0.0, 600.0, "N m"), "nm_per_kg": (0.0, 8.0, "N m/kg"), "fraction_of_norm": (0.0, 2.0, "")}
"""Allowed range and unit of each way to give a measure."""
ACTION_KEYS = ACTIONS + tuple(f"{a}_{s}" for a in ACTIONS for s in SIDES)
"""An action (both sides) or an action on one side, as `ankle_plantarflexion_l`."""


class ActionMeasure(BaseModel):
    """One joint action's strength: exactly one of nm, nm_per_kg, fraction_of_norm, at the norm's posture."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    nm: float | None = None
    """Maximum isometric torque (N m), in [0, 600]."""
    nm_per_kg: float | None = None
    """The same over body mass (N m/kg), in [0, 8]."""
    fraction_of_norm: float | None = None
    """The same as a fraction of the young-adult norm for the body's sex and size, in [0, 2]."""

    @field_validator("nm", "nm_per_kg", "fraction_of_norm")
    @classmethod
    def _in_range(cls, value: float | None, info) -> float | None:
        if value is None:
            return value
        lo, hi, unit = MEASURE_RANGES[info.field_name]
        if not math.isfinite(value) or not lo <= value <= hi:
            raise ValueError(f"{info.field_name} must be a finite number in [{lo:g}, {hi:g}] {unit}".rstrip())
        return value

    @model_validator(mode="after")
    def _exactly_one(self) -> ActionMeasure:
        given = [name for name in MEASURE_RANGES if getattr(self, name) is not None]
        if len(given) != 1:
            raise ValueError(f"give exactly one of {', '.join(MEASURE_RANGES)}; got {given or 'none'}")
        return self

    def describe(self) -> str:
        name = next(n for n in MEASURE_RANGES if getattr(self, n) is not None)
        unit = MEASURE_RANGES[name][2]
        return f"{getattr(self, name):g} {unit}".strip() if unit else f"{getattr(self, name):g} of the norm"


def check_action_keys(value: dict[str, ActionMeasure]) -> dict[str, ActionMeasure]:
    """Raise on a key that is not an action or action_side (engine.sim.profiles validates with this)."""
    for key in value:
        if key not in ACTION_KEYS:
            raise ValueError(f"unknown joint action {key!r}: allowed {', '.join(ACTIONS)}, or one with _r / _l")
    return value
