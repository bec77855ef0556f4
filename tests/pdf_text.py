"""The text drawn in a PDF, for tests: pypdf's extraction, which reads Unicode fonts' ToUnicode maps."""

from __future__ import annotations

import io

from pypdf import PdfReader


def pdf_pages(content: bytes) -> list[str]:
    return [page.extract_text() for page in PdfReader(io.BytesIO(content)).pages]


def pdf_text(content: bytes) -> str:
    return " ".join(" ".join(pdf_pages(content)).split())
