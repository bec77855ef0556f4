"""A subject's region read against the norms of their age and sex (engine.norms): percentiles, the band's
reading, and why there is none when the region, the subject or the tables do not allow one.

Norm tables are shipped under <trained_dir>/norms/<name>/norms.json; a region is read against the table of
the controller that computed it (same controller_sha256) and only when it was searched with the norms'
settings, so that the percentiles compare like with like.
"""

from __future__ import annotations

import functools
from datetime import date
from pathlib import Path

from app.models.tables import Region, Subject
from app.services.ages import age_at
from engine.norms.table import NormTable, reading_of

READ_FIGURES = {
    "area": "area",
    "forward_reach": "forward reach at rest",
    "backward_reach": "backward reach at rest",
}
"""The region's normalised figures read against the norms, and their names in a reading."""


@functools.cache
def tables(trained_dir: Path) -> dict[str, NormTable]:
    """The shipped norm tables by their controller's sha256 (loaded once per directory)."""
    found = {}
    for path in sorted(trained_dir.glob("norms/*/norms.json")):
        table = NormTable.load(path)
        found[table.data["provenance"]["controller_sha256"]] = table
    return found


_TRAINED_DIRS: list[Path] = []


def use_trained_dir(trained_dir: Path) -> None:
    """Where the service's norm tables are (its settings' trained_dir); the app sets it when it starts."""
    _TRAINED_DIRS[:] = [Path(trained_dir).resolve()]


def reading_for(region: Region) -> dict:
    """norm_reading of a stored region at its visit, against the tables of the service's trained_dir."""
    if not _TRAINED_DIRS:
        return {"available": False, "note": "No norm tables are configured."}
    day = region.profile.visit_date if region.profile is not None else None
    return norm_reading(_TRAINED_DIRS[0], region, region.subject, day)


def same_search(figures: dict, table: NormTable) -> bool:
    """Whether a region's adaptive search is the table's (any ray offset)."""
    search = dict(figures.get("search") or {})
    wanted = dict(table.data["provenance"]["settings"]["adaptive"])
    search.pop("ray_offset", None)
    wanted.pop("ray_offset", None)
    return bool(search) and search == wanted


def metric_units(figures: dict) -> dict[str, float] | None:
    """One normalised unit of each read figure in the region's own body: area in m * m/s, reaches in m (from
    its figures' `normalised` entry); None for a region stored without them."""
    units = figures.get("normalised") or {}
    if "area_unit_m_m_s" not in units or "foot_length_m" not in units:
        return None
    foot = units["foot_length_m"]
    return {"area": units["area_unit_m_m_s"], "forward_reach": foot, "backward_reach": foot}


def norm_reading(trained_dir: Path, region: Region, subject: Subject | None, day: date | None) -> dict:
    """{"available": bool, "note": why not, or the band's reading: "band", "sex", "n", "figures": {key:
    {"value", "percentile", "level", "reading", "band_percentiles"}}, "limiting", "level", "reading",
    "radial": the band's radial percentiles, "band_years": [first, last], "metric_units": metric_units}."""
    table = tables(trained_dir).get(region.provenance.get("controller_sha256", ""))
    if table is None:
        return {"available": False, "note": f"No norms are shipped for the controller {region.controller.name}."}
    region_version = region.provenance.get("human_model_version", 1)
    table_version = table.data["provenance"].get("human_model_version", 1)
    if region_version != table_version:
        return {
            "available": False,
            "note": f"The norms were computed on version {table_version} of the human model and this region on "
            f"version {region_version}: percentiles need both on the same (rebuild the norms, or run the region "
            "again).",
        }
    if region.strategy != "adaptive" or not same_search(region.figures, table):
        s = table.data["provenance"]["settings"]["adaptive"]
        return {
            "available": False,
            "note": "Percentiles need an adaptive region searched with the norms' settings "
            f"({s['rays']} rays, {s['rounds']} rounds, up to {s['extra_rays']} extra).",
        }
    age = age_at(subject, day) if subject is not None and day is not None else None
    sex = subject.sex if subject is not None else None
    if age is None or sex not in ("female", "male"):
        return {"available": False, "note": "Percentiles need the subject's age (or date of birth) and sex."}
    normalised = region.figures["normalised"]["adaptive"]
    try:
        read = table.read(age, sex, {key: normalised[key] for key in READ_FIGURES})
    except ValueError as e:
        return {"available": False, "note": f"No norms for this subject: {e}."}
    limiting = min(read["figures"], key=lambda k: read["figures"][k]["percentile"])
    level, reading = reading_of(read["figures"][limiting]["percentile"])
    band = table.band(age, sex)
    n = read["n"]
    return {
        "available": True,
        **read,
        "age": age,
        "limiting": limiting,
        "level": level,
        "reading": reading,
        "radial": band["radial"],
        "band_years": band["band_years"],
        "metric_units": metric_units(region.figures),
        "note": (
            f"Against {n} virtual {sex}s aged {band['band']} under the same controller (docs/norms.md); "
            f"the reading follows the lowest percentile, the {READ_FIGURES[limiting]}."
        ),
    }
