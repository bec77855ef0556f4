"""Executors run one job's task somewhere and report back; the worker only sees this narrow interface.

`Executor.start(kind, params) -> JobHandle`; a handle is polled for progress and its outcome, and can be
asked to cancel (cooperatively) or be terminated. LocalExecutor runs each job in a spawned child process,
so a crash (even a segfault) is a job error rather than a dead worker. Given a Ray cluster, the child hands
the job's trials (and a train job's rollouts) to the cluster instead of to local processes: it is the Ray
driver of its job, so cancelling or terminating it stops the job's tasks on the cluster too.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import queue
import signal
import sys
import threading
import traceback
from dataclasses import dataclass
from typing import Protocol

from engine.cluster import RayCluster, use_cluster

ERROR_CHARS = 300


def client_error(e: BaseException) -> str:
    """What a client sees of an exception: its type and the first line of its message, at most ERROR_CHARS
    characters; nothing of a database's (their messages carry SQL and parameters). The rest goes to the log."""
    name = type(e).__name__
    if type(e).__module__.startswith("sqlalchemy") or "sqlite3" in type(e).__module__:
        return f"{name} (database error; the server's log has the details)"
    text = str(e).strip().splitlines()[0] if str(e).strip() else ""
    text = f"{name}: {text}" if text else name
    return text if len(text) <= ERROR_CHARS else text[: ERROR_CHARS - 3] + "..."


@dataclass(frozen=True)
class ProgressEvent:
    fraction: float
    message: str


@dataclass(frozen=True)
class Outcome:
    """status: succeeded | failed | cancelled. error: short, for the client; detail: the traceback, for the
    server's log only. lost: the job process died without an outcome (killed, out of memory, a crash): the
    job is worth another attempt, unlike one whose task raised."""

    status: str
    result: dict | None = None
    error: str | None = None
    detail: str | None = None
    lost: bool = False


class JobHandle(Protocol):
    def poll(self) -> list[ProgressEvent]:
        """Progress reported since the last call (non-blocking)."""
        ...

    def outcome(self) -> Outcome | None:
        """None while running."""
        ...

    def request_cancel(self) -> None: ...

    def terminate(self) -> None: ...


class Executor(Protocol):
    def start(self, kind: str, params: dict) -> JobHandle: ...


class LocalExecutor:
    """Each job in its own spawned process (never fork: torch's threads).

    niceness: the job process (and the simulation processes it spawns, which inherit it) runs at this nice
    value, so that on a machine shared with the API, requests are served before simulation steps.
    cluster: run the job's trials and rollouts there (engine.cluster.use_cluster); None: in local processes.
    """

    def __init__(self, niceness: int = 0, cluster: RayCluster | None = None) -> None:
        self._context = mp.get_context("spawn")
        self.niceness = niceness
        self.cluster = cluster

    def start(self, kind: str, params: dict) -> LocalJobHandle:
        events = self._context.Queue()
        cancel = self._context.Event()
        process = self._context.Process(
            target=_child_on_cluster,
            args=(self.cluster, kind, params, events, cancel, self.niceness),
            name=f"balance-job-{kind}",
            daemon=False,
        )
        process.start()
        return LocalJobHandle(process, events, cancel)


class LocalJobHandle:
    def __init__(self, process, events, cancel):
        self.process, self._events, self._cancel = process, events, cancel
        self._outcome: Outcome | None = None
        self._terminated = False

    @property
    def pid(self) -> int | None:
        return self.process.pid

    def poll(self) -> list[ProgressEvent]:
        progress: list[ProgressEvent] = []
        while True:
            try:
                kind, payload = self._events.get_nowait()
            except queue.Empty:
                break
            if kind == "progress":
                progress.append(ProgressEvent(*payload))
            elif self._outcome is None:
                self._outcome = Outcome(**payload)
        return progress

    def outcome(self) -> Outcome | None:
        if self._outcome is None and not self.process.is_alive():
            self.poll()  # the last message may arrive just after the exit
            if self._outcome is None:
                code = self.process.exitcode
                self._outcome = (
                    Outcome("cancelled", error="terminated after cancel")
                    if self._terminated
                    else Outcome("failed", error=f"job process died (exit code {code}) with no result", lost=True)
                )
        if self._outcome is not None:
            self.process.join(timeout=5)
        return self._outcome

    def request_cancel(self) -> None:
        self._cancel.set()

    def kill(self) -> None:
        """SIGKILL at once (a stopped process holds SIGTERM until it is continued); its simulation processes
        end with it (PDEATHSIG)."""
        self._terminated = True
        if self.process.is_alive():
            self.process.kill()
        self.process.join(timeout=10)

    def terminate(self) -> None:
        self._terminated = True
        if self.process.is_alive():
            self.process.terminate()  # SIGTERM: the child unwinds, closing its simulation pool
            self.process.join(timeout=10)
        if self.process.is_alive():
            self.process.kill()
            self.process.join(timeout=5)


def _exit_when_parent_dies() -> None:
    parent = mp.parent_process()
    if parent is None:
        return

    def watch() -> None:
        parent.join()
        os._exit(70)  # the worker died: do not keep simulating for nobody

    threading.Thread(target=watch, daemon=True, name="parent-watch").start()


def _child_on_cluster(cluster: RayCluster | None, *args) -> None:
    with use_cluster(cluster):
        _child_main(*args)


def _child_main(kind: str, params: dict, events, cancel, niceness: int = 0) -> None:
    os.nice(niceness)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    _exit_when_parent_dies()
    import torch

    torch.set_num_threads(1)
    from app.jobs.tasks import Cancelled, run_task

    def progress(fraction: float, message: str) -> None:
        if cancel.is_set():
            raise Cancelled()
        events.put(("progress", (float(fraction), str(message))))

    try:
        result = run_task(kind, params, progress)
        events.put(("outcome", {"status": "succeeded", "result": result}))
    except Cancelled:
        events.put(("outcome", {"status": "cancelled", "error": "cancelled on request"}))
    except SystemExit:
        raise
    except BaseException as e:
        events.put(("outcome", {"status": "failed", "error": client_error(e), "detail": traceback.format_exc()}))
    events.close()
    events.join_thread()
