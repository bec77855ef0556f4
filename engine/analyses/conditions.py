"""`balance conditions`: one page per patient condition, in the layout of the paper's Figures 11 and 12.

A page sets regions of the same initial states (same trial count and seed: matched sampling, so that their
areas compare) over a healthy reference: the controller retrained on the condition, the healthy controller
driving the patient's muscles (what a service without adaptation computes), the profile-conditioned one.
For each: success, areas (m x m/s, the paper's unit: its figures plot COM x in m against velocity in m/s),
reach along the zero-velocity line, where the healthy region is lost (above the zero-velocity line: moving
forward, which is recovering from a backward lean; below: moving backward), and the IoU with the retrained
controller's regions inside the coverage of the initial states (as the adaptive search is judged).
"""

from __future__ import annotations

import html
import json
from pathlib import Path

import plotly.graph_objects as go
from plotly.subplots import make_subplots
from shapely.geometry.base import BaseGeometry
from shapely.ops import unary_union

from engine.region.figure import outline, reference_lines
from engine.region.geometry import from_geojson, iou
from engine.region.summary import area_lost, zero_velocity_reach

COLOURS = ("grey", "crimson", "royalblue", "darkorange", "seagreen", "purple")
"""Line colours of the page's regions, the healthy reference first."""


def read_region(path: str | Path) -> dict:
    """A dense region.json (engine.region.run.write_region)."""
    region = json.loads(Path(path).read_text())
    if region.get("strategy") != "dense":
        raise ValueError(f"{path}: a condition page compares dense regions, this one is {region.get('strategy')!r}")
    return region


def _polygons(region: dict) -> dict[str, BaseGeometry]:
    return {name: from_geojson(region["polygons"][name]) for name in ("pbr", "br", "coverage")}


def region_row(label: str, region: dict, healthy: dict, retrained: dict | None) -> dict:
    """One region's figures beside the healthy reference's (and the retrained controller's, for the IoU)."""
    mine, reference = _polygons(region), _polygons(healthy)
    f = region["figures"]
    row = {
        "label": label,
        "controller": region["provenance"]["controller"],
        "profile_adaptation": region["provenance"].get("profile_adaptation"),
        "trials": f["trials"],
        "success_rate": f["success_rate"],
        "internal_success_rate": f["internal_success_rate"],
        "pbr_area": f["pbr_area"],
        "br_area": f["br_area"],
        "pbr_area_pct_of_healthy": 100.0 * f["pbr_area"] / healthy["figures"]["pbr_area"],
        "br_area_pct_of_healthy": 100.0 * f["br_area"] / healthy["figures"]["br_area"],
        "pbr_reach": zero_velocity_reach(mine["pbr"]),
        "br_reach": zero_velocity_reach(mine["br"]),
        "pbr_lost": area_lost(mine["pbr"], reference["pbr"]),
        "br_lost": area_lost(mine["br"], reference["br"]),
    }
    if retrained is not None:
        theirs = _polygons(retrained)
        coverage = theirs["coverage"]
        for name in ("pbr", "br"):
            row[f"{name}_iou_with_retrained"] = iou(
                mine[name].intersection(coverage), theirs[name].intersection(coverage)
            )
    return row


def condition_result(title: str, regions: dict[str, dict], healthy: str, retrained: str | None = None) -> dict:
    """regions: label -> dense region JSON, all of the same initial states; healthy and retrained: labels."""
    trial_counts = {r["figures"]["trials"] for r in regions.values()}
    seeds = {r["provenance"]["seed"] for r in regions.values()}
    if len(trial_counts) > 1 or len(seeds) > 1:
        raise ValueError(
            f"regions of different sampling (trials {sorted(trial_counts)}, seeds {sorted(seeds)}): "
            "an alpha shape of fewer points is smaller, compare them only at matched sampling"
        )
    other = regions[retrained] if retrained else None
    rows = [region_row(label, r, regions[healthy], other) for label, r in regions.items()]
    return {"title": title, "healthy": healthy, "retrained": retrained, "rows": rows}


def condition_figure(result: dict, regions: dict[str, dict]) -> go.Figure:
    """PBR (left) and BR (right) of every region over the healthy one, with the LIP limits."""
    fig = make_subplots(rows=1, cols=2, subplot_titles=("PBR (initial states)", "BR (trajectories)"), shared_yaxes=True)
    omega = next(iter(regions.values()))["figures"]["omega_per_s"]
    polygons = {label: _polygons(region) for label, region in regions.items()}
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


TABLE_COLUMNS = (
    ("success", lambda r: f"{100 * r['success_rate']:.1f}%"),
    ("inside PBR", lambda r: f"{100 * r['internal_success_rate']:.1f}%"),
    ("PBR area", lambda r: f"{r['pbr_area']:.4f} ({r['pbr_area_pct_of_healthy']:.0f}%)"),
    ("BR area", lambda r: f"{r['br_area']:.4f} ({r['br_area_pct_of_healthy']:.0f}%)"),
    ("BR reach fwd / bwd (cm)", lambda r: f"{r['br_reach']['forward_cm']:.1f} / {r['br_reach']['backward_cm']:.1f}"),
    (
        "BR lost above / below v = 0",
        lambda r: f"{r['br_lost']['moving_forward_pct']:.0f}% / {r['br_lost']['moving_backward_pct']:.0f}%",
    ),
    ("IoU PBR / BR with retrained", lambda r: _iou_text(r)),
)


def _iou_text(row: dict) -> str:
    if "pbr_iou_with_retrained" not in row:
        return "-"
    return f"{row['pbr_iou_with_retrained']:.3f} / {row['br_iou_with_retrained']:.3f}"


def condition_html(result: dict, figure: go.Figure) -> str:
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
    return (
        f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(result['title'])}</title>"
        "<style>body{font-family:sans-serif;margin:1.5em}table{border-collapse:collapse}"
        "td,th{border:1px solid #ccc;padding:4px 8px;text-align:right}th{text-align:left}</style></head><body>"
        f"<h1>{html.escape(result['title'])}</h1>"
        + figure.to_html(include_plotlyjs=True, full_html=False)
        + f"<table><thead><tr><th>region</th>{head}</tr></thead><tbody>{body}</tbody></table><p>{note}</p>"
        "</body></html>"
    )


def condition_markdown(result: dict) -> str:
    """The page's table as Markdown, for the docs."""
    names = [name for name, _ in TABLE_COLUMNS]
    lines = [
        f"| region | adaptation | {' | '.join(names)} |",
        "|" + "---|" * (len(names) + 2),
        *(
            f"| {r['label']} | {r['profile_adaptation']} | {' | '.join(cell(r) for _, cell in TABLE_COLUMNS)} |"
            for r in result["rows"]
        ),
    ]
    return "\n".join(lines) + "\n"


def write_condition(out: Path, result: dict, regions: dict[str, dict]) -> dict[str, Path]:
    out.mkdir(parents=True, exist_ok=True)
    paths = {"json": out / "condition.json", "html": out / "condition.html", "markdown": out / "condition.md"}
    paths["json"].write_text(json.dumps(result, indent=2))
    paths["html"].write_text(condition_html(result, condition_figure(result, regions)))
    paths["markdown"].write_text(condition_markdown(result))
    return paths
