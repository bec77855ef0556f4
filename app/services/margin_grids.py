"""A region's margin grid (engine.region.margins.RegionMargin) as stored with the region: built once, by the
job that computed the region (or when a reference is imported), so that no margin request waits for it.

The grid is stored as it is built (float64, C order): a healthy 10,000-trial region's is 989 x 914 nodes, 7.2
MB, so that margins from a stored grid are the margins built on demand, bit for bit (float32 would halve that
and move margins by about 1e-9 m)."""

from __future__ import annotations

import numpy as np
import shapely
from sqlalchemy.orm import Session

from app.models.service import MarginGrid
from engine.region.geometry import from_geojson, scale_velocity
from engine.region.margins import RegionMargin

GRID_DTYPE = np.float64


def build(br_geojson: dict, omega: float) -> RegionMargin:
    return RegionMargin.build(from_geojson(br_geojson), omega)


def encode(margin: RegionMargin) -> dict:
    """The numbers and bytes of a built margin, as a job hands them to its worker."""
    grid = np.ascontiguousarray(margin.grid, dtype=GRID_DTYPE)
    return {
        "omega": float(margin.omega),
        "origin_x": float(margin.origin[0]),
        "origin_y": float(margin.origin[1]),
        "cell": float(margin.cell),
        "nx": int(grid.shape[0]),
        "ny": int(grid.shape[1]),
        "grid": grid.tobytes(),
    }


def store(session: Session, region_id: int, encoded: dict) -> None:
    session.add(MarginGrid(region_id=region_id, **encoded))
    session.flush()


def load(session: Session, region_id: int, br_geojson: dict) -> RegionMargin | None:
    """The stored margin of a region, or None when it has none (stored before grids were)."""
    row = session.get(MarginGrid, region_id)
    if row is None:
        return None
    normalised = scale_velocity(from_geojson(br_geojson), row.omega)
    shapely.prepare(normalised)
    grid = np.frombuffer(row.grid, dtype=GRID_DTYPE).reshape(row.nx, row.ny)
    return RegionMargin(normalised, row.omega, np.array([row.origin_x, row.origin_y]), row.cell, grid)
