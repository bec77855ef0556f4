"""The dose-response page from dose_response.json (engine.analyses.dose_response)."""

from __future__ import annotations

import html

import plotly.graph_objects as go

from engine.pages.document import figure_div

COLOURS = {"all muscles": "#1f77b4", "plantarflexors": "#d62728", "dorsiflexors": "#2ca02c"}


def dose_response_figure(result: dict) -> go.Figure:
    """BR area (% of healthy) against strength (%) per weakened group, with Pai and Patton's onsets."""
    fig = go.Figure()
    for group, rows in result["curves"].items():
        fig.add_trace(
            go.Scatter(
                x=[100 * r["strength"] for r in rows],
                y=[100 * r["br_area_share"] for r in rows],
                mode="lines+markers",
                name=group,
                line={"color": COLOURS.get(group)},
            )
        )
    for group, onset in result["shrink_onset"].items():
        if onset.get("pai_patton_1997") is not None:
            fig.add_vline(
                x=100 * onset["pai_patton_1997"],
                line={"dash": "dot", "color": COLOURS.get(group, "grey")},
                annotation_text=f"Pai & Patton 1997: {group}",
                annotation_textangle=-90,
            )
    fig.update_layout(
        title=f"BR area against strength ({result['trials_per_region']} trials per region, matched sampling)",
        xaxis={"title": "strength (% of healthy)", "autorange": "reversed"},
        yaxis={"title": "BR area (% of healthy)"},
        template="plotly_white",
    )
    return fig


def dose_response_page(result: dict) -> str:
    onset = "".join(
        f"<li>{html.escape(g)}: below 95% of healthy area at {v['strength_below_95pct_area']}; Pai and Patton: "
        f"{v['pai_patton_1997']}</li>"
        for g, v in result["shrink_onset"].items()
    )
    return (
        f"<p>Controller {html.escape(result['controller'])}.</p>"
        + figure_div(dose_response_figure(result))
        + f"<ul>{onset}</ul>"
    )
