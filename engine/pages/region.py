"""The region page from region.json and the trials.csv beside it."""

from __future__ import annotations

import html
from pathlib import Path

import numpy as np

from engine.pages.document import figure_div
from engine.region.figure import region_figure
from engine.region.geometry import alpha_shape, from_geojson
from engine.region.run import read_trials_csv

SHOWN_FIGURES = (
    ("trials", "{:d}"),
    ("successes", "{:d}"),
    ("success_rate", "{:.3f}"),
    ("pbr_area", "{:.4f}"),
    ("br_area", "{:.4f}"),
    ("adaptive_area", "{:.4f}"),
    ("internal_success_rate", "{:.3f}"),
    ("omega_per_s", "{:.3f}"),
    ("wall_time_s", "{:.1f}"),
)
"""region.json figures shown in the page's table, where present, and how."""


def region_page(region: dict, trials_csv: Path, title: str) -> str:
    """Body of a region page: the figure (initial states and PBR; BR, or the adaptive region), then a table
    of the figures. The trajectories behind a dense BR are not stored, so the right panel shows the BR
    outline alone."""
    trials = read_trials_csv(trials_csv)
    initial_com = np.column_stack([trials["com_x_m"], trials["com_v_m_s"]])
    success = trials["success"]
    polygons = region["polygons"]
    omega = float(region["figures"]["omega_per_s"])
    if region["strategy"] == "adaptive":
        adaptive = from_geojson(polygons["adaptive"])
        figure = region_figure(
            initial_com, success, alpha_shape(initial_com[success]), adaptive, [], omega, title, adaptive
        )
    else:
        pbr, br = from_geojson(polygons["pbr"]), from_geojson(polygons["br"])
        figure = region_figure(initial_com, success, pbr, br, [], omega, title)
    rows = "".join(
        f"<tr><th>{html.escape(name)}</th><td>{fmt.format(region['figures'][name])}</td></tr>"
        for name, fmt in SHOWN_FIGURES
        if isinstance(region["figures"].get(name), int | float)
    )
    provenance = region.get("provenance", {})
    about = ", ".join(
        f"{k} {html.escape(str(provenance[k]))}" for k in ("controller", "seed", "code_version") if k in provenance
    )
    return (
        figure_div(figure)
        + f"<table>{rows}</table><p>{html.escape(region['strategy'])} region; {about}. Areas in m x m/s.</p>"
    )
