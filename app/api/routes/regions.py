"""/api/v1/regions: read, list, compare, the healthy reference, trials CSV."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query
from fastapi.responses import PlainTextResponse
from sqlalchemy import func, or_, select
from sqlalchemy.orm import Session

from app import regions as views
from app.api.deps import ClinicDep, DbDep, PageDep, not_found
from app.models import Controller, Region
from app.schemas import Page, RegionComparison, RegionPublic, RegionSummary

router = APIRouter(prefix="/regions", tags=["regions"])


def visible_region(session: Session, clinic_id: int, region_id: int) -> Region:
    """The clinic's own region, or a healthy reference; anything else is 404."""
    region = session.scalar(
        select(Region).where(Region.id == region_id, or_(Region.clinic_id == clinic_id, Region.is_reference.is_(True)))
    )
    if region is None:
        raise not_found("region", region_id)
    return region


def reference_region(session: Session, controller: str) -> Region | None:
    return session.scalar(
        select(Region)
        .join(Controller, Region.controller_id == Controller.id)
        .where(Region.is_reference.is_(True), Controller.name == controller)
        .order_by(Region.id.desc())
        .limit(1)
    )


@router.get("", response_model=Page[RegionSummary])
def list_regions(
    clinic: ClinicDep,
    db: DbDep,
    page: PageDep,
    subject_id: Annotated[int | None, Query(ge=1)] = None,
) -> Page[RegionSummary]:
    where = [Region.clinic_id == clinic.id]
    if subject_id is not None:
        where.append(Region.subject_id == subject_id)
    with db.read() as session:
        total = session.scalar(select(func.count()).select_from(Region).where(*where)) or 0
        rows = session.scalars(
            select(Region).where(*where).order_by(Region.id.desc()).limit(page.limit).offset(page.offset)
        ).all()
        return Page(items=[views.summary(r) for r in rows], total=total, limit=page.limit, offset=page.offset)


@router.get("/compare", response_model=RegionComparison)
def compare_regions(
    clinic: ClinicDep, db: DbDep, a: Annotated[int, Query(ge=1)], b: Annotated[int, Query(ge=1)]
) -> RegionComparison:
    """Areas, overlap (IoU) and the area where each region exceeds the other, for PBR and BR."""
    with db.read() as session:
        return views.compare(visible_region(session, clinic.id, a), visible_region(session, clinic.id, b))


@router.get("/reference", response_model=RegionPublic)
def read_reference(
    clinic: ClinicDep, db: DbDep, controller: Annotated[str, Query(max_length=100)] = "method1"
) -> RegionPublic:
    """The healthy reference region of a controller."""
    with db.read() as session:
        region = reference_region(session, controller)
        if region is None:
            raise not_found("reference region for controller", controller)
        return views.public(region)


@router.get("/{region_id}", response_model=RegionPublic)
def read_region(region_id: int, clinic: ClinicDep, db: DbDep) -> RegionPublic:
    with db.read() as session:
        return views.public(visible_region(session, clinic.id, region_id))


@router.get("/{region_id}/trials.csv", response_class=PlainTextResponse)
def read_region_trials(region_id: int, clinic: ClinicDep, db: DbDep) -> PlainTextResponse:
    with db.read() as session:
        region = visible_region(session, clinic.id, region_id)
        return PlainTextResponse(region.trials_csv or "", media_type="text/csv")
