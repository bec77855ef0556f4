"""A worker whose own process fails while it runs a job, on a real queue in a real SQLite file: an error that
is not the database's fails the job with its short text, once; a database error is still waited out and the
job run again after its lease lapses.

The job's process is a real child (a sleeping Python); what fails is the worker's side of the handle, which
the real LocalExecutor cannot be made to break on cue (it would take running out of file descriptors)."""

from __future__ import annotations

import errno
import logging
import subprocess
import sys
import threading
import time
from collections.abc import Callable

import pytest
from service_fixtures import migrated_database, settings_for
from sqlalchemy import create_engine
from sqlalchemy.exc import OperationalError

from app.core.db import Database
from app.jobs import queue
from app.jobs.executor import ERROR_CHARS, ProgressEvent
from app.jobs.schemas import RegionSettings
from app.jobs.submission import region_job_params
from app.jobs.worker import Worker
from app.models.tables import Job

LEASE_S = 1.0


class ChildHandle:
    """A job handle over a real child process; `poll` raises `error` (what reading its events would raise)."""

    def __init__(self, error: Exception):
        self.process = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
        self.error = error

    def poll(self) -> list[ProgressEvent]:
        raise self.error

    def outcome(self) -> None:
        return None

    def request_cancel(self) -> None:
        pass

    def terminate(self) -> None:
        self.process.terminate()
        self.process.wait(timeout=10)


class FailingExecutor:
    """`start` raises `on_start` (the job process could not be started), or hands out a ChildHandle whose
    `poll` raises `on_poll`."""

    def __init__(self, on_start: Exception | None = None, on_poll: Exception | None = None):
        self.on_start, self.on_poll = on_start, on_poll
        self.handles: list[ChildHandle] = []

    def start(self, kind: str, params: dict) -> ChildHandle:
        if self.on_start is not None:
            raise self.on_start
        self.handles.append(ChildHandle(self.on_poll))
        return self.handles[-1]


@pytest.fixture
def db_and_job(tmp_path):
    settings = settings_for(
        tmp_path,
        lease_seconds=LEASE_S,
        heartbeat_seconds=0.2,
        poll_seconds=0.2,
        db_retry_max_seconds=0.2,
        max_attempts=2,
    )
    db = migrated_database(settings)
    with db.write() as session:
        params = region_job_params(session, settings, RegionSettings(strategy="dense", trials=100, seed=0))
        job_id = queue.submit(session, None, params)[0].id
    yield settings, db, job_id
    db.dispose()


def _job(db: Database, job_id: int) -> Job:
    with db.read() as session:
        return session.get(Job, job_id)


def _run_worker(worker: Worker, max_jobs: int, timeout: float, until: Callable[[], bool] | None = None) -> bool:
    """worker.run_forever(max_jobs) in a thread until it returns, `until()` holds or timeout passes; then it
    is stopped. Whether it returned by itself."""
    thread = threading.Thread(target=worker.run_forever, args=(max_jobs,), daemon=True)
    thread.start()
    deadline = time.monotonic() + timeout
    while thread.is_alive() and time.monotonic() < deadline and not (until and until()):
        thread.join(0.1)
    finished = not thread.is_alive()
    worker.stopping = True
    thread.join(10)
    return finished


def _stop(executor: FailingExecutor) -> None:
    for handle in executor.handles:
        if handle.process.poll() is None:
            handle.process.kill()
            handle.process.wait()


LONG = "a line of " + "x" * 400


@pytest.mark.parametrize(
    ("failure", "error"),
    [
        ({"on_start": OSError(errno.EMFILE, "Too many open files")}, "OSError: [Errno 24] Too many open files"),
        ({"on_poll": ValueError(f"{LONG}\nand a second line")}, f"ValueError: {LONG}"[: ERROR_CHARS - 3] + "..."),
    ],
    ids=["start", "poll"],
)
def test_an_error_of_the_worker_fails_the_job_once(db_and_job, caplog, failure, error):
    settings, db, job_id = db_and_job
    executor = FailingExecutor(**failure)
    worker = Worker(settings, executor=executor, identity="worker-a")
    try:
        with caplog.at_level(logging.INFO, logger="balance.worker"):
            assert _run_worker(worker, max_jobs=1, timeout=20), "the worker kept retrying the job"
        job = _job(db, job_id)
        assert (job.status, job.error, job.attempts) == ("failed", error, 1)
        assert len(job.error) <= ERROR_CHARS
        # Logged as what it is, with its traceback, and never as a database error.
        failures = [r for r in caplog.records if r.levelno == logging.ERROR]
        assert [r.getMessage() for r in failures] == [
            f"job {job_id}: unexpected error in the worker ({error.split(':')[0]}); the job fails"
        ]
        assert failures[0].exc_info is not None
        assert not any("database error" in r.getMessage() for r in caplog.records)
        # The child of a job the worker gave up on is not left running.
        assert all(h.process.poll() is not None for h in executor.handles)
        # Not claimed again, not even after its lease would have lapsed.
        time.sleep(LEASE_S + 0.2)
        assert not worker.run_once()
        job = _job(db, job_id)
        assert (job.status, job.attempts) == ("failed", 1)
    finally:
        _stop(executor)
        worker.db.dispose()


def test_a_database_error_of_the_worker_is_still_waited_out(db_and_job, tmp_path, caplog):
    settings, db, job_id = db_and_job
    # A real one: SQLite cannot open a file in a directory that is not there.
    missing = create_engine(f"sqlite:///{tmp_path / 'absent' / 'x.db'}")
    with pytest.raises(OperationalError) as raised:
        missing.connect()
    missing.dispose()
    executor = FailingExecutor(on_poll=raised.value)
    worker = Worker(settings, executor=executor, identity="worker-b")
    try:
        with caplog.at_level(logging.INFO, logger="balance.worker"):
            # The job is run, reaped when its lease lapses, run again, and failed after max_attempts (2) runs.
            assert not _run_worker(
                worker, max_jobs=1, timeout=10 * LEASE_S, until=lambda: _job(db, job_id).status == "failed"
            )
        job = _job(db, job_id)
        assert (job.status, job.attempts) == ("failed", 2)
        assert job.error == "worker lost (lease expired) on each of 2 attempts"
        warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
        assert "worker worker-b: database error (OperationalError); next try in 0.2 s" in warnings
        assert not any("unexpected error" in r.getMessage() for r in caplog.records)
        assert len(executor.handles) == 2 and all(h.process.poll() is not None for h in executor.handles)
    finally:
        _stop(executor)
        worker.db.dispose()
