"""Parsing margin queries: JSON states or trajectory; a table (CSV) with columns time, com_x, com_v or
`balance simulate`'s time_s, com_x_m, com_v_m_s, separated by commas, tabs or spaces; a Balance Data Set
recording, whose COM trace is estimated first (it needs the subject's mass and ankle position); or the
dashboard's "x, v" lines."""

from __future__ import annotations

import math
import re

import numpy as np

from app.core.errors import InputError
from app.models.schemas import MarginsRequest
from app.services.recordings.form import SUBJECT_FIELDS, allowed, as_422
from engine.recordings import bds
from engine.recordings.platform import RecordingError
from engine.recordings.table import SEPARATORS, read_table, separator_of, split
from engine.recordings.trace import METHODS, Subject, com_trace

CSV_COLUMNS = ("time", "com_x", "com_v")
SIMULATOR_COLUMNS = ("time_s", "com_x_m", "com_v_m_s")  # balance simulate's com.csv
STATE_SEPARATORS = re.compile(r"\s*[,;]\s*|\s+")  # a comma or semicolon (with any blanks around it), or blanks
PLAIN_NUMBERS = re.compile(r"^[0-9eE+\-.,;\t ]*$")
"""What a table's data line may hold: ASCII digits, signs, points, exponents, separators. Python's float()
also reads "1_0" (as 10) and other scripts' digits; a clinic's table means neither."""


def check_table(text: str, field: str = "file") -> None:
    """A table's header names each column once, and its data lines hold plain numbers (InputError naming the
    line otherwise); read_table then reads the numbers."""
    lines = [(n, line) for n, line in enumerate(text.splitlines(), start=1) if line.strip()]
    if not lines:
        return
    try:
        columns = split(lines[0][1], separator_of(lines[0][1]))
    except RecordingError as e:
        raise as_422(e) from None
    repeated = sorted({c for c in columns if columns.count(c) > 1})
    if repeated:
        raise InputError(field, f"the header names column(s) {repeated} more than once", "each column once")
    for n, line in lines[1:]:
        if not PLAIN_NUMBERS.match(line) and not _only_non_finite(line):
            raise InputError(field, f"line {n}: not a plain number (digits, sign, point, exponent)", SEPARATORS)


def _only_non_finite(line: str) -> bool:
    """Lines with nan or inf: read_table names them as non-finite (a clearer message than 'not plain')."""
    return bool(re.fullmatch(r"[0-9eE+\-.,;\t naNifIty]*", line))


def from_request(body: MarginsRequest) -> tuple[np.ndarray, np.ndarray | None]:
    """(states (N, 2), time (N,) or None)."""
    if body.states is not None:
        return np.asarray(body.states, dtype=float).reshape(-1, 2), None
    t = body.trajectory
    return np.column_stack([t.com_x, t.com_v]).astype(float), np.asarray(t.time, dtype=float)


def from_csv(
    text: str, max_rows: int, subject: Subject | None = None, method: str = METHODS[0]
) -> tuple[np.ndarray, np.ndarray]:
    """(states (N, 2), time (N,)) of an uploaded table: a COM trajectory, or a BDS recording's COM trace."""
    check_table(text)
    try:
        columns, values = read_table(text, max_rows)
        if bds.looks_like_bds(columns):
            if subject is None:
                raise InputError(
                    "mass_kg",
                    "a BDS recording needs the subject: send mass_kg and ankle_ap_m as form fields",
                    allowed(SUBJECT_FIELDS["mass_kg"]),
                )
            trace = com_trace(bds.from_table(columns, values), subject, method)
            return trace.states, trace.time_s
    except RecordingError as e:
        raise as_422(e) from None
    names = next((names for names in (CSV_COLUMNS, SIMULATOR_COLUMNS) if set(names) <= set(columns)), None)
    if names is None:
        raise InputError(
            "file",
            f"CSV needs columns {', '.join(CSV_COLUMNS)}; missing {[c for c in CSV_COLUMNS if c not in columns]} "
            f"(or columns {', '.join(SIMULATOR_COLUMNS)}, or a BDS recording)",
            f"columns separated by {SEPARATORS}",
        )
    data = values[:, [columns.index(c) for c in names]]
    if np.any(np.diff(data[:, 0]) < 0):
        raise InputError("file", f"{names[0]} must be non-decreasing")
    return data[:, 1:3], data[:, 0]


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


def check_count(count: int, max_states: int, field: str) -> None:
    if count > max_states:
        raise InputError(
            field, f"{count} states exceed max_states_per_request={max_states}", f"[1, {max_states}] states"
        )
