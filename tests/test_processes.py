"""Simulation workers never outlive the process that started them."""

import multiprocessing as mp
import os
import signal
import time

from engine.processes import die_with_parent


def _grandchild(queue) -> None:
    die_with_parent()
    queue.put(os.getpid())
    time.sleep(60)


def _child(queue) -> None:
    mp.get_context("spawn").Process(target=_grandchild, args=(queue,)).start()
    time.sleep(60)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as f:  # a zombie waiting for its reaper counts as gone
        return f.read().split()[2] != "Z"


def test_worker_ends_when_its_parent_is_killed():
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    parent = ctx.Process(target=_child, args=(queue,))
    parent.start()
    worker = queue.get(timeout=60)
    assert _alive(worker)
    os.kill(parent.pid, signal.SIGKILL)
    parent.join()
    deadline = time.time() + 10
    while _alive(worker) and time.time() < deadline:
        time.sleep(0.1)
    assert not _alive(worker)
