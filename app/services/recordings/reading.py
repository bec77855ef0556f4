"""An uploaded file and its form fields as a PlatformRecording: which format, the C3D reader's options, and
the reading itself, in a parser process (sandbox.py) with its plausibility checks (plausibility.py)."""

from __future__ import annotations

from typing import Any

from starlette.datastructures import FormData

from app.core.errors import InputError
from app.services.recordings import sandbox
from app.services.recordings.form import form_number, form_text
from engine.model.constants import GRAVITY
from engine.recordings.c3d import AXES
from engine.recordings.platform import PlatformRecording

FORMATS = ("bds", "c3d")
PLATFORM_RANGE = (1, 64)
C3D_KEY = 0x50
"""Byte 2 of every C3D file (its header's key)."""


def reader_options(form: FormData, filename: str, content: bytes) -> dict:
    """format ("bds" or "c3d": the form's, else from the file), and for C3D platform, ap_axis and anterior."""
    fmt = form_text(form, "format")
    if fmt is None:
        is_c3d = filename.lower().endswith(".c3d") or (len(content) > 1 and content[1] == C3D_KEY)
        fmt = "c3d" if is_c3d else "bds"
    if fmt not in FORMATS:
        raise InputError("format", f"unknown format {fmt[:40]!r}", ", ".join(FORMATS))
    if fmt == "bds":
        return {"format": fmt}
    platform = form_number(form, "platform", PLATFORM_RANGE, required=False) or 1
    if platform != int(platform):
        raise InputError("platform", f"{platform:g} is not a whole number", "[1, 64]")
    ap_axis = form_text(form, "ap_axis", "x")
    if ap_axis not in AXES:
        raise InputError("ap_axis", f"{ap_axis[:40]!r} is not a horizontal lab axis", " or ".join(AXES))
    anterior = form_text(form, "anterior", "1").lstrip("+")
    if anterior not in ("1", "-1"):
        raise InputError("anterior", f"{anterior[:40]!r}", "1 (forward along +ap_axis) or -1")
    return {"format": fmt, "platform": int(platform), "ap_axis": ap_axis, "anterior": int(anterior)}


def read_upload(
    content: bytes, options: dict, max_rows: int, mass_kg: float | None = None, settings: Any = None
) -> PlatformRecording:
    """The recording in an upload's bytes, read in a parser process (InputError when it is not one, or not a
    plausible one for a subject of mass_kg). Blocks: call it from a worker thread."""
    return sandbox.run(
        settings, "recording", content, options, max_rows, mass_kg, GRAVITY, native=options["format"] == "c3d"
    )
