"""Checks of an uploaded table's text before its numbers are read: bounded (columns, line length) and linear in
its size, so that any file is answered in time proportional to it. Light on imports: the parser processes
(sandbox.py) load it."""

from __future__ import annotations

import re
from collections import Counter

from app.core.errors import InputError
from engine.recordings.platform import RecordingError
from engine.recordings.table import SEPARATORS, separator_of, split

MAX_COLUMNS = 64
"""Columns a table may have: a BDS file has 9, `balance simulate`'s com.csv 3, margins.csv 9."""
SHOWN = 5
"""Repeated column names named in a message."""
PLAIN_NUMBERS = re.compile(r"^[0-9eE+\-.,;\t ]*$")
"""What a table's data line may hold: ASCII digits, signs, points, exponents, separators. Python's float()
also reads "1_0" (as 10) and other scripts' digits; a clinic's table means neither."""
NON_FINITE = re.compile(r"[0-9eE+\-.,;\t naNifIty]*")


def non_blank_lines(text: str) -> list[tuple[int, str]]:
    return [(n, line) for n, line in enumerate(text.splitlines(), start=1) if line.strip()]


def short(text: str, limit: int = 40) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."


def check_header(header: str, field: str = "file") -> list[str]:
    """The header's column names: at most MAX_COLUMNS, each once (InputError otherwise)."""
    try:
        separator = separator_of(header)
    except RecordingError as e:
        raise InputError(e.field, e.message, e.allowed) from None
    count = header.count(separator) + 1 if separator else len(header.split())
    if count > MAX_COLUMNS:
        raise InputError(field, f"the header names {count} columns", f"at most {MAX_COLUMNS} columns")
    columns = split(header, separator)
    repeated = sorted(name for name, times in Counter(columns).items() if times > 1)
    if repeated:
        names = [short(name) for name in repeated[:SHOWN]] + (["..."] if len(repeated) > SHOWN else [])
        raise InputError(field, f"the header names column(s) {names} more than once", "each column once")
    return columns


def check_table(text: str, max_rows: int, field: str = "file") -> None:
    """A table's header names at most MAX_COLUMNS columns, each once, and at most max_rows data lines hold
    plain numbers (InputError naming the line otherwise); read_table then reads the numbers."""
    lines = non_blank_lines(text)
    if not lines:
        return
    if len(lines) - 1 > max_rows:
        raise InputError(
            field, f"{len(lines) - 1} rows exceed max_states_per_request={max_rows}", f"[1, {max_rows}] rows"
        )
    check_header(lines[0][1], field)
    for n, line in lines[1:]:
        if not PLAIN_NUMBERS.match(line) and not NON_FINITE.fullmatch(line):
            raise InputError(field, f"line {n}: not a plain number (digits, sign, point, exponent)", SEPARATORS)
