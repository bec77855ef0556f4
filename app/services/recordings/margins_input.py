"""Parsing margin queries: JSON states or trajectory; a table (CSV) with columns time, com_x, com_v or
`balance simulate`'s time_s, com_x_m, com_v_m_s, separated by commas, tabs or spaces; a Balance Data Set
recording, whose COM trace is estimated first (it needs the subject's mass and ankle position); or the
dashboard's "x, v" lines."""

from __future__ import annotations

import math
import re
from typing import Any

import numpy as np
from fastapi.exceptions import RequestValidationError
from pydantic import ValidationError

from app.core.errors import InputError
from app.models.schemas import MarginsRequest
from app.services.recordings import parsing, sandbox
from app.services.recordings.form import SUBJECT_FIELDS, allowed, as_422
from app.services.recordings.plausibility import check_traces
from app.services.recordings.tables import check_table
from engine.model.constants import GRAVITY
from engine.recordings.platform import RecordingError
from engine.recordings.table import SEPARATORS
from engine.recordings.trace import METHODS, Subject, com_trace

__all__ = ["check_count", "check_table", "from_csv", "from_request", "from_state_lines"]

CSV_COLUMNS = ("time", "com_x", "com_v")
SIMULATOR_COLUMNS = ("time_s", "com_x_m", "com_v_m_s")  # balance simulate's com.csv
STATE_SEPARATORS = re.compile(r"\s*[,;]\s*|\s+")  # a comma or semicolon (with any blanks around it), or blanks
check_count = parsing.check_count
INLINE_JSON_BYTES = 256 * 1024
"""JSON margins bodies up to this size are parsed in the server process (a few milliseconds)."""
MAX_ERRORS = 20
"""Validation errors kept of a body (the answer shows fewer: app/api/errors.py)."""


def from_request(body: MarginsRequest) -> tuple[np.ndarray, np.ndarray | None]:
    """(states (N, 2), time (N,) or None)."""
    if body.states is not None:
        return np.asarray(body.states, dtype=float).reshape(-1, 2), None
    t = body.trajectory
    return np.column_stack([t.com_x, t.com_v]).astype(float), np.asarray(t.time, dtype=float)


def from_csv(
    text: str, max_rows: int, subject: Subject | None = None, method: str = METHODS[0], settings: Any = None
) -> tuple[np.ndarray, np.ndarray]:
    """(states (N, 2), time (N,)) of an uploaded table, read in a parser process: a COM trajectory, or a BDS
    recording's COM trace. Blocks: call it from a worker thread."""
    mass = subject.mass_kg if subject is not None else None
    parsed = sandbox.run(settings, "margins_table", text, max_rows, mass, GRAVITY)
    if parsed[0] == "bds":
        return _bds_trace(parsed[1], subject, method)
    return _table_states(*parsed[1:])


def _bds_trace(recording, subject: Subject | None, method: str) -> tuple[np.ndarray, np.ndarray]:
    if subject is None:
        raise InputError(
            "mass_kg",
            "a BDS recording needs the subject: send mass_kg and ankle_ap_m as form fields",
            allowed(SUBJECT_FIELDS["mass_kg"]),
        )
    try:
        trace = com_trace(recording, subject, method)
    except RecordingError as e:
        raise as_422(e) from None
    check_traces({method: trace})
    return trace.states, trace.time_s


def _table_states(columns: list[str], values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    names = next((names for names in (CSV_COLUMNS, SIMULATOR_COLUMNS) if set(names) <= set(columns)), None)
    if names is None:
        missing = [c for c in CSV_COLUMNS if c not in columns]
        raise InputError(
            "file",
            f"CSV needs columns {', '.join(CSV_COLUMNS)}; missing {missing} "
            f"(or columns {', '.join(SIMULATOR_COLUMNS)}, or a BDS recording)",
            f"columns separated by {SEPARATORS}",
        )
    data = values[:, [columns.index(c) for c in names]]
    if np.any(np.diff(data[:, 0]) < 0):
        raise InputError("file", f"{names[0]} must be non-decreasing")
    return data[:, 1:3], data[:, 0]


def from_json(body: bytes, max_states: int, settings: Any = None) -> tuple[np.ndarray, np.ndarray | None]:
    """(states, time or None) of a JSON margins body: parsed here when small, in a parser process when large
    (a body of a million keys takes a second to parse); its keys and lengths checked before the validator.
    Blocks for large bodies: call it from a worker thread."""
    if len(body) <= INLINE_JSON_BYTES:
        raw = parsing.read_margins_json(body, max_states)
    else:
        raw = sandbox.run(settings, "margins_json", body, max_states)
    try:
        request = MarginsRequest.model_validate(raw)
    except ValidationError as e:
        errors = [{**err, "loc": ("body", *err["loc"])} for err in e.errors()[:MAX_ERRORS]]
        raise RequestValidationError(errors) from None
    return from_request(request)


def from_state_lines(text: str, max_states: int) -> np.ndarray:
    """States typed one "x, v" per line (commas, semicolons, tabs or spaces between the two)."""
    rows = []
    for n, line in enumerate(text.strip().splitlines(), start=1):
        if not line.strip():
            continue
        parts = STATE_SEPARATORS.split(line.strip())
        try:
            x, v = (float(p) for p in parts)
        except ValueError:
            raise InputError("states", f"line {n}: expected 'x, v'") from None
        if not (math.isfinite(x) and math.isfinite(v)):
            raise InputError("states", f"line {n}: non-finite number", "finite numbers")
        rows.append((x, v))
    if not rows:
        raise InputError("states", "enter at least one 'x, v' line or upload a CSV")
    check_count(len(rows), max_states, "states")
    return np.asarray(rows, dtype=float)
