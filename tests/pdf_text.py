"""The text drawn in a PDF written by fpdf2, for tests: its content streams inflated, the strings shown."""

from __future__ import annotations

import re
import zlib


def pdf_text(content: bytes) -> str:
    streams = re.findall(rb"stream\r?\n(.*?)\r?\nendstream", content, re.S)
    text = []
    for raw in streams:
        try:
            data = zlib.decompress(raw)
        except zlib.error:
            continue
        text += [m.decode("latin-1") for m in re.findall(rb"\((.*?)(?<!\\)\)\s*Tj", data, re.S)]
    return " ".join(text).replace("\\(", "(").replace("\\)", ")")
