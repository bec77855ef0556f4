"""/api/v1/jobs: submit (idempotent), read, list, cancel."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Body, Header, Query, Response, status
from sqlalchemy import func, select

from app.api.deps import ClinicDep, DbDep, PageDep, SettingsDep, not_found
from app.api.errors import validation_error
from app.jobs import queue
from app.jobs.submission import MissingSubjectError, job_params
from app.models import JOB_STATUSES, Job
from app.schemas import JobCreate, JobPublic, Page

router = APIRouter(prefix="/jobs", tags=["jobs"])


def job_public(job: Job) -> JobPublic:
    links = {"self": f"/api/v1/jobs/{job.id}", "cancel": f"/api/v1/jobs/{job.id}/cancel"}
    if job.result and "region_id" in job.result:
        links["region"] = f"/api/v1/regions/{job.result['region_id']}"
    params = {k: v for k, v in job.params.items() if k not in ("controller_path", "out_dir")}
    return JobPublic(
        id=job.id,
        kind=job.kind,
        status=job.status,
        progress=job.progress,
        message=job.message,
        eta_s=job.eta_s,
        attempts=job.attempts,
        subject_id=job.subject_id,
        params=params,
        result=job.result,
        error=job.error,
        cancel_requested=job.cancel_requested,
        idempotency_key=job.idempotency_key,
        created_at=job.created_at,
        started_at=job.started_at,
        finished_at=job.finished_at,
        links=links,
    )


@router.post("", status_code=status.HTTP_202_ACCEPTED, response_model=JobPublic)
def submit_job(
    body: Annotated[JobCreate, Body()],
    clinic: ClinicDep,
    db: DbDep,
    settings: SettingsDep,
    response: Response,
    idempotency_key: Annotated[str | None, Header(max_length=200)] = None,
) -> JobPublic:
    """202 with a new job; 200 with the earlier job when the Idempotency-Key (header or field) was used before."""
    if idempotency_key and body.idempotency_key and idempotency_key != body.idempotency_key:
        raise validation_error("idempotency_key", "idempotency_key: differs from the Idempotency-Key header")
    key = idempotency_key or body.idempotency_key
    with db.write() as session:
        if key is not None:
            existing = session.scalar(select(Job).where(Job.clinic_id == clinic.id, Job.idempotency_key == key))
            if existing is not None:
                response.status_code = status.HTTP_200_OK
                return job_public(existing)
        try:
            params, subject_id = job_params(session, settings, clinic.id, body)
        except MissingSubjectError as e:
            raise not_found("subject", e.args[0]) from None
        job, _ = queue.submit(session, clinic.id, body.kind, params, subject_id, key)
        return job_public(job)


@router.get("", response_model=Page[JobPublic])
def list_jobs(
    clinic: ClinicDep,
    db: DbDep,
    page: PageDep,
    status_filter: Annotated[str | None, Query(alias="status", pattern="^(" + "|".join(JOB_STATUSES) + ")$")] = None,
) -> Page[JobPublic]:
    where = [Job.clinic_id == clinic.id]
    if status_filter:
        where.append(Job.status == status_filter)
    with db.read() as session:
        total = session.scalar(select(func.count()).select_from(Job).where(*where)) or 0
        rows = session.scalars(
            select(Job).where(*where).order_by(Job.id.desc()).limit(page.limit).offset(page.offset)
        ).all()
        return Page(items=[job_public(j) for j in rows], total=total, limit=page.limit, offset=page.offset)


def _own_job(session, clinic_id: int, job_id: int) -> Job:
    job = session.scalar(select(Job).where(Job.id == job_id, Job.clinic_id == clinic_id))
    if job is None:
        raise not_found("job", job_id)
    return job


@router.get("/{job_id}", response_model=JobPublic)
def read_job(job_id: int, clinic: ClinicDep, db: DbDep) -> JobPublic:
    with db.read() as session:
        return job_public(_own_job(session, clinic.id, job_id))


@router.post("/{job_id}/cancel", response_model=JobPublic)
def cancel_job(job_id: int, clinic: ClinicDep, db: DbDep) -> JobPublic:
    """Queued: cancelled now. Running: the worker asks the task to stop, then terminates it after a grace period."""
    with db.write() as session:
        job = _own_job(session, clinic.id, job_id)
        queue.request_cancel(session, job)
        session.flush()
        return job_public(job)
