"""/api/v1/regions: read, list, compare, the healthy reference, trials CSV."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query
from fastapi.responses import PlainTextResponse

from app.api.deps import ClinicDep, IdPath, IdQuery, PageDep, ReadSessionDep
from app.core.config import DEFAULT_CONTROLLER
from app.core.errors import NotFoundError
from app.core.pagination import paginate
from app.models.schemas import CONTROLLER_NAME_PATTERN, Page, RegionComparison, RegionPublic, RegionSummary
from app.services import regions as views

router = APIRouter(prefix="/regions", tags=["regions"])


@router.get("", response_model=Page[RegionSummary])
def list_regions(
    clinic: ClinicDep,
    session: ReadSessionDep,
    page: PageDep,
    subject_id: IdQuery | None = None,
) -> Page[RegionSummary]:
    return paginate(session, views.clinic_regions(clinic.id, subject_id), page, views.summary)


@router.get("/compare", response_model=RegionComparison)
def compare_regions(clinic: ClinicDep, session: ReadSessionDep, a: IdQuery, b: IdQuery) -> RegionComparison:
    """Areas, overlap (IoU) and the area where each region exceeds the other, for PBR and BR."""
    return views.compare(views.visible_region(session, clinic.id, a), views.visible_region(session, clinic.id, b))


@router.get("/reference", response_model=RegionPublic)
def read_reference(
    clinic: ClinicDep,
    session: ReadSessionDep,
    controller: Annotated[str, Query(pattern=CONTROLLER_NAME_PATTERN)] = DEFAULT_CONTROLLER,
) -> RegionPublic:
    """The healthy reference region of a controller (a shipped one, or the clinic's own)."""
    region = views.reference_region(session, controller, clinic.id)
    if region is None:
        raise NotFoundError("reference region for controller", controller)
    return views.public(region)


@router.get("/{region_id}", response_model=RegionPublic)
def read_region(region_id: IdPath, clinic: ClinicDep, session: ReadSessionDep) -> RegionPublic:
    return views.public(views.visible_region(session, clinic.id, region_id), session)


@router.get("/{region_id}/trials.csv", response_class=PlainTextResponse)
def read_region_trials(region_id: IdPath, clinic: ClinicDep, session: ReadSessionDep) -> PlainTextResponse:
    region = views.visible_region(session, clinic.id, region_id)
    return PlainTextResponse(region.trials_csv or "", media_type="text/csv")
