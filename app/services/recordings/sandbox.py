"""Untrusted files are read in child processes: a crash (ezc3d segfaults on some malformed C3D files), a file
that would take all the memory or all the CPU, or one that never finishes, ends that child and becomes a 422
"the file could not be read"; the server process never notices.

A pool of `parser_processes` children, each a fresh interpreter (parser_child.py; not forked, since the
server holds threads, sockets and a database, and not multiprocessing's spawn, which would import the
server's main module) that imports only the readers (parsing.py: numpy, ezc3d, the engine's table and
platform modules; 0.2-0.3 s) and then limits itself with setrlimit: RLIMIT_AS to what it holds plus
`parser_memory_mb`, RLIMIT_CPU to `parser_cpu_seconds` per task. The parent waits at most
`parser_timeout_seconds` for an answer, then kills the child. A child that ran native code on a file (ezc3d)
is retired after it and a fresh one started in the background, so that no file is read in a process an
earlier file may have damaged; children that only ran Python on text serve many files. Children end with
the server (PR_SET_PDEATHSIG, and EOF on their socket).

Tasks are the names in parsing.TASKS, their arguments and answers pickled over a socket pair. A child raises
nothing across it: an InputError comes as (field, message, allowed) and is raised again here."""

from __future__ import annotations

import logging
import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from starlette.exceptions import HTTPException

from app.core.errors import InputError

log = logging.getLogger("balance.sandbox")
UNREADABLE = "the file could not be read"
CHILD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
"""One thread of each numerical library in a child: threads reserve address space, which RLIMIT_AS counts."""
SIGNALS = {
    signal.SIGSEGV: "the reader crashed on it",
    signal.SIGBUS: "the reader crashed on it",
    signal.SIGABRT: "the reader aborted on it",
    signal.SIGXCPU: "reading it used more CPU time than a file may",
    signal.SIGKILL: "the reader was killed",
}
BUSY_RETRY_S = 5
START_S = 60.0
"""Longest wait for a new child's imports (about 0.3 s on an idle machine)."""
QUEUE_WAIT_S = 30.0
"""Longest wait for a free child (every one busy, or the first still importing) before a 503."""
ROOT = str(Path(__file__).resolve().parents[3])


@dataclass(frozen=True)
class Limits:
    processes: int = 2
    memory_mb: int = 1024
    cpu_seconds: int = 15
    timeout_seconds: float = 20.0

    @classmethod
    def of(cls, settings: Any) -> Limits:
        return cls(
            settings.parser_processes,
            settings.parser_memory_mb,
            settings.parser_cpu_seconds,
            settings.parser_timeout_seconds,
        )


class UnreadableFileError(InputError):
    """The child did not answer (it crashed, ran out of memory or CPU, or took too long)."""

    def __init__(self, reason: str):
        super().__init__("file", f"{UNREADABLE}: {reason}", "a file the readers can read within the limits")


# ---- the parent -------------------------------------------------------------------------------------------


@dataclass
class Child:
    process: subprocess.Popen
    conn: Connection

    def stop(self) -> None:
        self.conn.close()
        if self.process.poll() is None:
            self.process.kill()
        self.process.wait(5)

    def kill(self) -> None:
        if self.process.poll() is None:
            self.process.kill()

    def reason(self) -> str:
        """Why the child ended, from its exit status."""
        try:
            code = self.process.wait(2)
        except subprocess.TimeoutExpired:
            return "the reader stopped answering"
        if code < 0:
            return SIGNALS.get(-code, f"the reader ended on signal {-code}")
        return f"the reader exited with status {code}"


