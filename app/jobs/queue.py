"""The jobs table as a queue: submit, claim (atomic, fair across clinics), heartbeat, finish, retry, reap,
cancel; and the workers table that says which workers are alive.

Claims and every worker write run in BEGIN IMMEDIATE (`Database.write`), so two workers never take one
job; no write transaction is held while a job runs. A worker's writes are conditional on it still
holding the lease, so a worker that lost its lease (and was reaped) cannot overwrite the new run.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from datetime import datetime, timedelta

from sqlalchemy import and_, delete, func, literal, literal_column, select, update
from sqlalchemy.orm import Session

from app.core.db import Database
from app.jobs.schemas import JobParams
from app.models.service import WorkerRecord
from app.models.tables import ACTIVE_JOB_STATUSES, Job, utcnow


def submit(
    session: Session,
    clinic_id: int | None,
    params: JobParams,
    idempotency_key: str | None = None,
    priority: int = 0,
) -> tuple[Job, bool]:
    """Queue a job; with a key the clinic already used, return that job instead. (job, created)."""
    if idempotency_key is not None:
        existing = session.scalar(select(Job).where(Job.clinic_id == clinic_id, Job.idempotency_key == idempotency_key))
        if existing is not None:
            return existing, False
    job = Job(
        clinic_id=clinic_id,
        subject_id=params.subject_id,
        kind=params.kind,
        params=params.model_dump(mode="json"),
        idempotency_key=idempotency_key,
        priority=priority,
        message="queued",
    )
    session.add(job)
    session.flush()
    return job, True


def active_jobs(session: Session, clinic_id: int) -> int:
    """The clinic's queued and running jobs."""
    query = select(func.count()).where(Job.clinic_id == clinic_id, Job.status.in_(ACTIVE_JOB_STATUSES))
    return session.scalar(query) or 0


def next_job_id():
    """The next job to run: highest priority first; then the clinic (the service's own jobs count as one)
    with the fewest running jobs, then the one served least recently; then that clinic's oldest job. One
    clinic's backlog never holds back another's job for more than one turn of a worker."""
    owner = func.coalesce(Job.clinic_id, literal_column("0"))  # inline: PostgreSQL's GROUP BY must match it
    running = (
        select(owner.label("owner"), func.count().label("n")).where(Job.status == "running").group_by(owner).subquery()
    )
    served = (
        select(owner.label("owner"), func.max(Job.started_at).label("at"))
        .where(Job.started_at.is_not(None))
        .group_by(owner)
        .subquery()
    )
    return (
        select(Job.id)
        .outerjoin(running, running.c.owner == owner)
        .outerjoin(served, served.c.owner == owner)
        .where(Job.status == "queued", Job.cancel_requested.is_(False))
        .order_by(
            Job.priority.desc(),
            func.coalesce(running.c.n, 0),
            served.c.at.asc().nulls_first(),
            Job.created_at,
            Job.id,
        )
        .limit(1)
    )


def claim(db: Database, worker_id: str, lease_seconds: float) -> Job | None:
    """Take the next job (next_job_id) with a conditional UPDATE ... RETURNING in one write transaction."""
    now = utcnow()
    with db.write() as session:
        job_id = session.scalar(next_job_id())
        if job_id is None:
            return None
        statement = (
            update(Job)
            .where(Job.id == job_id, Job.status == "queued")
            .values(
                status="running",
                leased_by=worker_id,
                lease_until=now + timedelta(seconds=lease_seconds),
                heartbeat_at=now,
                attempts=Job.attempts + 1,
                started_at=now,
                message=f"started by {worker_id}",
                progress=0.0,
                eta_s=None,
                updated_at=now,
            )
            .returning(Job.id)
            .execution_options(synchronize_session=False)
        )
        claimed = session.execute(statement).scalar()
        if claimed is None:
            return None
        _seen(session, worker_id, claimed, now)
        return session.get(Job, claimed)


@dataclass(frozen=True)
class Beat:
    holds_lease: bool
    cancel_requested: bool


