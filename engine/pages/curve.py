"""The training-curve page from curve.csv (engine.learn.train writes one row per iteration)."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import plotly.graph_objects as go
from plotly.subplots import make_subplots

from engine.pages.document import figure_div

CURVE_SERIES = (
    ("success_fraction", "success fraction"),
    ("mean_episode_length_s", "mean episode length (s)"),
    ("mean_step_reward", "mean reward per step"),
)
VALIDATION_SERIES = ("validation_healthy", "validation_mean", "validation_worst")


def read_curve(path: Path) -> dict[str, list[float]]:
    """curve.csv as columns of floats (NaN where a row leaves a cell empty). Raises ValueError naming the file
    when the columns the page draws are missing."""
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    needed = ("transitions", *(name for name, _ in CURVE_SERIES))
    if not rows or any(name not in rows[0] for name in needed):
        raise ValueError(f"{path}: not a training curve (its columns must include {', '.join(needed)})")

    def number(text: str | None) -> float:
        try:
            return float(text) if text not in (None, "") else math.nan
        except ValueError:
            return math.nan

    return {name: [number(r.get(name)) for r in rows] for name in rows[0]}


def curve_figure(curve: dict[str, list[float]], title: str) -> go.Figure:
    """Success, episode length and reward against policy transitions; validation success where logged."""
    x = curve["transitions"]
    fig = make_subplots(rows=3, cols=1, shared_xaxes=True, subplot_titles=[label for _, label in CURVE_SERIES])
    for row, (name, label) in enumerate(CURVE_SERIES, start=1):
        fig.add_trace(go.Scatter(x=x, y=curve[name], name=label), row, 1)
    for name in VALIDATION_SERIES:
        points = [(t, v) for t, v in zip(x, curve.get(name, []), strict=False) if not math.isnan(v)]
        if points:
            fig.add_trace(
                go.Scatter(x=[t for t, _ in points], y=[v for _, v in points], mode="lines+markers", name=name), 1, 1
            )
    fig.update_xaxes(title_text="policy transitions", row=3, col=1)
    fig.update_layout(title=title, height=800)
    return fig


def curve_page(path: Path, title: str) -> str:
    curve = read_curve(path)
    return figure_div(curve_figure(curve, title)) + f"<p>{len(curve['transitions'])} iterations.</p>"