class Sandbox:
    """The pool of parser processes of this server process."""

    def __init__(self, limits: Limits):
        self.limits = limits
        self.pid = os.getpid()
        self.idle: queue.Queue[Child] = queue.Queue()
        self.closed = False
        self._wanted: queue.Queue[bool] = queue.Queue()
        threading.Thread(target=self._starter, name="balance-parser-starter", daemon=True).start()
        for _ in range(limits.processes):
            self._replace()

    def _start(self) -> Child | None:
        ours, theirs = socket.socketpair()
        command = [sys.executable, "-m", "app.services.recordings.parser_child", str(theirs.fileno())]
        command += [str(self.limits.memory_mb), str(self.limits.cpu_seconds)]
        env = {**os.environ, **CHILD_ENV, "PYTHONPATH": os.pathsep.join([ROOT, os.environ.get("PYTHONPATH", "")])}
        process = subprocess.Popen(command, pass_fds=(theirs.fileno(),), env=env, cwd=ROOT, stdin=subprocess.DEVNULL)
        theirs.close()
        child = Child(process, Connection(ours.detach()))
        try:
            if child.conn.poll(START_S) and child.conn.recv() == "ready":
                return child
        except (EOFError, OSError):
            pass
        log.warning("a parser process did not start (exit status %s)", process.poll())
        child.stop()
        return None

    def _replace(self) -> None:
        """Ask for a child; it joins the idle ones once its imports are done."""
        self._wanted.put(True)

    def _starter(self) -> None:
        """Starts every child of the pool, one at a time. One long-lived thread: PR_SET_PDEATHSIG fires when
        the thread that started a child ends, not only its process."""
        while not self.closed:
            self._wanted.get()
            for _ in range(3):
                child = None if self.closed else self._start()
                if child is not None:
                    if self.closed:  # closed while it started
                        child.stop()
                    else:
                        self.idle.put(child)
                    break
                time.sleep(1)

    def run(self, task: str, *args: Any, native: bool = False) -> Any:
        """parsing.TASKS[task](*args) in a child: its answer, its InputError, or UnreadableFileError. Blocks: call it
        from a worker thread. native: the task runs native code on the file (the child is retired after)."""
        try:
            child = self.idle.get(timeout=max(QUEUE_WAIT_S, self.limits.timeout_seconds))
        except queue.Empty:
            raise HTTPException(
                503, "every file reader is busy: retry shortly", headers={"Retry-After": str(BUSY_RETRY_S)}
            ) from None
        keep = False
        try:
            answer = self._ask(child, task, args)
            keep = not native and answer[0] != "dead"
        finally:
            if keep and not self.closed:
                self.idle.put(child)
            else:
                child.stop()
                if not self.closed:
                    self._replace()
        return self._result(answer)

    def _ask(self, child: Child, task: str, args: tuple) -> tuple:
        try:
            child.conn.send((task, args))
            if not child.conn.poll(self.limits.timeout_seconds):
                child.kill()
                return ("dead", f"reading it took longer than {self.limits.timeout_seconds:g} s")
            return child.conn.recv()
        except (EOFError, OSError, BrokenPipeError):
            return ("dead", child.reason())

    @staticmethod
    def _result(answer: tuple) -> Any:
        kind = answer[0]
        if kind == "ok":
            return answer[1]
        if kind == "input":
            raise InputError(*answer[1:])
        if kind == "dead":
            log.warning("a parser process ended reading an upload: %s", answer[1])
        raise UnreadableFileError(answer[1])

    def close(self) -> None:
        self.closed = True
        self._wanted.put(False)
        while True:
            try:
                self.idle.get_nowait().stop()
            except queue.Empty:
                return


_lock = threading.Lock()
_sandbox: Sandbox | None = None


def sandbox(settings: Any = None) -> Sandbox:
    """This process's pool, started on first use (with the settings' limits, else the environment's)."""
    global _sandbox
    if settings is None:
        from app.core.config import get_settings

        settings = get_settings()
    limits = Limits.of(settings)
    with _lock:
        current = _sandbox
        if current is None or current.pid != os.getpid() or current.limits != limits:
            if current is not None and current.pid == os.getpid():
                current.close()
            _sandbox = current = Sandbox(limits)
        return current


def run(settings: Any, task: str, *args: Any, native: bool = False) -> Any:
    return sandbox(settings).run(task, *args, native=native)
