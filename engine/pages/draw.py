"""Which page a data file makes, and the page itself: `balance page PATH` and the service draw through here.

PATH is a data file (region.json, curve.csv, condition.json, dose_response.json, report.json, or a trial's
com.csv) or a directory holding one; the page goes beside it, named after it (region.html, ...), with the
shared plotly.js asset in the same directory.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from engine.pages.document import html_document, write_plotly_asset


@dataclass(frozen=True)
class PageKind:
    data_file: str
    """The data file that makes this kind of page."""
    page_file: str
    """The page's name beside it."""
    body: Callable[[Path], tuple[str, str]]
    """data file -> (title, body HTML)."""


def _region(path: Path) -> tuple[str, str]:
    from engine.pages.region import region_page

    region = json.loads(path.read_text())
    title = f"{region['strategy']} balance region: {Path(region['provenance']['controller']).name}"
    return title, region_page(region, path.with_name("trials.csv"), title)


def _curve(path: Path) -> tuple[str, str]:
    from engine.pages.curve import curve_page

    title = f"training curve: {path.parent.name}"
    return title, curve_page(path, title)


def _condition(path: Path) -> tuple[str, str]:
    from engine.pages.condition import condition_page, source_regions

    result = json.loads(path.read_text())
    return result["title"], condition_page(result, source_regions(result, path.parent))


def _dose_response(path: Path) -> tuple[str, str]:
    from engine.pages.dose_response import dose_response_page

    return "Balance region against strength", dose_response_page(json.loads(path.read_text()))


def _report(path: Path) -> tuple[str, str]:
    from engine.pages.report import report_page

    result = json.loads(path.read_text())
    return f"Balance report: {result['controller']}", report_page(result)


def _trial(path: Path) -> tuple[str, str]:
    from engine.pages.trial import trial_page

    title = f"trial: {path.parent.name}"
    return title, trial_page(path.parent, title)


PAGE_KINDS = (
    PageKind("region.json", "region.html", _region),
    PageKind("curve.csv", "curve.html", _curve),
    PageKind("condition.json", "condition.html", _condition),
    PageKind("dose_response.json", "dose_response.html", _dose_response),
    PageKind("report.json", "report.html", _report),
    PageKind("com.csv", "trial.html", _trial),
)


def data_file(path: Path) -> tuple[Path, PageKind]:
    """The data file PATH names (itself, or the first of PAGE_KINDS in the directory PATH) and its kind.
    Raises ValueError naming PATH and the files it may be when it is none of them."""
    kinds = {k.data_file: k for k in PAGE_KINDS}
    if path.is_dir():
        for kind in PAGE_KINDS:
            if (path / kind.data_file).is_file():
                return path / kind.data_file, kind
    elif path.is_file() and path.name in kinds:
        return path, kinds[path.name]
    raise ValueError(f"{path}: no page data there (a page is drawn from one of {', '.join(kinds)})")


def page_body(path: Path) -> tuple[str, str]:
    """(title, body HTML) of the page of the data at path, for a page of one's own (the service's)."""
    data, kind = data_file(path)
    return kind.body(data)


def draw_page(path: Path, plotly_src: str) -> str:
    """The whole page of the data at path, plotly.js from plotly_src."""
    return html_document(*page_body(path), plotly_src)


def page_data_files(root: Path, limit: int = 2000) -> list[Path]:
    """The data files under root that make pages, sorted, at most `limit` of them."""
    names = {k.data_file for k in PAGE_KINDS}
    found = sorted(p for p in root.rglob("*") if p.name in names and p.is_file())
    return found[:limit]


def write_page(path: Path, out: Path | None = None) -> Path:
    """Draw the page of the data at path into out (default: beside the data, named after its kind), with the
    shared plotly.js asset beside the page; returns the page's path."""
    data, kind = data_file(path)
    page = out or data.with_name(kind.page_file)
    page.parent.mkdir(parents=True, exist_ok=True)
    asset = write_plotly_asset(page.parent)
    tmp = page.with_suffix(".tmp")
    tmp.write_text(draw_page(data, asset.name))
    tmp.replace(page)
    return page
