"""HTML documents around Plotly figures, with plotly.js loaded from one shared local asset.

No page inlines plotly.js (4.8 MB a copy) and none loads it from a CDN: a page written to disk references
PLOTLY_ASSET beside it (write_plotly_asset puts the one copy there), and the service serves the same file at
its own route.
"""

from __future__ import annotations

import html
from functools import cache
from pathlib import Path

import plotly
import plotly.graph_objects as go

PLOTLY_ASSET = f"plotly-{plotly.__version__}.min.js"
"""File name of the shared plotly.js bundle, versioned so that a cached copy never serves another version."""
PAGE_STYLE = (
    "body{font-family:sans-serif;margin:1.5em;max-width:1400px}table{border-collapse:collapse;margin:1em 0}"
    "td,th{border:1px solid #ccc;padding:4px 8px;text-align:right}th{text-align:left}"
)


@cache
def plotly_js() -> str:
    """The plotly.js bundle shipped inside the plotly package (no network), read once per process."""
    return plotly.offline.get_plotlyjs()


def write_plotly_asset(directory: Path) -> Path:
    """Put PLOTLY_ASSET into directory unless an identical copy is there; returns its path."""
    path = directory / PLOTLY_ASSET
    script = plotly_js()
    if not path.exists() or path.stat().st_size != len(script.encode()):
        tmp = path.with_suffix(".tmp")
        tmp.write_text(script)
        tmp.replace(path)
    return path


def figure_div(figure: go.Figure, div_id: str | None = None) -> str:
    """The figure as a <div> (of this id, when given) and its script, without plotly.js."""
    return figure.to_html(full_html=False, include_plotlyjs=False, div_id=div_id, config={"displaylogo": False})


def html_document(title: str, body: str, plotly_src: str = PLOTLY_ASSET) -> str:
    """A whole page: `body` (trusted HTML) under an <h1> of the escaped title, plotly.js from plotly_src."""
    t = html.escape(title)
    return (
        f"<!doctype html><html><head><meta charset='utf-8'><title>{t}</title>"
        f"<script src='{html.escape(plotly_src, quote=True)}'></script><style>{PAGE_STYLE}</style></head>"
        f"<body><h1>{t}</h1>{body}</body></html>"
    )
