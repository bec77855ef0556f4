"""Plotly figures over time: a recording's margins against a region, and a subject's figures over visits."""

from __future__ import annotations

import plotly.graph_objects as go
from plotly.subplots import make_subplots

METHOD_COLOURS = {"cop_filter": "navy", "force_integration": "darkorange"}
METHOD_LABELS = {"cop_filter": "COP filter", "force_integration": "force integration"}
BELOW = {"orientation": "h", "yanchor": "top", "y": -0.18, "font": {"size": 10}}
"""The legend under the plot: beside it, it leaves a phone's plot a few pixels wide."""


def margins_over_time_figure(detail: dict, title: str) -> go.Figure:
    """Margin to the region's BR (top) and COM x relative to the ankle (bottom) over the recording, per COM
    method; the zero line is the region's edge."""
    fig = make_subplots(
        rows=2, cols=1, shared_xaxes=True, vertical_spacing=0.08, subplot_titles=("margin to the BR", "COM x")
    )
    for method, trace in detail["traces"].items():
        colour, label = METHOD_COLOURS.get(method, "grey"), METHOD_LABELS.get(method, method)
        if trace.get("margin_m") is not None:
            fig.add_trace(
                go.Scatter(
                    x=trace["time_s"],
                    y=[None if m is None else 100 * m for m in trace["margin_m"]],
                    mode="lines",
                    name=f"margin, {label}",
                    line={"color": colour, "width": 1.5},
                    hovertemplate="t = %{x:.2f} s<br>margin = %{y:.2f} cm<extra>" + label + "</extra>",
                ),
                row=1,
                col=1,
            )
        fig.add_trace(
            go.Scatter(
                x=trace["time_s"],
                y=[100 * x for x in trace["x_m"]],
                mode="lines",
                name=f"COM x, {label}",
                line={"color": colour, "width": 1, "dash": "dot"},
                hovertemplate="t = %{x:.2f} s<br>x = %{y:.2f} cm<extra>" + label + "</extra>",
            ),
            row=2,
            col=1,
        )
    fig.add_hline(y=0, line={"color": "crimson", "width": 1}, row=1, col=1)
    fig.update_yaxes(title_text="margin (cm), + inside", row=1, col=1)
    fig.update_yaxes(title_text="COM x from the ankle (cm)", row=2, col=1)
    fig.update_xaxes(title_text="time (s)", row=2, col=1)
    fig.update_layout(title=title, height=560, legend=BELOW, hovermode="x unified", margin={"l": 50, "r": 20})
    return fig


TIMELINE_SERIES = (
    ("area_pct", "PBR area (% of healthy)", "navy", "circle", 13, "top center", "%{y:.0f}%"),
    ("forward_cm", "reach forward (cm)", "seagreen", "triangle-up", 10, "middle right", "%{y:.1f} cm"),
    ("backward_cm", "reach backward (cm)", "crimson", "triangle-down", 10, "middle left", "%{y:.1f} cm"),
)
"""(point key, name, colour, marker, marker size, where its value is written, how) of each series over visits.
The two axes are scaled apart, so a point of one series can land exactly on another's (81% of healthy under a
reach of 4.8 cm): each has its own marker shape, the area's drawn larger beneath, and its value written on a
side of its own."""


def timeline_figure(points: list[dict], title: str) -> go.Figure:
    """PBR area as % of the matched healthy reference (left axis) and the zero-velocity reach forward and
    backward in cm (right axis), one point per visit (its newest region), each point labelled with its value."""
    fig = make_subplots(specs=[[{"secondary_y": True}]])
    dates = [p["date"] for p in points]
    labels = [f"v{p['version']}, region #{p['region_id']}: {p['reading']}" for p in points]
    for key, name, colour, symbol, size, position, value in TIMELINE_SERIES:
        area = key == "area_pct"
        shown = "area %{y:.0f}% of healthy" if area else name + " %{y:.1f}"
        fig.add_trace(
            go.Scatter(
                x=dates,
                y=[p[key] for p in points],
                mode="lines+markers+text",
                name=name,
                text=labels,
                texttemplate=value,
                textposition=position,
                textfont={"color": colour, "size": 11},
                marker={"symbol": symbol, "size": size, "color": colour, "line": {"color": "white", "width": 1}},
                line={"color": colour} if area else {"color": colour, "dash": "dash"},
                hovertemplate="%{x}<br>%{text}<br>" + shown + "<extra></extra>",
                cliponaxis=False,
            ),
            secondary_y=not area,
        )
    fig.update_yaxes(
        title_text="PBR area, % of the healthy reference", rangemode="tozero", tickformat=".0f", secondary_y=False
    )
    # Its own round ticks: synchronised with the left axis they read 3.03, 6.06, ...
    fig.update_yaxes(
        title_text="reach at v = 0 (cm)", rangemode="tozero", tickmode="auto", nticks=6, tickformat=".0f",
        showgrid=False, secondary_y=True,
    )  # fmt: skip
    fig.update_xaxes(title_text="visit date", type="date", tickvals=dates, tickformat="%Y-%m-%d")
    fig.update_layout(title=title, height=420, legend=BELOW, hovermode="closest", margin={"l": 50, "r": 50})
    return fig
