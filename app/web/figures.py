"""Plotly figures for the dashboard: regions in the (x, v) plane with the LIP limits and the zero-velocity line."""

from __future__ import annotations

import numpy as np
import plotly.graph_objects as go
from shapely.geometry import MultiPolygon
from shapely.geometry.base import BaseGeometry

from app import regions as views
from app.models import Region
from engine.region.margins import HEEL_M, TOE_M

PLOT_X_RANGE = (-0.25, 0.35)
HOVER = "x = %{x:.4f} m<br>v = %{y:.4f} m/s<extra>%{fullData.name}</extra>"
COLOURS = ("navy", "crimson", "darkorange", "teal", "purple", "olive", "saddlebrown", "deeppink")


def outline(geometry: BaseGeometry | None) -> tuple[list, list]:
    xs: list = []
    ys: list = []
    if geometry is None or geometry.is_empty:
        return xs, ys
    for poly in geometry.geoms if isinstance(geometry, MultiPolygon) else [geometry]:
        x, y = poly.exterior.xy
        xs += [*x, None]
        ys += [*y, None]
    return xs, ys


def add_lip_and_zero_velocity(fig: go.Figure, omega: float) -> None:
    xs = np.array(PLOT_X_RANGE)
    for u, name in ((TOE_M, f"LIP limit v = ω({TOE_M} − x)"), (HEEL_M, f"LIP limit v = ω({HEEL_M} − x)")):
        fig.add_trace(
            go.Scatter(
                x=xs,
                y=omega * (u - xs),
                mode="lines",
                name=name,
                hovertemplate=HOVER,
                line={"dash": "dash", "color": "grey", "width": 1},
            )
        )
    fig.add_trace(
        go.Scatter(
            x=xs,
            y=[0.0, 0.0],
            mode="lines",
            name="zero velocity",
            hovertemplate=HOVER,
            line={"dash": "dot", "color": "black", "width": 1},
        )
    )


def add_region(fig: go.Figure, region: Region, label: str, colour: str) -> None:
    key = views.pbr_key(region)
    for polygon_key, dash, suffix in ((key, "solid", "PBR"), ("br", "dash", "BR")):
        if polygon_key is None:
            continue
        xs, ys = outline(views.polygon(region, polygon_key))
        fig.add_trace(
            go.Scatter(
                x=xs,
                y=ys,
                mode="lines",
                name=f"{label} {suffix}",
                hovertemplate=HOVER,
                line={"color": colour, "dash": dash, "width": 2},
            )
        )


def add_states(fig: go.Figure, margins: dict) -> None:
    s = margins["states"]
    recoverable = np.asarray(s["recoverable"], dtype=bool)
    margin = np.array([np.nan if m is None else m for m in s["margin_m"]], dtype=float)
    x, v = np.asarray(s["x_m"]), np.asarray(s["v_m_s"])
    for mask, name, colour in (
        (recoverable, "queried: recoverable", "seagreen"),
        (~recoverable, "queried: not", "red"),
    ):
        fig.add_trace(
            go.Scatter(
                x=x[mask],
                y=v[mask],
                mode="markers+lines" if margins.get("trajectory_summary") else "markers",
                name=name,
                customdata=margin[mask],
                marker={"color": colour, "size": 6},
                line={"width": 0.5, "color": colour},
                hovertemplate="x = %{x:.4f} m<br>v = %{y:.4f} m/s<br>margin = %{customdata:.4f} m<extra></extra>",
            )
        )


def regions_figure(
    regions: list[Region], reference: Region | None, omega: float, title: str, margins: dict | None = None
) -> go.Figure:
    fig = go.Figure()
    add_lip_and_zero_velocity(fig, omega)
    if reference is not None:
        add_region(fig, reference, f"healthy reference #{reference.id}", "grey")
    for i, region in enumerate(regions):
        version = f", profile v{region.profile.version}" if region.profile else ""
        add_region(fig, region, f"#{region.id} ({region.controller.name}{version})", COLOURS[i % len(COLOURS)])
    if margins is not None:
        add_states(fig, margins)
    fig.update_layout(
        title=title,
        height=560,
        xaxis_title="COM x relative to the ankle (m)",
        yaxis_title="COM velocity (m/s)",
        xaxis={"range": list(PLOT_X_RANGE)},
        hovermode="closest",
        legend={"font": {"size": 10}},
    )
    return fig


def figure_html(fig: go.Figure, div_id: str) -> str:
    """The figure as a div plus its script; plotly.js itself is loaded once in the page head."""
    return fig.to_html(full_html=False, include_plotlyjs=False, div_id=div_id, config={"displaylogo": False})
