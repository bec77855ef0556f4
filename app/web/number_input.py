"""One reading of a number typed in any dashboard form: a comma or a point as the decimal mark ("1,62" and
"1.62"), the field's own unit allowed after it ("1.62 m"), ASCII digits only (not "5_5", nor full-width or
Arabic-Indic digits, which the API's CSV bodies refuse too); out of range, a likely unit mistake is offered
as a correction ("162" for a height in metres: "did you mean 1.62 m?")."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

NUMBER = re.compile(r"^[+-]?(?:[0-9]+(?:[.,][0-9]*)?|[.,][0-9]+)(?:[eE][+-]?[0-9]+)?$")
SHOWN_TEXT = 40  # characters of a refused text repeated in its message


@dataclass(frozen=True)
class Correction:
    """A likely slip: a value in [lo, hi] was probably typed in another unit; the field's is value * factor."""

    lo: float
    hi: float
    factor: float
    typed_as: str  # "cm", "g", "%"


@dataclass(frozen=True)
class NumberField:
    label: str  # the field's name on the page: "height"
    unit: str  # its unit as written after a number ("m"), or "" for a plain factor
    lo: float
    hi: float
    integer: bool = False
    corrections: tuple[Correction, ...] = ()

    def allowed(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        whole = "a whole number, " if self.integer else ""
        return f"{whole}{self.lo:g} to {self.hi:g}{unit}"


@dataclass(frozen=True)
class ParsedNumber:
    value: float | None  # None: blank, or refused (see error)
    error: str | None = None
    suggestion: float | None = None  # the corrected value a likely unit mistake points to


def _shown(text: str) -> str:
    return text if len(text) <= SHOWN_TEXT else text[:SHOWN_TEXT] + "…"


def _strip_unit(text: str, field: NumberField) -> str:
    if field.unit and text.lower().endswith(field.unit.lower()):
        return text[: -len(field.unit)].rstrip()
    return text


def _formatted(value: float, field: NumberField) -> str:
    unit = f" {field.unit}" if field.unit else ""
    return f"{value:.4g}{unit}"


def parse_number(text: str, field: NumberField) -> ParsedNumber:
    """The number in the text, checked against the field's range; blank text is None without an error."""
    stripped = " ".join(text.split())
    if not stripped:
        return ParsedNumber(None)
    core = _strip_unit(stripped, field).replace(" ", "")
    if not NUMBER.match(core) or core.count(",") + core.count(".") > 1:
        example = "1.5 or 1,5" if not field.integer else "12"
        return ParsedNumber(None, f"{field.label}: {_shown(stripped)!r} is not a number (write it as {example})")
    value = float(core.replace(",", "."))
    if not math.isfinite(value):
        return ParsedNumber(None, f"{field.label}: {_shown(stripped)!r} is not a finite number")
    if field.integer and value != int(value):
        return ParsedNumber(None, f"{field.label}: {value:g} is not a whole number (allowed {field.allowed()})")
    if not field.lo <= value <= field.hi:
        return _out_of_range(value, field)
    return ParsedNumber(int(value) if field.integer else value)


def _out_of_range(value: float, field: NumberField) -> ParsedNumber:
    side = "below" if value < field.lo else "above"
    message = f"{field.label}: {value:g} is {side} the allowed range ({field.allowed()})"
    for c in field.corrections:
        corrected = value * c.factor
        if c.lo <= value <= c.hi and field.lo <= corrected <= field.hi:
            hint = f" (was it typed in {c.typed_as}?)" if c.typed_as else ""
            return ParsedNumber(None, f"{message}: did you mean {_formatted(corrected, field)}?{hint}", corrected)
    return ParsedNumber(None, message)