def heartbeat(
    db: Database,
    job_id: int,
    worker_id: str,
    lease_seconds: float,
    progress: float,
    message: str | None,
    eta_s: float | None,
) -> Beat:
    """Write progress and renew the lease; tells the worker whether it still holds the job, and any cancel."""
    now = utcnow()
    with db.write() as session:
        updated = session.execute(
            update(Job)
            .where(Job.id == job_id, Job.leased_by == worker_id, Job.status == "running")
            .values(
                progress=progress,
                message=message,
                eta_s=eta_s,
                heartbeat_at=now,
                lease_until=now + timedelta(seconds=lease_seconds),
                updated_at=now,
            )
            .returning(Job.cancel_requested)
            .execution_options(synchronize_session=False)
        ).first()
        _seen(session, worker_id, job_id, now)
    return Beat(holds_lease=updated is not None, cancel_requested=bool(updated and updated[0]))


def finish(
    session: Session,
    job_id: int,
    worker_id: str,
    status: str,
    result: dict | None = None,
    error: str | None = None,
    message: str | None = None,
) -> bool:
    """Record the outcome, if this worker still holds the job; in the caller's (write) transaction."""
    now = utcnow()
    values = {
        "status": status,
        "result": result,
        "error": error,
        "message": message or status,
        "finished_at": now,
        "updated_at": now,
        "lease_until": None,
        "eta_s": None,
    }
    if status == "succeeded":
        values["progress"] = 1.0
    updated = session.execute(
        update(Job)
        .where(Job.id == job_id, Job.leased_by == worker_id, Job.status == "running")
        .values(**values)
        .execution_options(synchronize_session=False)
    )
    _seen(session, worker_id, None, now)
    return updated.rowcount == 1


def _set_where(session: Session, condition, **values) -> int:
    """UPDATE jobs SET values WHERE condition; the number of rows changed."""
    statement = update(Job).where(condition).values(**values).execution_options(synchronize_session=False)
    return session.execute(statement).rowcount


def _cancel_where(session: Session, condition, now, message: str) -> int:
    """Jobs matching condition whose cancel was requested end as cancelled."""
    asked = and_(condition, Job.cancel_requested.is_(True))
    return _set_where(
        session, asked, status="cancelled", message=message, finished_at=now, updated_at=now, lease_until=None
    )


def _requeue_values(now, message: str) -> dict:
    return {"status": "queued", "leased_by": None, "lease_until": None, "message": message, "updated_at": now}


def _recover(session: Session, lost, now, max_attempts: int, why: str) -> dict[str, int]:
    """Running jobs matching `lost`, whose run ended without an outcome: cancelled if asked, failed after
    max_attempts runs, re-queued otherwise (the run counts as an attempt)."""
    cancelled = _cancel_where(session, lost, now, f"cancelled ({why})")
    failed = _set_where(
        session,
        and_(lost, Job.attempts >= max_attempts),
        status="failed",
        error=f"{why} on each of {max_attempts} attempts",
        message=f"failed: {why}",
        finished_at=now,
        updated_at=now,
        lease_until=None,
    )
    requeued = _set_where(session, lost, **_requeue_values(now, f"re-queued: {why}"), eta_s=None)
    return {"cancelled": cancelled, "failed": failed, "requeued": requeued}


def release(db: Database, job_id: int, worker_id: str) -> bool:
    """Put a job this worker holds back in the queue at once (the worker is shutting down), without counting
    the interrupted run as an attempt; a cancel requested meanwhile makes it cancelled instead."""
    now = utcnow()
    held = and_(Job.id == job_id, Job.leased_by == worker_id, Job.status == "running")
    with db.write() as session:
        cancelled = _cancel_where(session, held, now, "cancelled (worker stopped)")
        requeued = _set_where(
            session,
            held,
            **_requeue_values(now, "re-queued: its worker stopped"),
            attempts=Job.attempts - 1,
            eta_s=None,
        )
    return cancelled + requeued == 1


def retry_or_fail(db: Database, job_id: int, worker_id: str, max_attempts: int, why: str) -> dict[str, int]:
    """The job process died without an outcome (killed, out of memory): run the job again, up to max_attempts."""
    held = and_(Job.id == job_id, Job.leased_by == worker_id, Job.status == "running")
    with db.write() as session:
        outcome = _recover(session, held, utcnow(), max_attempts, why)
        _seen(session, worker_id, None, utcnow())
    return outcome


