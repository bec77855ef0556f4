"""A worker process: claim a job, run it through an executor, report, record the outcome; stand by while the
database fails (locked, gone) instead of dying. A job that reports no progress for job_stall_seconds (a hung or
stopped job process) is killed and re-queued, the run counting as an attempt.

`balance worker` runs one in the foreground (it also reaps lost jobs); `balance serve` supervises N of them
(app/jobs/supervisor.py), which reaps for them.
"""

from __future__ import annotations

import logging
import os
import signal
import socket
import time
import uuid

from sqlalchemy.exc import DisconnectionError, InterfaceError, OperationalError, SQLAlchemyError
from sqlalchemy.exc import TimeoutError as PoolTimeout

from app.core.config import Settings
from app.core.db import Database
from app.jobs import queue
from app.jobs.executor import Executor, JobHandle, LocalExecutor, Outcome, client_error
from app.jobs.results import JobOutcomeError, store_outcome
from app.models.tables import Job

log = logging.getLogger("balance.worker")
POLL_CHILD_S = 0.2


def worker_id() -> str:
    return f"{socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:8]}"


def transient(error: BaseException) -> bool:
    """A database error worth waiting out (locked, unreachable), not a wrong statement or a broken row."""
    return isinstance(error, OperationalError | InterfaceError | DisconnectionError | PoolTimeout)


class Backoff:
    """Pauses between retries while the database fails: doubling from `first` up to `longest` seconds."""

    def __init__(self, first: float, longest: float):
        self.first, self.longest = first, longest
        self.failures = 0

    def next(self) -> float:
        self.failures += 1
        return min(self.longest, self.first * 2 ** (self.failures - 1))

    def reset(self) -> None:
        self.failures = 0


class LeaseLost(Exception):  # noqa: N818
    """The job was reaped and re-queued (or finished by another worker) while this one ran it."""


class ProgressTracker:
    """Latest fraction and message; ETA from the rate so far; when the job last reported."""

    def __init__(self) -> None:
        self.started = self.reported = time.monotonic()
        self.fraction, self.message = 0.0, "starting"

    def update(self, fraction: float, message: str) -> None:
        self.fraction, self.message = max(self.fraction, min(1.0, fraction)), message
        self.reported = time.monotonic()

    def silent_s(self) -> float:
        """Seconds since the job's last report (or its start)."""
        return time.monotonic() - self.reported

    def eta_s(self) -> float | None:
        if self.fraction <= 0.01:
            return None
        elapsed = time.monotonic() - self.started
        return round(elapsed * (1 - self.fraction) / self.fraction, 1)


