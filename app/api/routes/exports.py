"""GET /api/v1/regions.geojson: a clinic's regions (and the references) as one GeoJSON FeatureCollection."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Query
from fastapi.responses import JSONResponse
from pydantic import Field
from sqlalchemy import or_, select

from app.api.deps import ClinicDep, DbDep, PageDep
from app.formats.regions_geojson import MEDIA_TYPE, POLYGONS, feature_collection
from app.models.schemas import ID_MAX
from app.models.tables import Region
from app.services import regions as views

router = APIRouter(tags=["exports"])


@router.get("/regions.geojson", responses={200: {"content": {MEDIA_TYPE: {}}}})
def regions_geojson(
    clinic: ClinicDep,
    db: DbDep,
    page: PageDep,
    region_id: Annotated[
        list[Annotated[int, Field(ge=1, le=ID_MAX)]] | None,
        Query(max_length=500, description="these regions only (repeat the parameter)"),
    ] = None,
    subject_id: Annotated[int | None, Query(ge=1, le=ID_MAX, description="this subject's regions only")] = None,
    polygon: Annotated[Literal["all", *POLYGONS], Query(description="which polygon of each region")] = "all",
    reference: Annotated[bool, Query(description="add the healthy reference regions")] = False,
) -> JSONResponse:
    """One Feature per region and polygon (pbr, br, coverage, adaptive): geometry in the (COM x m, COM v m/s)
    plane, properties region_id, polygon, area (m * m/s), subject_id, profile_version, controller, strategy,
    is_reference, created_at and the region's figures. Newest first; limit and offset page the regions."""
    polygons = POLYGONS if polygon == "all" else (polygon,)
    with db.read() as session:
        if region_id:
            regions = [views.visible_region(session, clinic.id, i) for i in region_id]
        else:
            mine = Region.clinic_id == clinic.id
            if subject_id is not None:
                mine = mine & (Region.subject_id == subject_id)
            where = or_(mine, Region.is_reference.is_(True)) if reference else mine
            query = select(Region).where(where).order_by(Region.id.desc()).limit(page.limit).offset(page.offset)
            regions = list(session.scalars(query))
        body = feature_collection(regions, polygons)
    return JSONResponse(body, media_type=MEDIA_TYPE)
