"""A region's margin grid (engine.region.margins.RegionMargin) as stored with the region: built once, by the
job that computed the region (or when a reference is imported), so that no margin request waits for it.

The grid is kept as float32 everywhere (stored, and built on demand for regions stored without one): 7 MB
rather than 14 for a healthy region's, and within 1e-7 relative of the float64 one; near the boundary, where a
margin's sign is decided, RegionMargin answers from the polygon itself, not the grid."""

from __future__ import annotations

import dataclasses

import numpy as np
import shapely
from sqlalchemy.orm import Session

from app.service_tables import MarginGrid
from engine.region.geometry import from_geojson, scale_velocity
from engine.region.margins import RegionMargin

GRID_DTYPE = np.float32


def compact(margin: RegionMargin) -> RegionMargin:
    """The margin with its grid as GRID_DTYPE."""
    if margin.grid.dtype == GRID_DTYPE:
        return margin
    return dataclasses.replace(margin, grid=np.ascontiguousarray(margin.grid, dtype=GRID_DTYPE))


def build(br_geojson: dict, omega: float) -> RegionMargin:
    return compact(RegionMargin.build(from_geojson(br_geojson), omega))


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
