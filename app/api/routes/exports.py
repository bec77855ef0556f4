"""Exports: GET /api/v1/regions.geojson, a clinic's regions (and the references) as one GeoJSON
FeatureCollection; GET /api/v1/subjects/{id}/visits/{n}/fhir, a visit as a FHIR R4 Bundle."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Query
from fastapi.responses import JSONResponse
from pydantic import Field
from sqlalchemy import or_, select

from app.api.deps import CallerDep, ClinicDep, DbDep, IdPath, PageDep, SettingsDep
from app.api.openapi import (
    FHIR_MEDIA_TYPE,
    KEYED,
    FhirJsonResponse,
    GeoJsonResponse,
    json_answer,
    not_found,
)
from app.formats.regions_geojson import MEDIA_TYPE, POLYGONS, feature_collection
from app.models.schemas import ID_MAX
from app.models.tables import Region
from app.services import regions as views
from app.services import report as report_data
from app.services.fhir_bundle import visit_bundle
from app.services.report_pdf import report_pdf
from app.services.subjects import own_subject

router = APIRouter(tags=["exports"], responses=KEYED)


@router.get(
    "/regions.geojson",
    response_class=GeoJsonResponse,
    responses={**json_answer(MEDIA_TYPE, "a GeoJSON FeatureCollection"), **not_found("region (of region_id)")},
)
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


@router.get(
    "/subjects/{subject_id}/visits/{version}/fhir",
    response_class=FhirJsonResponse,
    responses={**json_answer(FHIR_MEDIA_TYPE, "a FHIR R4 Bundle (type collection)"), **not_found("subject or visit")},
)
def visit_fhir(
    subject_id: IdPath, version: IdPath, clinic: ClinicDep, caller: CallerDep, db: DbDep, settings: SettingsDep
) -> JSONResponse:
    """The visit as a FHIR R4 Bundle (type collection): Patient (the clinic's label as identifier, birth date,
    gender), an Observation per figure (PBR area in m*m/s and % of the matched reference, zero-velocity reaches in
    cm, each recording's time inside, minimum margin and first exit, height and mass), a DiagnosticReport whose
    conclusion is the reading and whose presentedForm is the report's PDF, and a Provenance per change of the
    visit's record history. Withdrawn recordings are left out; a withdrawn visit's report is 'amended'.

    Where the region is read against the model-based norms of the subject's age and sex band, the PBR area and
    reach Observations carry that reading: the figure's percentile in the band as a component (code
    norm-percentile, in %), the band's 5th to 95th percentile as the referenceRange (in the figure's unit, with
    the band's ages and sex), and an interpretation ("L" below the 5th percentile, text otherwise); the
    conclusion then names the band and its reading as well."""
    filing = report_data.Filing.of(clinic.name, settings, caller.email)
    with db.read() as session:
        subject = own_subject(session, clinic.id, subject_id)
        report = report_data.visit_report(session, subject, version, filing)
    pdf = report_pdf(report, settings.report_font_dirs)
    return JSONResponse(visit_bundle(report, pdf, clinic.id), media_type=FHIR_MEDIA_TYPE)
