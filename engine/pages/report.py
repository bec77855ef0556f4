"""The paper report's page from report.json (engine.analyses.paper_report): Table 2's layout, resting
activations, the dense regions beside the paper's, and each lean's histories (Figures 7-10)."""

from __future__ import annotations

import html
import json

import numpy as np
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from engine.analyses.paper_report import ACTIVATIONS, JOINTS, PAPER_REGIONS, PAPER_TABLE_2
from engine.model.compiled import MUSCLE_NAMES, SIDES
from engine.pages.document import figure_div
from engine.trials.episodes import SWAY_WINDOW_S
from engine.trials.evaluate import REST_TARGETS


def rest_activation_traces(rest_median: np.ndarray) -> list[go.Bar]:
    """Horizontal bars, right and left, of each muscle's median resting activation (18,)."""
    n = len(MUSCLE_NAMES)
    return [
        go.Bar(y=list(MUSCLE_NAMES), x=rest_median[k * n : (k + 1) * n], orientation="h", name=f"at rest, {side}")
        for k, side in enumerate(SIDES)
    ]


def _band(fig: go.Figure, t: np.ndarray, m: np.ndarray, s: np.ndarray, name: str, row: int, col: int) -> None:
    fig.add_trace(
        go.Scatter(
            x=np.concatenate([t, t[::-1]]),
            y=np.concatenate([m + s, (m - s)[::-1]]),
            fill="toself",
            line={"width": 0},
            opacity=0.25,
            showlegend=False,
            hoverinfo="skip",
        ),
        row,
        col,
    )
    fig.add_trace(go.Scatter(x=t, y=m, mode="lines", name=name), row, col)


def lean_figure(series: dict, title: str) -> go.Figure:
    """A lean's successes (engine.analyses.paper_report.lean_series): mean COM path with the start and end
    states, mean +- SD of COM state and joint angles, mean activations, resting activations."""
    time = np.asarray(series["time_s"])
    mean, sd = np.asarray(series["mean"]), np.asarray(series["sd"])
    fig = make_subplots(
        rows=2,
        cols=3,
        column_widths=[0.36, 0.36, 0.28],
        specs=[[{}, {}, {"rowspan": 2}], [{}, {}, None]],
        subplot_titles=(
            "COM state: mean path, starts and ends",
            "COM state (mean +- SD)",
            f"activation at rest (last {SWAY_WINDOW_S:g} s, median)",
            "joint angles (deg, mean +- SD)",
            "activations (mean)",
        ),
    )
    for trace in rest_activation_traces(np.asarray(series["rest_median"])):
        fig.add_trace(trace, 1, 3)
    fig.add_vline(x=REST_TARGETS["tib_ant_max"], line_dash="dot", line_color="grey", row=1, col=3)
    fig.update_xaxes(title_text="activation", row=1, col=3)
    fig.add_trace(go.Scatter(x=mean[:, 0], y=mean[:, 1], mode="lines", name="mean path"), 1, 1)
    for key, colour, name in (("initial_com", "red", "start"), ("final_com", "blue", "end")):
        points = np.asarray(series[key]).reshape(-1, 2)
        fig.add_trace(
            go.Scatter(x=points[:, 0], y=points[:, 1], mode="markers", marker={"color": colour, "size": 4}, name=name),
            1,
            1,
        )
    for j, name in enumerate(("com_x (m)", "com_vel_x (m/s)")):
        _band(fig, time, mean[:, j], sd[:, j], name, 1, 2)
    for j, name in enumerate(JOINTS[:4]):
        _band(fig, time, np.degrees(mean[:, 2 + j]), np.degrees(sd[:, 2 + j]), name, 2, 1)
    for j, name in enumerate(ACTIVATIONS):
        fig.add_trace(go.Scatter(x=time, y=mean[:, 9 + j], mode="lines", name=name), 2, 2)
    fig.update_xaxes(title_text="COM x (m)", row=1, col=1)
    fig.update_yaxes(title_text="COM velocity (m/s)", row=1, col=1)
    for r, c in ((1, 2), (2, 1), (2, 2)):
        fig.update_xaxes(title_text="time (s)", row=r, col=c)
    fig.update_layout(title=title, height=900, width=1300)
    return fig