def worker_lost(db: Database, worker_id: str, max_attempts: int, why: str = "its worker died") -> dict[str, int]:
    """A worker process is known dead (its supervisor saw it exit): its job is re-queued at once, without
    waiting for the lease to expire, and its row goes."""
    held = and_(Job.leased_by == worker_id, Job.status == "running")
    with db.write() as session:
        outcome = _recover(session, held, utcnow(), max_attempts, why)
        session.execute(delete(WorkerRecord).where(WorkerRecord.id == worker_id))
    return outcome


def reap(db: Database, max_attempts: int, exempt: Iterable[str] = ()) -> dict[str, int]:
    """Jobs whose lease expired (their worker died or hangs): cancel if asked, re-queue, or fail after
    max_attempts. `exempt`: workers known to be alive (a supervisor's own), whose leases may have lapsed only
    because the database was locked; they renew them at their next heartbeat."""
    now = utcnow()
    expired = and_(Job.status == "running", Job.lease_until < now)
    exempt = tuple(exempt)
    if exempt:
        expired = and_(expired, Job.leased_by.not_in(exempt))
    with db.write() as session:
        return _recover(session, expired, now, max_attempts, "worker lost (lease expired)")


def request_cancel(session: Session, job: Job, why: str = "") -> None:
    """Queued: cancelled at once. Running: flagged; the worker stops it. Finished: unchanged."""
    if job.status == "queued":
        job.status = "cancelled"
        job.cancel_requested = True
        job.message = f"cancelled before it started{why}"
        job.finished_at = utcnow()
    elif job.status == "running":
        job.cancel_requested = True
        job.message = f"cancel requested{why}"


def cancel_subject_jobs(session: Session, subject_id: int) -> int:
    """Every unfinished job of a subject that is being deleted: the number cancelled or asked to stop."""
    jobs = session.scalars(select(Job).where(Job.subject_id == subject_id, Job.status.in_(ACTIVE_JOB_STATUSES)))
    count = 0
    for job in jobs:
        request_cancel(session, job, ": its subject was deleted")
        count += 1
    session.flush()
    return count


# ---- live workers ----------------------------------------------------------------------------------------


def register_worker(db: Database, worker_id: str, host: str, pid: int) -> None:
    now = utcnow()
    with db.write() as session:
        session.merge(WorkerRecord(id=worker_id, host=host, pid=pid, job_id=None, started_at=now, seen_at=now))


def worker_seen(db: Database, worker_id: str) -> None:
    """An idle worker's sign of life."""
    with db.write() as session:
        _seen(session, worker_id, None, utcnow())


def unregister_worker(db: Database, worker_id: str) -> None:
    with db.write() as session:
        session.execute(delete(WorkerRecord).where(WorkerRecord.id == worker_id))


def _seen(session: Session, worker_id: str, job_id: int | None, now: datetime) -> None:
    session.execute(
        update(WorkerRecord)
        .where(WorkerRecord.id == worker_id)
        .values(seen_at=now, job_id=job_id)
        .execution_options(synchronize_session=False)
    )


def forget_silent_workers(db: Database, older_than_s: float) -> int:
    """Rows of workers silent this long (gone without unregistering: killed with their machine)."""
    cutoff = utcnow() - timedelta(seconds=older_than_s)
    with db.write() as session:
        return session.execute(delete(WorkerRecord).where(WorkerRecord.seen_at < cutoff)).rowcount


def live_workers(session: Session, within_s: float) -> list[WorkerRecord]:
    cutoff = utcnow() - timedelta(seconds=within_s)
    return list(session.scalars(select(WorkerRecord).where(WorkerRecord.seen_at >= cutoff)))


def oldest_queued_age_s(session: Session) -> float | None:
    oldest = session.scalar(select(func.min(Job.created_at)).where(Job.status == "queued"))
    return None if oldest is None else round((utcnow() - oldest).total_seconds(), 1)


def expired_leases(session: Session) -> int:
    query = select(func.count()).where(Job.status == "running", Job.lease_until < literal(utcnow()))
    return session.scalar(query) or 0
