"""The local back ends of the trial runner: in this process, or a pool of spawned worker processes (fresh for
each run, or kept warm between runs). The Ray back end (engine.trials.ray_backend) sits beside them."""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable
from multiprocessing.sharedctypes import Synchronized

from engine.control.controller import Controller, load_controller
from engine.processes import die_with_parent, single_thread_torch
from engine.sim.muscles import MuscleParameters
from engine.trials.episodes import PROGRESS_POLL_S, TrialBatch, TrialChunk


class InProcess:
    """The chunks one after another in this process (one worker); progress as trials end."""

    width = 1
    _torch_threads: int | None = None
    """The caller's torch thread count while open."""

    def open(self, spec: str, controller: Controller, muscles: MuscleParameters | None) -> None:
        import torch

        self._controller, self._muscles = controller, muscles
        # One trial's networks are a few small matrix products a step: a second torch thread only spins
        # (40 trials took 89 s of CPU with two threads, 24 s with one, on this 2-core machine). Restored on close.
        self._torch_threads = torch.get_num_threads()
        torch.set_num_threads(1)

    def map(self, chunks: list[TrialChunk], ended: Callable[[int], None]) -> list[TrialBatch]:
        count = 0

        def on_trials_ended(k: int) -> None:
            nonlocal count
            count += k
            ended(count)

        return [chunk.run(self._controller, self._muscles, on_trials_ended) for chunk in chunks]

    def close(self) -> None:
        if self._torch_threads is not None:
            import torch

            torch.set_num_threads(self._torch_threads)
            self._torch_threads = None


_WORKER: dict = {}


def _start_worker(ended: Synchronized) -> None:
    die_with_parent()
    single_thread_torch()
    _WORKER["ended"] = ended


def _init_worker(spec: str, muscles: MuscleParameters | None, ended: Synchronized) -> None:
    _start_worker(ended)
    _WORKER["controller"] = load_controller(spec)
    _WORKER["muscles"] = muscles


def _count_ended(k: int) -> None:
    counter = _WORKER["ended"]
    with counter.get_lock():
        counter.value += k


def _run_in_worker(chunk: TrialChunk) -> TrialBatch:
    return chunk.run(_WORKER["controller"], _WORKER["muscles"], _count_ended)


class LocalPool:
    """`workers` spawned processes that load the controller once and stay up until `close`; progress comes
    from a counter they share."""

    def __init__(self, workers: int = 2) -> None:
        self.width = workers
        self._pool = None
        self._ended: Synchronized | None = None

    def open(self, spec: str, controller: Controller, muscles: MuscleParameters | None) -> None:
        self._start(_init_worker, spec, muscles)

    def _start(self, initializer: Callable, *arguments) -> None:
        """The spawned workers, each running `initializer(*arguments, ended)` with the shared counter."""
        context = mp.get_context("spawn")
        self._ended = context.Value("q", 0)
        self._pool = context.Pool(self.width, initializer, (*arguments, self._ended))

    def map(self, chunks: list[TrialChunk], ended: Callable[[int], None]) -> list[TrialBatch]:
        return self._map(_run_in_worker, [(chunk,) for chunk in chunks], ended)

    def _map(self, function: Callable, arguments: list[tuple], ended: Callable[[int], None]) -> list[TrialBatch]:
        assert self._pool is not None and self._ended is not None, "open() first"
        self._ended.value = 0
        pending = self._pool.starmap_async(function, arguments, chunksize=1)
        while not pending.ready():
            pending.wait(PROGRESS_POLL_S)
            ended(self._ended.value)
        return pending.get()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.terminate()
            self._pool.join()
            self._pool = None


def _run_in_warm_worker(job: tuple[int, str, MuscleParameters | None], chunk: TrialChunk) -> TrialBatch:
    number, spec, muscles = job
    if _WORKER.get("job") != number:  # the first chunk of a new open(): load what it names
        _WORKER.update(job=number, controller=load_controller(spec), muscles=muscles)
    return _run_in_worker(chunk)


class WarmPool(LocalPool):
    """`workers` spawned processes that outlive the runners using them: each `open` names a controller and
    profile, which every worker loads with its first chunk. For a caller that runs short batches of trials
    often (a training validating its networks), which would otherwise pay a process start each time.

    `close` leaves the processes up (a TrialRunner closes its back end on exit); `shutdown` ends them."""

    def __init__(self, workers: int = 2) -> None:
        super().__init__(workers)
        self._job: tuple[int, str, MuscleParameters | None] | None = None
        self._opened = 0

    def open(self, spec: str, controller: Controller, muscles: MuscleParameters | None) -> None:
        if self._pool is None:
            self._start(_start_worker)
        self._opened += 1  # a new number even for the same path: the controller there may have been rewritten
        self._job = (self._opened, spec, muscles)

    def map(self, chunks: list[TrialChunk], ended: Callable[[int], None]) -> list[TrialBatch]:
        assert self._job is not None, "open() first"
        return self._map(_run_in_warm_worker, [(self._job, chunk) for chunk in chunks], ended)

    def close(self) -> None:
        self._job = None

    def shutdown(self) -> None:
        super().close()
