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

import json
import os
from pathlib import Path

from shapely.geometry.base import BaseGeometry

from engine.region.geometry import from_geojson, iou
from engine.region.summary import area_lost, zero_velocity_reach


def read_region(path: str | Path) -> dict:
    """A dense region.json (engine.region.run.write_region)."""
    region = json.loads(Path(path).read_text())
    if region.get("strategy") != "dense":
        raise ValueError(f"{path}: a condition page compares dense regions, this one is {region.get('strategy')!r}")
    return region


def region_polygons(region: dict) -> dict[str, BaseGeometry]:
    """A dense region's PBR, BR and coverage as shapely geometries."""
    return {name: from_geojson(region["polygons"][name]) for name in ("pbr", "br", "coverage")}


def region_row(label: str, region: dict, healthy: dict, retrained: dict | None) -> dict:
    """One region's figures beside the healthy reference's (and the retrained controller's, for the IoU)."""
    mine, reference = region_polygons(region), region_polygons(healthy)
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
        theirs = region_polygons(retrained)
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


def write_condition(out: Path, result: dict, sources: dict[str, Path] | None = None) -> dict[str, Path]:
    """condition.json (with `sources`: each label's region.json, relative to `out`, from which its page is
    drawn) and condition.md."""
    out.mkdir(parents=True, exist_ok=True)
    paths = {"json": out / "condition.json", "markdown": out / "condition.md"}
    relative = {label: os.path.relpath(Path(p).resolve(), out.resolve()) for label, p in (sources or {}).items()}
    paths["json"].write_text(json.dumps(result | ({"sources": relative} if relative else {}), indent=2))
    paths["markdown"].write_text(condition_markdown(result))
    return paths