def _fmt(mean: float | None, sd: float | None, digits: int = 3) -> str:
    return "n/a" if mean is None else f"{mean:.{digits}f} ± {sd:.{digits}f}"


def report_page(result: dict) -> str:
    """Body of the report page: the tables, then a figure per lean whose series report.json holds."""
    rows = []
    for key, paper in PAPER_TABLE_2.items():
        ours = result["table_2"][key]
        cells = [_fmt(ours["mean"], ours["sd"])] + [_fmt(*paper[c]) for c in paper]
        rows.append(f"<tr><th>{key}</th>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    table2 = (
        "<table><tr><th></th><th>this controller</th><th>paper method 1</th>"
        "<th>paper method 2</th><th>paper method 3</th><th>experimental</th></tr>" + "".join(rows) + "</table>"
    )
    region_rows = []
    for label, ours in result["regions"].items():
        paper = PAPER_REGIONS.get(label, {})
        region_rows.append(
            f"<tr><th>{html.escape(label)}</th><td>{ours.get('success_rate', float('nan')):.3f}</td>"
            f"<td>{paper.get('success_rate', '')}</td><td>{ours.get('successes')}</td>"
            f"<td>{paper.get('pbr_successes', '')}</td><td>{ours.get('internal_success_rate', float('nan')):.3f}</td>"
            f"<td>{paper.get('internal_success_rate', '')}</td><td>{ours.get('trials')}</td></tr>"
        )
    regions = (
        (
            "<table><tr><th></th><th>success</th><th>paper</th><th>PBR successes</th>"
            "<th>paper</th><th>internal success</th><th>paper</th><th>trials</th></tr>"
            + "".join(region_rows)
            + "</table>"
        )
        if region_rows
        else "<p>No region files given.</p>"
    )
    leans = "".join(
        f"<li>{k}: {html.escape(json.dumps({f: x for f, x in v.items() if f != 'rest_activation'}))}</li>"
        for k, v in result["leans"].items()
    )
    series = result.get("lean_series") or {}
    plots = "".join(
        figure_div(
            lean_figure(
                series[name],
                f"{name} lean ({lean['mean_ankle_deg']} deg, SD 0.1 deg): {lean['trials_shown']} successes",
            )
        )
        for name, lean in result["leans"].items()
        if name in series
    )
    if not plots:
        plots = "<p>This report.json holds no lean histories (written before they were stored): tables only.</p>"
    return (
        f"<p>Controller {html.escape(result['controller'])}, seed {result['seed']}.</p>"
        f"<h2>Final posture (Table 2 layout), {result['table_2']['trials_run']} trials run</h2>{table2}"
        f"<h2>Muscle activation at rest</h2>{_rest_table(result)}"
        f"<h2>Dense regions</h2>{regions}<h2>Lean recovery</h2><ul>{leans}</ul>{plots}"
    )


def _rest_table(result: dict) -> str:
    """Median resting activation per muscle (right / left) of the Table-2 successes and of each lean, with
    the target checks."""
    sets = {"method-2 test states": result["rest_activation"]} | {
        f"{k} lean": v["rest_activation"] for k, v in result["leans"].items()
    }
    head = "".join(f"<th>{html.escape(k)}</th>" for k in sets)
    rows = []
    for muscle in MUSCLE_NAMES:
        cells = []
        for summary in sets.values():
            m = summary["median"]
            cells.append("n/a" if m is None else f"{m[f'{muscle}_r']:.3f} / {m[f'{muscle}_l']:.3f}")
        rows.append(f"<tr><th>{muscle}</th>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    for check in ("sum", "soleus_lead_over_other_plantarflexors", "tib_ant_max", "largest_side_difference"):
        cells = []
        for summary in sets.values():
            t = (summary["targets"] or {}).get(check)
            cells.append(
                "n/a"
                if t is None
                else f"{html.escape(json.dumps(t['value']))} ({t['target']}: {'met' if t['met'] else 'not met'})"
            )
        rows.append(f"<tr><th>{check}</th>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    return (
        f"<p>Mean activation over each success's last {SWAY_WINDOW_S:g} s, median over successes, right / left."
        "</p><table><tr><th></th>" + head + "</tr>" + "".join(rows) + "</table>"
    )
