"""The region page: Plotly figure in the layout of the paper's Figure 5, written as self-contained HTML."""

from __future__ import annotations

import numpy as np
import plotly.graph_objects as go
from plotly.subplots import make_subplots
from shapely.geometry import MultiPolygon
from shapely.geometry.base import BaseGeometry

from engine.region.margins import HEEL_M, TOE_M


def outline(region: BaseGeometry | None) -> tuple[list, list]:
    """Exterior rings of a (Multi)Polygon as one x and one y list, rings separated by None (for Plotly)."""
    xs: list = []
    ys: list = []
    if region is None or region.is_empty:
        return xs, ys
    for p in region.geoms if isinstance(region, MultiPolygon) else [region]:
        x, y = p.exterior.xy
        xs += [*x, None]
        ys += [*y, None]
    return xs, ys


def reference_lines(
    omega: float, x_range: tuple[float, float], showlegend: bool = True, hovertemplate: str | None = None
) -> list[go.Scatter]:
    """The LIP limits v = omega (u - x) for the toe and the heel, and the zero-velocity line."""
    xs = np.array(x_range)
    lines = [
        go.Scatter(
            x=xs,
            y=omega * (u - xs),
            mode="lines",
            name=f"LIP limit v = ω({u} − x)",
            showlegend=showlegend,
            hovertemplate=hovertemplate,
            line={"dash": "dash", "color": "grey", "width": 1},
        )
        for u in (TOE_M, HEEL_M)
    ]
    lines.append(
        go.Scatter(
            x=xs,
            y=[0.0, 0.0],
            mode="lines",
            name="zero velocity",
            showlegend=showlegend,
            hovertemplate=hovertemplate,
            line={"dash": "dot", "color": "black", "width": 1},
        )
    )
    return lines


def trajectory_traces(trajectories: list[np.ndarray], name: str = "trajectories") -> list[go.Scattergl]:
    """COM trajectories (arrays with columns time, x, v, ...) as thin lines in the (x, v) plane, one legend
    entry for all of them."""
    return [
        go.Scattergl(
            x=t[:, 1],
            y=t[:, 2],
            mode="lines",
            line={"width": 1, "color": "lightsteelblue"},
            name=name,
            showlegend=k == 0,
            legendgroup=name,
        )
        for k, t in enumerate(trajectories)
    ]


def region_figure(
    initial_com: np.ndarray,
    success: np.ndarray,
    pbr: BaseGeometry,
    br: BaseGeometry,
    trajectories: list[np.ndarray],
    omega: float,
    title: str,
    adaptive: BaseGeometry | None = None,
) -> go.Figure:
    """Left: successful and failed initial states with the PBR. Right: trajectories with the BR.
    Both: the LIP limits and the zero-velocity line."""
    fig = make_subplots(
        rows=1, cols=2, subplot_titles=("initial states and PBR", "trajectories and final BR"), shared_yaxes=True
    )
    x_all = np.concatenate([initial_com[:, 0], *(t[:, 1] for t in trajectories)]) if len(initial_com) else np.zeros(1)
    lo, hi = float(np.nanmin(x_all)) - 0.05, float(np.nanmax(x_all)) + 0.05
    for col in (1, 2):
        for line in reference_lines(omega, (lo, hi), showlegend=col == 1):
            fig.add_trace(line, 1, col)
    fig.add_trace(
        go.Scattergl(
            x=initial_com[success, 0],
            y=initial_com[success, 1],
            mode="markers",
            marker={"size": 3, "color": "seagreen"},
            name="recovered",
        ),
        1,
        1,
    )
    fig.add_trace(
        go.Scattergl(
            x=initial_com[~success, 0],
            y=initial_com[~success, 1],
            mode="markers",
            marker={"size": 3, "color": "indianred"},
            name="fell",
        ),
        1,
        1,
    )
    px, py = outline(pbr)
    fig.add_trace(go.Scatter(x=px, y=py, mode="lines", name="PBR", line={"color": "navy", "width": 2}), 1, 1)
    if adaptive is not None and not adaptive.is_empty:
        ax, ay = outline(adaptive)
        fig.add_trace(
            go.Scatter(x=ax, y=ay, mode="lines", name="adaptive region", line={"color": "darkorange", "width": 2}), 1, 1
        )
    for trace in trajectory_traces(trajectories):
        fig.add_trace(trace, 1, 2)
    bx, by = outline(br)
    fig.add_trace(go.Scatter(x=bx, y=by, mode="lines", name="BR", line={"color": "crimson", "width": 2}), 1, 2)
    fig.update_xaxes(title_text="COM x relative to the ankle (m)", range=[lo, hi])
    fig.update_yaxes(title_text="COM velocity (m/s)", row=1, col=1)
    fig.update_layout(title=title, height=600, width=1200)
    return fig
