"""/api/v1/subjects: create, read, list, update, delete; profile versions."""

from __future__ import annotations

from fastapi import APIRouter, Response, status
from sqlalchemy import event

from app.api.deps import (
    ClinicDep,
    LookupsDep,
    PageDep,
    ReadSessionDep,
    SubjectDep,
    SubjectForUpdateDep,
    WriteSessionDep,
)
from app.core.pagination import paginate
from app.jobs import queue
from app.models.schemas import (
    Page,
    ProfileCreate,
    ProfilePublic,
    RegionSummary,
    StrictProfile,
    SubjectCreate,
    SubjectPublic,
    SubjectUpdate,
)
from app.services import regions as region_views
from app.services import subjects as service

router = APIRouter(prefix="/subjects", tags=["subjects"])


@router.post("", status_code=status.HTTP_201_CREATED, response_model=SubjectPublic)
def create_subject(body: SubjectCreate, clinic: ClinicDep, session: WriteSessionDep) -> SubjectPublic:
    subject = service.create_subject(session, clinic.id, body)
    return SubjectPublic.model_validate(subject)


@router.get("", response_model=Page[SubjectPublic])
def list_subjects(clinic: ClinicDep, session: ReadSessionDep, page: PageDep) -> Page[SubjectPublic]:
    return service.subjects_page(session, clinic.id, page)


@router.get("/{subject_id}", response_model=SubjectPublic)
def read_subject(subject: SubjectDep) -> SubjectPublic:
    return SubjectPublic.model_validate(subject)


@router.patch("/{subject_id}", response_model=SubjectPublic)
def update_subject(body: SubjectUpdate, subject: SubjectForUpdateDep, session: WriteSessionDep) -> SubjectPublic:
    """Any of label (not null), notes, date of birth or age, sex, height, mass (null clears them); fields left out
    stay."""
    service.update_subject(session, subject, body)
    return SubjectPublic.model_validate(subject)


@router.put("/{subject_id}/profile", response_model=SubjectPublic)
def update_profile(body: StrictProfile, subject: SubjectForUpdateDep, session: WriteSessionDep) -> SubjectPublic:
    """A new profile version; regions computed earlier keep the version they used."""
    service.add_profile_version(session, subject, body)
    return SubjectPublic.model_validate(subject)


@router.post("/{subject_id}/profiles", status_code=status.HTTP_201_CREATED, response_model=ProfilePublic)
def add_visit_profile(body: ProfileCreate, subject: SubjectForUpdateDep, session: WriteSessionDep) -> ProfilePublic:
    """A new profile version dated by its visit (visit_date, default today; visit_note)."""
    return ProfilePublic.model_validate(service.add_profile_version(session, subject, body.profile, body))


@router.get("/{subject_id}/profiles", response_model=list[ProfilePublic])
def list_profile_versions(subject: SubjectDep) -> list[ProfilePublic]:
    return [ProfilePublic.model_validate(p) for p in subject.profiles]


@router.delete("/{subject_id}", status_code=status.HTTP_204_NO_CONTENT)
def delete_subject(subject: SubjectForUpdateDep, session: WriteSessionDep, lookups: LookupsDep) -> Response:
    """Deletes the subject with its profile versions and regions; its queued jobs are cancelled and its running
    ones stopped (they stay listed, without the subject)."""
    queue.cancel_subject_jobs(session, subject.id)
    session.delete(subject)
    # Its regions may be cached: forget everything (deletions are rare) once the delete is committed, so that
    # no request in between caches them again.
    event.listen(session, "after_commit", lambda _: lookups.clear(), once=True)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.get("/{subject_id}/regions", response_model=Page[RegionSummary])
def list_subject_regions(subject: SubjectDep, session: ReadSessionDep, page: PageDep) -> Page[RegionSummary]:
    return paginate(session, region_views.clinic_regions(subject.clinic_id, subject.id), page, region_views.summary)
