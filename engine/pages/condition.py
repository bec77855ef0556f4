"""The condition page from condition.json and the region.json files it names (engine.analyses.conditions)."""

from __future__ import annotations

import html
import json
from pathlib import Path

import plotly.graph_objects as go
from plotly.subplots import make_subplots
from shapely.ops import unary_union

from engine.analyses.conditions import TABLE_COLUMNS, region_polygons
from engine.pages.document import figure_div
from engine.region.figure import outline, reference_lines

COLOURS = ("grey", "crimson", "royalblue", "darkorange", "seagreen", "purple")
"""Line colours of the page's regions, the healthy reference first."""


def condition_figure(result: dict, regions: dict[str, dict]) -> go.Figure:
    """PBR (left) and BR (right) of every region over the healthy one, with the LIP limits."""
    fig = make_subplots(rows=1, cols=2, subplot_titles=("PBR (initial states)", "BR (trajectories)"), shared_yaxes=True)
    omega = next(iter(regions.values()))["figures"]["omega_per_s"]
    polygons = {label: region_polygons(region) for label, region in regions.items()}
    every = unary_union([p[name] for p in polygons.values() for name in ("pbr", "br")])
    x_lo, v_lo, x_hi, v_hi = every.bounds if not every.is_empty else (-0.1, -0.5, 0.2, 0.5)
    x_range = (x_lo - 0.02, x_hi + 0.02)
    for col in (1, 2):
        for line in reference_lines(omega, x_range, showlegend=col == 1):
            fig.add_trace(line, 1, col)
    for k, label in enumerate(regions):
        for col, name in ((1, "pbr"), (2, "br")):
            x, y = outline(polygons[label][name])
            dash = "dot" if label == result["healthy"] else "solid"
            fig.add_trace(
                go.Scatter(
                    x=x,
                    y=y,
                    mode="lines",
                    name=label,
                    legendgroup=label,
                    showlegend=col == 1,
                    line={"color": COLOURS[k % len(COLOURS)], "width": 2, "dash": dash},
                ),
                1,
                col,
            )
    fig.update_xaxes(title_text="COM x relative to the ankle (m)", range=list(x_range))
    fig.update_yaxes(title_text="COM velocity (m/s)", range=[v_lo - 0.05, v_hi + 0.05], row=1, col=1)
    fig.update_layout(title=result["title"], height=560, width=1200)
    return fig


def source_regions(result: dict, directory: Path) -> dict[str, dict] | None:
    """The region.json of each label that condition.json's `sources` names (relative to its directory), or
    None when it names none or one is missing."""
    sources = result.get("sources") or {}
    paths = {label: directory / p for label, p in sources.items()}
    if not paths or not all(p.is_file() for p in paths.values()):
        return None
    return {label: json.loads(p.read_text()) for label, p in paths.items()}


def condition_page(result: dict, regions: dict[str, dict] | None) -> str:
    """The figure (when the regions are at hand), the table and a note on sampling."""
    head = "".join(f"<th>{html.escape(name)}</th>" for name, _ in TABLE_COLUMNS)
    body = "".join(
        f"<tr><th>{html.escape(r['label'])}<br><small>{html.escape(str(r['profile_adaptation']))}</small></th>"
        + "".join(f"<td>{html.escape(cell(r))}</td>" for _, cell in TABLE_COLUMNS)
        + "</tr>"
        for r in result["rows"]
    )
    note = (
        f"{result['rows'][0]['trials']} trials each, the same initial states. Areas in m x m/s, in parentheses "
        f"as % of '{html.escape(result['healthy'])}'; lost: the healthy BR's area missing above (moving forward: "
        "recovering from backward leans) and below the zero-velocity line, in % of the healthy BR."
    )
    figure = (
        figure_div(condition_figure(result, regions))
        if regions
        else "<p>The regions' files are not at hand: the table alone.</p>"
    )
    return figure + f"<table><thead><tr><th>region</th>{head}</tr></thead><tbody>{body}</tbody></table><p>{note}</p>"
