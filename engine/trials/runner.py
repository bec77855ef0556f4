"""TrialRunner: a controller's trials over one back end (local processes, or Ray where a cluster is set),
in chunks, with progress; what evaluation, regions and the service's jobs call."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from engine.control.controller import Controller, load_controller, with_subject
from engine.sim.human.body import Body
from engine.sim.muscles import MuscleParameters
from engine.sim.rsi import REFERENCE_ANKLE_RAD
from engine.trials.episodes import RestExit, TrialBackend, TrialBatch, plan_chunks
from engine.trials.local import InProcess, LocalPool


def default_backend(workers: int) -> TrialBackend:
    """The Ray cluster made current by `engine.cluster.use_cluster`, else `workers` local processes."""
    from engine.cluster import current_cluster

    cluster = current_cluster()
    if cluster is not None:
        from engine.trials.ray_backend import RayTrials

        return RayTrials(cluster)
    return LocalPool(workers) if workers > 1 else InProcess()


class TrialRunner:
    """Runs batches of trials of one controller (and muscle profile) through a TrialBackend: `workers` spawned
    processes by default, a Ray cluster inside `use_cluster`.

    The back end loads the controller once and stays up between calls (a boundary search calls it once
    per bisection round). Use as a context manager.
    """

    def __init__(
        self,
        spec: str,
        workers: int = 2,
        n_envs: int = 64,
        muscles: MuscleParameters | None = None,
        rest_exit_s: float | None = None,
        backend: TrialBackend | None = None,
        latency_ms: float | None = None,
        body: Body | None = None,
    ):
        """rest_exit_s: end trials early after this long at rest (RestExit), anchored where this controller
        and profile come to rest from the target posture (one full trial, run on first use); no early exit
        when None or when that trial fails. backend: where the chunks run; None: `default_backend(workers)`.
        latency_ms: the body's sensorimotor latency (engine.sim.latency; a profile's), else the controller's.
        body: the human model scaled to this body (a subject's), else the controller's own body; `muscles` must
        be this body's (engine.sim.human.subject.subject_muscles). Both travel with every chunk."""
        self.spec, self.workers, self.n_envs = str(spec), workers, n_envs
        self.latency_ms, self.body = latency_ms, body
        self.muscles, self.rest_exit_s = muscles, rest_exit_s
        self.backend = backend
        self._open: TrialBackend | None = None
        self._local: Controller | None = None
        self._rest_exit: RestExit | None = None
        self._rest_probed = False

    def __enter__(self) -> TrialRunner:
        # Loaded here even for the pool: a pool whose initializer raises respawns its workers forever, so a
        # missing or unreadable controller must fail in this process, before any worker starts.
        if self._local is None:
            self._local = self._load()
        backend = self.backend or default_backend(self.workers)
        backend.open(self.spec, self._local, self.muscles)
        self._open = backend
        return self

    def __exit__(self, *exc) -> None:
        if self._open is not None:
            self._open.close()
            self._open = None

    @property
    def controller(self) -> Controller:
        """The controller the trials run (loaded on first use outside `with`), with the runner's body and
        latency: its env_config is their task."""
        if self._local is None:
            self._local = self._load()
        return self._local

    def _load(self) -> Controller:
        return with_subject(load_controller(self.spec), self.body, self.latency_ms)

    def run(
        self,
        initial_ankle: np.ndarray,
        keep_trajectories: bool = False,
        seed: int = 0,
        progress: Callable[[int, int], None] | None = None,
        full_history: bool = False,
        stochastic: bool = False,
    ) -> TrialBatch:
        """One trial per row of initial_ankle (K, 2), results in the same order; `stochastic` as run_trials."""
        rest_exit = None if stochastic else self.rest_exit  # a sampling policy does not come to rest
        return self._run(initial_ankle, keep_trajectories, seed, progress, full_history, rest_exit, stochastic)

    @property
    def rest_exit(self) -> RestExit | None:
        """The early-exit rule in use (probing the resting point on first use), or None."""
        if self.rest_exit_s is not None and not self._rest_probed:
            probe = self._run(np.array([[REFERENCE_ANKLE_RAD, 0.0]]), False, 0, None, False, None)
            if probe.success[0]:
                self._rest_exit = RestExit(self.rest_exit_s, float(probe.final_com[0, 0]))
            self._rest_probed = True
        return self._rest_exit

    def _run(
        self,
        initial_ankle: np.ndarray,
        keep_trajectories: bool,
        seed: int,
        progress: Callable[[int, int], None] | None,
        full_history: bool,
        rest_exit: RestExit | None,
        stochastic: bool = False,
    ) -> TrialBatch:
        initial_ankle = np.asarray(initial_ankle, dtype=float).reshape(-1, 2)
        backend = self._open
        if backend is None:  # used outside `with`: one worker, this process
            backend = InProcess()
            backend.open(self.spec, self.controller, self.muscles)
        K = len(initial_ankle)
        chunks = plan_chunks(
            initial_ankle,
            backend.width,
            self.n_envs,
            keep_trajectories,
            seed,
            rest_exit,
            full_history,
            stochastic,
            self.latency_ms,
            self.body,
        )
        reported = 0

        def ended(count: int) -> None:
            nonlocal reported
            count = min(count, K)
            if progress is not None and count > reported:
                progress(count, K)
                reported = count

        parts = backend.map(chunks, ended)
        if progress is not None and reported < K:
            progress(K, K)
        return TrialBatch.concatenate(parts)


def run_trials_parallel(
    spec: str,
    initial_ankle: np.ndarray,
    workers: int = 2,
    n_envs: int = 64,
    muscles: MuscleParameters | None = None,
    keep_trajectories: bool = False,
    seed: int = 0,
    rest_exit_s: float | None = None,
) -> TrialBatch:
    """One-off TrialRunner call; spec is a controller directory or 'baseline'. Inside `use_cluster`, on the
    cluster."""
    with TrialRunner(spec, workers, n_envs, muscles, rest_exit_s) as runner:
        return runner.run(initial_ankle, keep_trajectories, seed)
