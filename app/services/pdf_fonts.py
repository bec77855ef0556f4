"""Unicode fonts for the reports' PDFs: DejaVu Sans (Latin, Greek, Cyrillic) with a CJK font as its fallback
(WenQuanYi Micro Hei, Noto Sans CJK or Droid Sans Fallback), found through fontconfig or in the folders named
by the report_font_dirs setting; text cleaned of control characters first. Without DejaVu Sans the PDF falls
back to the core Latin-1 fonts, with the few characters the service writes spelled out."""

from __future__ import annotations

import shutil
import subprocess
import unicodedata
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

BODY_FAMILY = "body"
CJK_FAMILY = "cjk"
BODY_FILES = {
    "": "DejaVuSans.ttf",
    "B": "DejaVuSans-Bold.ttf",
    "I": "DejaVuSans-Oblique.ttf",
    "BI": "DejaVuSans-BoldOblique.ttf",
}
CJK_FILES = ("wqy-microhei.ttc", "NotoSansCJK-Regular.ttc", "NotoSansCJKsc-Regular.otf", "DroidSansFallbackFull.ttf")
"""In order of preference: each covers the CJK unified ideographs; the first two Latin and Cyrillic too."""
SYSTEM_FONT_ROOT = Path("/usr/share/fonts")  # the XDG system font folder, where fontconfig is absent
LATIN1 = str.maketrans(
    {
        "–": "-",
        "—": "-",
        "−": "-",
        "·": "*",
        "ω": "omega",
        "≥": ">=",
        "≤": "<=",
        "’": "'",
        "“": '"',
        "”": '"',
        "…": "...",
        "→": "->",
        "×": "x",
    }
)
DROPPED_FORMATS = {"\u202a", "\u202b", "\u202c", "\u202d", "\u202e", "\u2066", "\u2067", "\u2068", "\u2069"}
"""Bidirectional embeddings and overrides: they reorder what follows in a viewer; a report shows text as typed."""


@dataclass(frozen=True)
class FontSet:
    body: dict[str, Path]  # style ("", "B", "I", "BI") -> file
    cjk: tuple[Path, int] | None  # file and face number in a collection


def _fc_files(pattern: str) -> list[tuple[Path, int]]:
    """(file, face index) of the fonts fontconfig lists for a pattern; none without fontconfig."""
    fc_list = shutil.which("fc-list")
    if fc_list is None:
        return []
    try:
        out = subprocess.run(
            [fc_list, "-f", "%{file}|%{index}\n", pattern], capture_output=True, text=True, timeout=10, check=False
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return []
    found = []
    for line in out.splitlines():
        file, _, index = line.partition("|")
        if file:
            found.append((Path(file), int(index or 0)))
    return found


def _in_dirs(name: str, dirs: tuple[Path, ...]) -> Path | None:
    for folder in dirs:
        if (folder / name).is_file():
            return folder / name
        if folder.is_dir():
            hit = next(iter(sorted(folder.rglob(name))), None)
            if hit is not None:
                return hit
    return None


@lru_cache(maxsize=8)
def find_fonts(extra_dirs: str | None = None) -> FontSet:
    """The fonts on this machine: the extra folders first, then fontconfig's, then the system font folder."""
    dirs = tuple(Path(d) for d in (extra_dirs or "").split(":") if d)
    listed = {path.name: (path, index) for path, index in _fc_files("DejaVu Sans") + _fc_files(":lang=zh")}
    body = {}
    for style, name in BODY_FILES.items():
        path = _in_dirs(name, dirs) or (listed[name][0] if name in listed else None)
        path = path or _in_dirs(name, (SYSTEM_FONT_ROOT,))
        if path is not None:
            body[style] = path
    cjk = None
    for name in CJK_FILES:
        path = _in_dirs(name, dirs) or (listed[name][0] if name in listed else None)
        path = path or _in_dirs(name, (SYSTEM_FONT_ROOT,))
        if path is not None:
            cjk = (path, 0)
            break
    return FontSet(body if "" in body else {}, cjk)


def strip_controls(text: object) -> str:
    """Text without control characters (NUL and the like; tabs and newlines become spaces, except newlines
    when kept) and without bidirectional overrides."""
    out = []
    for ch in str(text):
        if ch == "\n":
            out.append(ch)
        elif ch in DROPPED_FORMATS:
            continue
        elif unicodedata.category(ch) in ("Cc", "Cs"):
            out.append(" " if ch in "\t\r\v\f" else "")
        else:
            out.append(ch)
    return "".join(out)


def latin1(text: object) -> str:
    """For the core fonts (Latin-1): the few other characters the service writes spelled out, the rest '?'."""
    return strip_controls(text).translate(LATIN1).encode("latin-1", "replace").decode("latin-1")


def drawable(text: object, covered: frozenset[int]) -> str:
    """Control characters stripped; a character no loaded font draws (an emoji) written as its code point, so
    that two names differing only there stay distinct on paper."""
    return "".join(ch if ord(ch) in covered or ch == "\n" else f"[U+{ord(ch):04X}]" for ch in strip_controls(text))
