"""The page of one simulated trial from its com.csv, joints.csv and activations.csv (engine.trials.simulate)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from engine.pages.document import figure_div


def read_series(path: Path) -> tuple[list[str], np.ndarray]:
    """A time-series CSV: its column names and values (T, columns), time first."""
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    if len(rows) < 2 or rows[0][0] != "time_s":
        raise ValueError(f"{path}: not a trial time series (its first column must be time_s)")
    return rows[0], np.array(rows[1:], dtype=float)


def trial_figure(directory: Path, title: str) -> go.Figure:
    """COM state, COM against time, joint angles and activations of the trial in directory."""
    _, com = read_series(directory / "com.csv")
    joint_names, joints = read_series(directory / "joints.csv")
    muscle_names, activations = read_series(directory / "activations.csv")
    fig = make_subplots(
        rows=2,
        cols=2,
        subplot_titles=(
            "COM state (x relative to the ankle, velocity)",
            "COM against time",
            "Joint angles",
            "Muscle activations",
        ),
    )
    time = com[:, 0]
    fig.add_trace(
        go.Scatter(x=com[:, 1], y=com[:, 2], mode="lines+markers", name="COM state", marker={"size": 3}), 1, 1
    )
    fig.add_trace(go.Scatter(x=time, y=com[:, 1], name="COM x (m)"), 1, 2)
    fig.add_trace(go.Scatter(x=time, y=com[:, 2], name="COM v (m/s)"), 1, 2)
    for k, name in enumerate(joint_names[1:], start=1):
        fig.add_trace(go.Scatter(x=joints[:, 0], y=joints[:, k], name=name.removesuffix("_deg") + " (deg)"), 2, 1)
    for k, name in enumerate(muscle_names[1:], start=1):
        fig.add_trace(go.Scatter(x=activations[:, 0], y=activations[:, k], name=name), 2, 2)
    fig.update_xaxes(title_text="COM x (m)", row=1, col=1)
    fig.update_yaxes(title_text="COM v (m/s)", row=1, col=1)
    for r, c in ((1, 2), (2, 1), (2, 2)):
        fig.update_xaxes(title_text="time (s)", row=r, col=c)
    fig.update_layout(title=title, height=800)
    return fig


def trial_page(directory: Path, title: str) -> str:
    return figure_div(trial_figure(directory, title))
