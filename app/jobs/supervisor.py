"""`balance serve`'s worker processes, kept alive: a thread checks them every supervise_seconds, re-queues the
job of one that died at once (no waiting for its lease), starts a replacement, and reaps lost leases itself,
so that the queue moves on even when every worker is busy, hung or dead. Database errors are waited out.

A worker of its own that stops beating (no sign of life in the workers table for worker_stall_seconds, while
the database took the supervisor's own writes all that time: not a lock) is killed, and so replaced like any
dead one; its job is re-queued, the run counting as an attempt."""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
import socket
import threading
import time
import uuid
from dataclasses import dataclass, field
from datetime import timedelta

from sqlalchemy import select
from sqlalchemy.exc import SQLAlchemyError

from app.core.config import Settings
from app.core.db import Database
from app.jobs import queue
from app.models.service import WorkerRecord
from app.models.tables import utcnow
from engine.processes import die_with_parent

log = logging.getLogger("balance.supervisor")
SILENT_WORKER_ROWS_S = 3600.0
"""Rows of workers silent this long are removed (a worker on a machine that was switched off)."""
WORKER_START_S = 300.0
"""A spawned worker that has not registered this long (nor worker_stall_seconds) is stalled: its start-up
(imports, the database) takes seconds, tens on a busy machine."""


def _run_supervised_worker(settings: Settings, identity: str) -> None:
    from app.jobs.worker import run_worker

    die_with_parent()  # SIGTERM when `balance serve` ends, however it ends: no worker simulates for nobody
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    run_worker(settings, identity=identity, reaps=False)


@dataclass
class Slot:
    index: int
    identity: str = ""
    process: mp.process.BaseProcess | None = None
    started: float = 0.0  # time.monotonic() of the spawn
    lost: list[str] = field(default_factory=list)  # identities whose jobs still need re-queueing


class Supervisor:
    def __init__(self, settings: Settings, count: int):
        self.settings, self.count = settings, count
        self._context = mp.get_context("spawn")
        self.slots = [Slot(i) for i in range(count)]
        self.db: Database | None = None
        self.replaced = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._last_reap = 0.0
        self._db_ok_since: float | None = None  # since when every write of this supervisor succeeded
        self.killed_stalled = 0

    # ---- processes -----------------------------------------------------------------------------------

    def _spawn(self, slot: Slot) -> None:
        slot.identity = f"{socket.gethostname()}:serve{os.getpid()}:w{slot.index}:{uuid.uuid4().hex[:8]}"
        slot.process = self._context.Process(
            target=_run_supervised_worker,
            args=(self.settings, slot.identity),
            name=f"balance-worker-{slot.index}",
            daemon=False,
        )
        slot.process.start()
        slot.started = time.monotonic()
        log.info("worker %s started (pid %s)", slot.identity, slot.process.pid)

    def live_identities(self) -> list[str]:
        return [s.identity for s in self.slots if s.process is not None and s.process.is_alive()]

    def pids(self) -> list[int]:
        return [s.process.pid for s in self.slots if s.process is not None and s.process.pid is not None]

    # ---- the loop ------------------------------------------------------------------------------------

    def start(self) -> Supervisor:
        self.db = Database(self.settings.resolved_database_url())
        for slot in self.slots:
            self._spawn(slot)
        self._thread = threading.Thread(target=self._loop, name="balance-supervisor", daemon=True)
        self._thread.start()
        return self

    def _loop(self) -> None:
        while not self._stop.wait(self.settings.supervise_seconds):
            try:
                self.check()
            except Exception:  # never let the supervisor die: the next round tries again
                log.exception("supervisor round failed")

    def check(self) -> None:
        """One round: kill stalled workers, replace dead ones, re-queue their jobs, reap expired leases."""
        self.kill_stalled()
        for slot in self.slots:
            process = slot.process
            if process is not None and not process.is_alive() and not self._stop.is_set():
                process.join(timeout=1)  # no zombie
                log.warning("worker %s (pid %s) died with exit code %s", slot.identity, process.pid, process.exitcode)
                slot.lost.append(slot.identity)
                self._spawn(slot)
                self.replaced += 1
            for identity in list(slot.lost):
                try:
                    requeued = queue.worker_lost(self.db, identity, self.settings.max_attempts)
                except SQLAlchemyError as e:
                    log.warning(
                        "re-queueing the job of %s: database error (%s); next round", identity, type(e).__name__
                    )
                    continue
                slot.lost.remove(identity)
                log.info("jobs of lost worker %s: %s", identity, requeued)
        now = time.monotonic()
        if now - self._last_reap >= self.settings.heartbeat_seconds:
            try:
                reaped = queue.reap(self.db, self.settings.max_attempts, exempt=self.live_identities())
                queue.forget_silent_workers(self.db, SILENT_WORKER_ROWS_S)
                self._last_reap = now
                if self._db_ok_since is None:
                    self._db_ok_since = now
            except SQLAlchemyError as e:
                self._db_ok_since = None
                log.warning("reaping: database error (%s); next round", type(e).__name__)
            else:
                if any(reaped.values()):
                    log.info("reaped: %s", reaped)

    def _last_seen(self, identities: list[str]) -> dict[str, object]:
        with self.db.read() as session:
            rows = session.execute(select(WorkerRecord.id, WorkerRecord.seen_at).where(WorkerRecord.id.in_(identities)))
            return dict(rows.all())

    def kill_stalled(self) -> None:
        """SIGKILL each own live worker silent for worker_stall_seconds (one that never registered, for
        WORKER_START_S), provided the database has taken this supervisor's writes for at least as long."""
        limit = self.settings.worker_stall_seconds
        now = time.monotonic()
        if not limit or self._db_ok_since is None or now - self._db_ok_since < limit:
            return
        live = [s for s in self.slots if s.process is not None and s.process.is_alive() and now - s.started >= limit]
        if not live:
            return
        try:
            seen = self._last_seen([s.identity for s in live])
        except SQLAlchemyError as e:
            log.warning("checking for stalled workers: database error (%s); next round", type(e).__name__)
            return
        cutoff = utcnow() - timedelta(seconds=limit)
        for slot in live:
            last = seen.get(slot.identity)
            starting = last is None and now - slot.started < max(limit, WORKER_START_S)
            if not starting and (last is None or last < cutoff):
                log.warning(
                    "worker %s (pid %s) silent for over %g s while the database takes writes: killed",
                    slot.identity,
                    slot.process.pid,
                    limit,
                )
                slot.process.kill()
                slot.process.join(timeout=5)
                self.killed_stalled += 1

    def stop(self, timeout: float = 30) -> None:
        """SIGTERM to every worker (each re-queues its running job and exits), then wait for them."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=self.settings.supervise_seconds + 5)
        for slot in self.slots:
            if slot.process is not None and slot.process.is_alive():
                slot.process.terminate()
        for slot in self.slots:
            if slot.process is not None:
                slot.process.join(timeout=timeout)
        if self.db is not None:
            self.db.dispose()
