"""The Ray back end of TrialRunner: each chunk of a run is one Ray task, on whichever node has a free CPU.

The controller and the muscle profile go into the object store once per runner, so the nodes need the
same image (code and packages) but not the controller's files. A task whose worker process or node is
lost is run again by Ray (`TASK_RETRIES`): a run loses only those chunks' time, never its result. The
chunks are planned by the runner exactly as for the local pool, so the same trials with the same number
of chunks give the same TrialBatch, bit for bit.
"""

from __future__ import annotations

import itertools
import os
import time
from collections.abc import Callable

import ray

from engine.cluster import ProgressBoard, RayCluster
from engine.control.controller import Controller
from engine.processes import single_thread_torch
from engine.sim.muscles import MuscleParameters
from engine.trials.episodes import PROGRESS_POLL_S, TrialBatch, TrialChunk

TASK_RETRIES = 3
"""Runs of a chunk after the first whose worker process or node died (Ray's `max_retries`); an exception
raised by the simulation itself is not retried."""

_runs = itertools.count()


@ray.remote(num_cpus=1, max_retries=TASK_RETRIES, retry_exceptions=False)
def _run_chunk(
    controller: Controller,
    muscles: MuscleParameters | None,
    chunk: TrialChunk,
    run: int,
    index: int,
    board: ray.actor.ActorHandle,
) -> TrialBatch:
    single_thread_torch()
    pid, start = os.getpid(), time.perf_counter()
    count, last = 0, start
    board.report.remote(run, index, pid, 0)

    def on_trials_ended(k: int) -> None:
        nonlocal count, last
        count += k
        if time.perf_counter() - last >= PROGRESS_POLL_S:
            last = time.perf_counter()
            board.report.remote(run, index, pid, count)

    batch = chunk.run(controller, muscles, on_trials_ended)
    board.report.remote(run, index, pid, count, time.perf_counter() - start)
    return batch


class RayTrials:
    """TrialBackend on a Ray cluster: `width` tasks a run (the cluster's CPUs unless the cluster says)."""

    def __init__(self, cluster: RayCluster) -> None:
        self.cluster = cluster
        self.width = cluster.workers or 1
        self._controller: ray.ObjectRef | None = None
        self._muscles: ray.ObjectRef | None = None
        self._board: ray.actor.ActorHandle | None = None
        self._run = -1

    def open(self, spec: str, controller: Controller, muscles: MuscleParameters | None) -> None:
        self.width = self.cluster.width()
        self._controller, self._muscles = ray.put(controller), ray.put(muscles)
        self._board = ray.remote(num_cpus=0)(ProgressBoard).remote()

    def map(self, chunks: list[TrialChunk], ended: Callable[[int], None]) -> list[TrialBatch]:
        assert self._board is not None, "open() first"
        self._run = next(_runs)
        ray.get(self._board.start.remote(self._run))
        refs = [
            _run_chunk.remote(self._controller, self._muscles, chunk, self._run, i, self._board)
            for i, chunk in enumerate(chunks)
        ]
        try:
            pending = refs
            while pending:
                _, pending = ray.wait(pending, num_returns=len(pending), timeout=PROGRESS_POLL_S)
                ended(ray.get(self._board.total.remote()))
            return ray.get(refs)
        except BaseException:
            for ref in refs:  # a cancel (or any failure) stops the chunks still simulating
                ray.cancel(ref, force=True)
            raise

    def chunk_state(self) -> dict:
        """The current (or last) run's chunks: trials ended, the worker pids that ran each (more than one
        after a retry) and the seconds each finished chunk took inside its task."""
        assert self._board is not None, "open() first"
        return ray.get(self._board.state.remote())

    def close(self) -> None:
        if self._board is not None:
            ray.kill(self._board)
            self._board = None
        self._controller = self._muscles = None
