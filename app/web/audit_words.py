"""The record history's "what changed" in words: a withdrawal reads "withdrawn", not "withdrawn: False → True"."""

from __future__ import annotations

from typing import Any

from app.services.audit import FIELD_NAMES

WITHDRAWAL_WORDS = {(False, True): "withdrawn", (True, False): "restored"}
"""The stored "withdrawn" change (before, after) -> what the history says."""


def change_parts(action: str, changes: dict[str, list[Any]]) -> list[tuple[str, str | None, str | None]]:
    """(what, before, after) per changed field of an audit entry, as the history shows them: a field's name
    with its old value (None: not shown) and its new one ("(none)" when emptied); a withdrawal or restoration
    as its word alone (before and after None); a value that did not change (the label a withdrawal names its
    recording by) as that value, without an arrow."""
    parts: list[tuple[str, str | None, str | None]] = []
    for field, pair in changes.items():
        before, after = [*pair, None, None][:2]
        if field == "withdrawn" and (before, after) in WITHDRAWAL_WORDS:
            parts.append((WITHDRAWAL_WORDS[before, after], None, None))
            continue
        name = FIELD_NAMES.get(field, field)
        shown = "(none)" if after is None else str(after)
        unchanged = before == after
        parts.append((name, None if action == "created" or before is None or unchanged else str(before), shown))
    return parts