class Worker:
    def __init__(
        self,
        settings: Settings,
        executor: Executor | None = None,
        identity: str | None = None,
        reaps: bool = True,
    ):
        self.settings = settings
        self.db = Database(settings.resolved_database_url())
        self.executor = executor or LocalExecutor(settings.job_niceness, settings.ray_cluster())
        self.id = identity or worker_id()
        self.reaps = reaps
        self.stopping = False
        self.backoff = Backoff(settings.poll_seconds, settings.db_retry_max_seconds)
        self._last_seen = 0.0

    def sleep(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while not self.stopping and time.monotonic() < end:
            time.sleep(min(0.1, max(0.0, end - time.monotonic())))

    def retrying(self, what: str, action):
        """action() until it succeeds or the worker stops (then None), pausing (Backoff) after each transient
        database error."""
        backoff = Backoff(self.settings.poll_seconds, self.settings.db_retry_max_seconds)
        while True:
            try:
                return action()
            except Exception as e:
                if not transient(e):
                    raise
                delay = backoff.next()
                log.warning("%s: database error (%s); retrying in %.1f s", what, type(e).__name__, delay)
                if self.stopping:
                    return None
                self.sleep(delay)

    def run_forever(self, max_jobs: int | None = None) -> None:
        log.info("worker %s polling %s", self.id, self.db.url)
        self.retrying("registering", lambda: queue.register_worker(self.db, self.id, socket.gethostname(), os.getpid()))
        done = 0
        while not self.stopping and (max_jobs is None or done < max_jobs):
            try:
                ran = self.run_once()
                self.backoff.reset()
            except Exception as e:
                delay = self.backoff.next()
                what = "database error" if isinstance(e, SQLAlchemyError) else "unexpected error"
                if transient(e):
                    log.warning("worker %s: %s (%s); next try in %.1f s", self.id, what, type(e).__name__, delay)
                else:
                    log.exception("worker %s: %s (%s); next try in %.1f s", self.id, what, type(e).__name__, delay)
                self.sleep(delay)
                continue
            if ran:
                done += 1
            else:
                self.sleep(self.settings.poll_seconds)
        try:
            queue.unregister_worker(self.db, self.id)
        except SQLAlchemyError:
            log.warning("worker %s: could not unregister (database error)", self.id)

    def run_once(self) -> bool:
        if self.reaps:
            queue.reap(self.db, self.settings.max_attempts)
        job = queue.claim(self.db, self.id, self.settings.lease_seconds)
        if job is None:
            now = time.monotonic()
            if now - self._last_seen >= self.settings.heartbeat_seconds:
                queue.worker_seen(self.db, self.id)
                self._last_seen = now
            return False
        log.info("job %s (%s) attempt %s", job.id, job.kind, job.attempts)
        self.run_job(job)
        return True

    def run_job(self, job: Job) -> None:
        """Run the job to its outcome. A database error goes up to `run_forever`, which waits it out (the job
        is reaped and run again once its lease lapses); any other error of this process fails the job, which
        another run would only repeat."""
        handle: JobHandle | None = None
        try:
            handle = self.executor.start(job.kind, job.params)
            self.follow(job, handle)
        except Exception as e:
            if handle is not None:
                handle.terminate()  # this worker no longer follows the job: nothing may go on running it
            if isinstance(e, SQLAlchemyError):
                raise
            log.exception("job %s: unexpected error in the worker (%s); the job fails", job.id, type(e).__name__)
            self.record(job, "failed", None, client_error(e))

    def follow(self, job: Job, handle: JobHandle) -> None:
        """Poll the running job, renew its lease, pass on a cancel, and record its outcome."""
        s = self.settings
        tracker = ProgressTracker()
        next_beat = 0.0
        cancel_deadline: float | None = None
        beat_backoff = Backoff(s.heartbeat_seconds, s.db_retry_max_seconds)
        while True:
            for event in handle.poll():
                tracker.update(event.fraction, event.message)
            outcome = handle.outcome()
            if outcome is not None:
                self.conclude(job, outcome)
                return
            if s.job_stall_seconds and tracker.silent_s() >= s.job_stall_seconds:
                self.stalled(job, handle, tracker.silent_s())
                return
            now = time.monotonic()
            if now >= next_beat:
                try:
                    beat = queue.heartbeat(
                        self.db, job.id, self.id, s.lease_seconds, tracker.fraction, tracker.message, tracker.eta_s()
                    )
                except Exception as e:
                    if not transient(e):
                        raise
                    # The job goes on; the lease is renewed at the first heartbeat the database takes.
                    next_beat = now + beat_backoff.next()
                    log.warning("job %s: heartbeat failed (%s); the job goes on", job.id, type(e).__name__)
                else:
                    beat_backoff.reset()
                    next_beat = now + s.heartbeat_seconds
                    if not beat.holds_lease:
                        log.warning("job %s: lease lost; stopping it here", job.id)
                        handle.terminate()
                        return
                    if beat.cancel_requested and cancel_deadline is None:
                        handle.request_cancel()
                        cancel_deadline = now + s.cancel_grace_seconds
            if cancel_deadline is not None and now >= cancel_deadline:
                handle.terminate()
                self.record(job, "cancelled", None, "cancelled: terminated after the grace period")
                return
            if self.stopping:
                handle.terminate()
                if self.retrying("releasing", lambda: queue.release(self.db, job.id, self.id)):
                    log.info("job %s re-queued: this worker is stopping", job.id)
                return
            time.sleep(POLL_CHILD_S)

    def stalled(self, job: Job, handle: JobHandle, silent_s: float) -> None:
        """The watchdog: the job process reported nothing for job_stall_seconds (hung, stopped, deadlocked):
        killed outright (SIGTERM would wait on a stopped process) and run again, or failed after max_attempts."""
        why = f"no progress for {silent_s:.0f} s (watchdog, job_stall_seconds={self.settings.job_stall_seconds:g})"
        log.warning("job %s: %s; killing its process", job.id, why)
        getattr(handle, "kill", handle.terminate)()
        result = self.retrying(
            "re-queueing", lambda: queue.retry_or_fail(self.db, job.id, self.id, self.settings.max_attempts, why)
        )
        log.info("job %s after the watchdog: %s", job.id, result)

    def conclude(self, job: Job, outcome: Outcome) -> None:
        if outcome.detail:
            log.error("job %s failed: %s", job.id, outcome.detail)
        if outcome.lost:
            why = outcome.error or "its job process died"
            log.warning("job %s: %s", job.id, why)
            result = self.retrying(
                "re-queueing", lambda: queue.retry_or_fail(self.db, job.id, self.id, self.settings.max_attempts, why)
            )
            log.info("job %s after a lost job process: %s", job.id, result)
            return
        self.record(job, outcome.status, outcome.result, outcome.error)

    def record(self, job: Job, status: str, produced: dict | None, error: str | None) -> None:
        """Store the outcome (and what the job produced) once; transient database errors are waited out."""

        def store() -> str:
            with self.db.write() as session:
                current = session.get(Job, job.id)
                if status == "succeeded" and current is not None and current.cancel_requested:
                    # Cancelled (its subject deleted, say) after it had finished simulating: nothing is stored.
                    final, result, message = "cancelled", None, current.message or "cancelled"
                    if not queue.finish(session, job.id, self.id, final, None, "cancelled on request", message):
                        raise LeaseLost(job.id)
                    return final
                result = store_outcome(session, job, produced) if status == "succeeded" else None
                if not queue.finish(session, job.id, self.id, status, result, error):
                    raise LeaseLost(job.id)
                return status

        try:
            final = self.retrying("storing the outcome", store)
        except LeaseLost:
            log.warning("job %s: lease lost before the result was stored; discarded", job.id)
            return
        except Exception as e:
            failure = e.message if isinstance(e, JobOutcomeError) else f"storing the result failed: {client_error(e)}"
            log.exception("job %s: storing the result failed", job.id)
            self.retrying(
                "recording the failure",
                lambda: self._finish_failed(job, failure),
            )
            return
        log.info("job %s %s", job.id, final)

    def _finish_failed(self, job: Job, error: str) -> None:
        with self.db.write() as session:
            queue.finish(session, job.id, self.id, "failed", None, error)


def run_worker(
    settings: Settings, max_jobs: int | None = None, identity: str | None = None, reaps: bool = True
) -> None:
    """Entry point of a worker process (foreground or supervised)."""
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    cluster = settings.ray_cluster()
    if cluster is not None:
        cluster.reachable()  # a wrong BALANCE_RAY_ADDRESS stops the worker here, not each of its jobs
        log.info("jobs run their trials on the Ray cluster at %s", cluster.address)
    worker = Worker(settings, identity=identity, reaps=reaps)

    def stop(*_) -> None:
        worker.stopping = True

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    try:
        worker.run_forever(max_jobs)
    finally:
        worker.db.dispose()
