"""A parser process of sandbox.py: `python -m app.services.recordings.parser_child FD MEMORY_MB CPU_SECONDS`.

It imports the readers, limits its address space to what it then holds plus MEMORY_MB and its CPU time per
task to CPU_SECONDS, then answers (task, args) sent on the socket FD until it closes. A subprocess rather
than a multiprocessing child: spawn would import the server's main module here too."""

from __future__ import annotations

import math
import os
import resource
import sys
from multiprocessing.connection import Connection

from app.core.errors import InputError


def _address_space() -> int:
    """This process's virtual memory size in bytes (VmSize)."""
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    return 0


def _limit_cpu(seconds: int) -> None:
    """SIGXCPU once this process has used `seconds` more CPU time (RLIMIT_CPU counts from its start)."""
    used = resource.getrusage(resource.RUSAGE_SELF)
    soft = math.ceil(used.ru_utime + used.ru_stime) + seconds
    hard = resource.getrlimit(resource.RLIMIT_CPU)[1]
    resource.setrlimit(resource.RLIMIT_CPU, (soft if hard == resource.RLIM_INFINITY else min(soft, hard), hard))


def _answer(task: str, args: tuple, tasks: dict) -> tuple:
    try:
        return ("ok", tasks[task](*args))
    except InputError as e:
        return ("input", e.field, e.message, e.allowed)
    except MemoryError:
        return ("failed", "it needs more memory than a file may use")
    except RecursionError:
        return ("failed", "it is nested too deeply")
    except Exception as e:  # a reader's bug on odd input is still the file's problem, not a 500
        return ("failed", f"the reader failed ({type(e).__name__})")


def serve(conn: Connection, memory_mb: int, cpu_seconds: int) -> None:
    """Import the readers, limit memory, then answer (task, args) until EOF."""
    from engine.processes import die_with_parent

    die_with_parent()
    from app.services.recordings import parsing

    parsing.preload()
    limit = _address_space() + memory_mb * 1024 * 1024
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    conn.send("ready")
    while True:
        try:
            task, args = conn.recv()
        except (EOFError, OSError):
            os._exit(0)
        except MemoryError:  # the upload itself does not fit: say so, and end (the stream is out of step)
            conn.send(("failed", "it needs more memory than a file may use"))
            os._exit(0)
        _limit_cpu(cpu_seconds)
        conn.send(_answer(task, args, parsing.TASKS))


if __name__ == "__main__":
    fd, memory, cpu = (int(a) for a in sys.argv[1:4])
    serve(Connection(fd), memory, cpu)
