"""Regions as one GeoJSON FeatureCollection: a Feature per region and polygon, the region's figures among its
properties. The plane is the COM state plane, not the Earth: x is COM position relative to the ankle (m), y
COM velocity (m/s); GIS tools that assume longitude and latitude show the shapes, but their distances and
areas are not these."""

from __future__ import annotations

from datetime import UTC

from app.models.tables import Region
from app.services import regions as views

POLYGONS = ("pbr", "br", "coverage", "adaptive")
MEDIA_TYPE = "application/geo+json"
COORDINATES = {"x": "COM position relative to the ankle (m)", "y": "COM velocity (m/s)"}


def feature(region: Region, name: str) -> dict:
    """One polygon of a region as a Feature; area in m * m/s."""
    properties = {
        "region_id": region.id,
        "polygon": name,
        "area": float(views.polygon(region, name).area),
        "subject_id": region.subject_id,
        "profile_version": region.profile.version if region.profile else None,
        "controller": region.controller.name,
        "strategy": region.strategy,
        "is_reference": region.is_reference,
        "created_at": region.created_at.replace(tzinfo=UTC).isoformat(),
    }
    figures = {k: v for k, v in region.figures.items() if k not in properties}
    return {
        "type": "Feature",
        "id": f"{region.id}-{name}",
        "geometry": region.polygons[name],
        "properties": {**properties, **figures},
    }


def feature_collection(regions: list[Region], polygons: tuple[str, ...] = POLYGONS) -> dict:
    """The named polygons (those a region has) of every region, in the given order."""
    features = [feature(r, name) for r in regions for name in polygons if name in r.polygons]
    return {"type": "FeatureCollection", "coordinates": COORDINATES, "features": features}
