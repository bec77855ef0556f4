"""Jobs as a clinic sees them: its own, newest first."""

from __future__ import annotations

from collections.abc import Iterable

from sqlalchemy import Select, select
from sqlalchemy.orm import Session

from app.core.errors import NotFoundError
from app.models.tables import Job


def clinic_jobs(clinic_id: int, statuses: Iterable[str] | None = None, subject_id: int | None = None) -> Select:
    query = select(Job).where(Job.clinic_id == clinic_id).order_by(Job.id.desc())
    if statuses is not None:
        query = query.where(Job.status.in_(tuple(statuses)))
    if subject_id is not None:
        query = query.where(Job.subject_id == subject_id)
    return query


def own_job(session: Session, clinic_id: int, job_id: int) -> Job:
    job = session.scalar(clinic_jobs(clinic_id).where(Job.id == job_id))
    if job is None:
        raise NotFoundError("job", job_id)
    return job
