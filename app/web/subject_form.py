"""The subject form of the dashboard: who the subject is and, for a new subject, the first visit; every
error names its field and what it allows, and the form keeps what was typed."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from pydantic import BaseModel, ValidationError

from app.models.schemas import AGE_RANGE, EARLIEST_BIRTH, HEIGHT_RANGE_M, MASS_RANGE_KG, SEXES
from app.web.number_input import Correction, NumberField, parse_number

FIELDS = {
    "label": ("label", "1 to 200 characters"),
    "date_of_birth": ("date of birth", f"a date from {EARLIEST_BIRTH.isoformat()} to today"),
    "age_years": ("age", f"a whole number of years from {AGE_RANGE[0]} to {AGE_RANGE[1]}"),
    "sex": ("sex", ", ".join(SEXES) + " or blank"),
    "height_m": ("height", f"{HEIGHT_RANGE_M[0]:g} to {HEIGHT_RANGE_M[1]:g} m"),
    "mass_kg": ("mass", f"{MASS_RANGE_KG[0]:g} to {MASS_RANGE_KG[1]:g} kg"),
    "notes": ("notes", "up to 10000 characters"),
    "visit_date": ("visit date", "a date, YYYY-MM-DD"),
    "visit_note": ("visit note", "up to 10000 characters"),
    "reason": ("reason", "1 to 2000 characters: say why (it is kept in the record history)"),
}
"""Form field -> (its name on the page, what it allows)."""
NUMBERS = {
    "height_m": NumberField("height", "m", *HEIGHT_RANGE_M, corrections=(Correction(50, 250, 0.01, "cm"),)),
    "mass_kg": NumberField("mass", "kg", *MASS_RANGE_KG, corrections=(Correction(10_000, 300_000, 0.001, "g"),)),
    "age_years": NumberField("age", "years", *AGE_RANGE, integer=True),
}
"""The form's number fields, read by the dashboard's one number parser (app/web/number_input.py)."""
SUBJECT_FIELDS = ("label", "date_of_birth", "age_years", "sex", "height_m", "mass_kg", "notes")
VISIT_FIELDS = ("visit_date", "visit_note")


@dataclass(frozen=True)
class Parsed:
    body: BaseModel | None
    errors: dict[str, str]
    suggestions: dict[str, str] = dataclasses.field(
        default_factory=dict
    )  # field -> the corrected value a slip points to


def form_values(form: Mapping[str, Any], names: tuple[str, ...]) -> dict[str, str]:
    """The named text fields as sent (files and absent fields as empty text)."""
    return {name: value if isinstance(value := form.get(name, ""), str) else "" for name in names}


def parse(model: type[BaseModel], values: Mapping[str, str], extra: Mapping[str, Any] | None = None) -> Parsed:
    """Validate the form's text through the API's own model: blank fields are absent (None). The API's bodies
    are strict (a number is a JSON number); a form sends text, so it is read laxly ("1.64" is 1.64), and a
    model given in `extra` (the parsed profile) is validated again as the body's own field type."""
    data: dict[str, Any] = {k: v.strip() for k, v in values.items() if v.strip()}
    number_errors, suggestions = {}, {}
    for name in set(data) & set(NUMBERS):
        number = parse_number(data[name], NUMBERS[name])
        if number.suggestion is not None:
            suggestions[name] = f"{number.suggestion:.4g}"
        if number.error:
            number_errors[name] = number.error
            del data[name]
        else:
            data[name] = number.value
    given = {k: v.model_dump() if isinstance(v, BaseModel) else v for k, v in (extra or {}).items()}
    try:
        body = model.model_validate(data | given, strict=False)
    except ValidationError as e:
        shown = number_errors | {k: v for k, v in messages(e).items() if k not in number_errors}
        return Parsed(None, shown, suggestions)
    return Parsed(None, number_errors, suggestions) if number_errors else Parsed(body, {})


def messages(error: ValidationError) -> dict[str, str]:
    """field -> 'its name: what is wrong, allowed ...'; errors of the whole form under the first field named."""
    out: dict[str, str] = {}
    for err in error.errors():
        field = str(err["loc"][0]) if err["loc"] else ""
        if field not in FIELDS:  # the model's own check: date of birth and age together
            field = "age_years" if "date of birth or the age" in str(err["msg"]) else next(iter(FIELDS))
        name, allowed = FIELDS[field]
        text = str(err["msg"]).removeprefix("Value error, ")
        out.setdefault(field, f"{name}: {text}; allowed {allowed}")
    return out
