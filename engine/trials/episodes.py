"""Closed-loop trials of a controller from given initial ankle states, batched and on several cores.

The one place that runs a controller to the end of its episodes: evaluation, balance regions and the
paper's analyses all call `run_trials`.
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable
from dataclasses import dataclass, fields
from multiprocessing.sharedctypes import Synchronized
from typing import Protocol

import numpy as np

from engine.learn.controller import Controller, LearnedController, load_controller, make_env, with_latency
from engine.processes import die_with_parent, single_thread_torch
from engine.sim.balance_env import SUCCESS_REASONS
from engine.sim.muscles import MuscleParameters
from engine.sim.rsi import REFERENCE_ANKLE_RAD

SETTLE_SPEED = 0.03
"""m/s: a trial has settled once its COM speed stays below this for good. The shipped controllers keep a
residual sway, a limit cycle of 1.7-2.2 cm/s COM speed amplitude (the 10th-90th percentile over 128
successes of each method), so the threshold sits just above it; at 5 cm/s a failing trial was seen to pass
a 2-s window before it fell."""
REST_SPEED = 0.005
"""m/s: the early exit at rest needs the COM speed below this for the whole window. The second-generation
controllers come to rest (residual sway below 0.001 cm/s), and a smooth controller can drift slowly before
it falls: at SETTLE_SPEED and 2 cm, 6 of 200 method-3 trials ended as settled that fall in the full 10 s;
at 0.5 cm/s and 1 cm none did, with 118 of the 124 early exits kept."""
REST_DISTANCE = 0.01
"""m: the early exit at rest also needs the COM within this of where the controller comes to rest from the
target posture. One trial that hovered slowly 5 cm behind it for 2 s, then fell, is why the position
counts too."""
SWAY_WINDOW_S = 2.0
"""s: the residual sway and the resting muscle activations of a trial are measured over its last this long."""
PROGRESS_POLL_S = 0.5
"""s between progress reports of a parallel run."""
"""rad: the ankle angle of the target posture's trial (zero velocity), whose resting COM x anchors the
early exit and the adaptive search's rays: the mean initial ankle angle of every method."""


@dataclass(frozen=True)
class RestExit:
    """End a trial early as `settled`, counted as a success, once for `seconds` its COM speed has stayed
    under `speed` and its COM x within `distance` of `anchor_x`.

    The controller is a time-invariant feedback law, so a trial held this still at its own resting point has
    reached its attractor. How often this gives another outcome than the full 10-s trial is measured by
    `balance bench region` and reported in docs/regions.md."""

    seconds: float
    anchor_x: float  # m, COM x relative to the ankle
    speed: float = REST_SPEED
    distance: float = REST_DISTANCE


@dataclass(frozen=True)
class TrialBatch:
    """Per-trial results, arrays over K trials in the order of the initial states."""

    initial_ankle: np.ndarray  # (K, 2) rad, rad/s
    initial_com: np.ndarray  # (K, 2) COM x relative to the mean ankle (m), COM x velocity (m/s)
    reason: np.ndarray  # (K,) int codes into TERMINATION_REASONS
    end_time: np.ndarray  # (K,) s
    final_joints: np.ndarray  # (K, 7) rad: pelvis tilt, hip, knee, ankle right, then left
    final_com: np.ndarray  # (K, 2)
    settle_time: np.ndarray  # (K,) s; NaN when the trial never settled
    final_sway: np.ndarray  # (K,) m/s: half the range of the COM x velocity over the last SWAY_WINDOW_S
    final_activation: np.ndarray  # (K, 18) mean activation over every physics step of the last SWAY_WINDOW_S
    trajectories: list[np.ndarray] | None
    """K arrays (T_k, 3) at the control rate: time, COM x, COM v; with full histories (T_k, 28): then the
    7 joint angles (rad, JOINT order of final_joints) and the 18 muscle activations."""

    @property
    def success(self) -> np.ndarray:
        return np.isin(self.reason, SUCCESS_REASONS)

    def select(self, idx: np.ndarray) -> TrialBatch:
        """The trials at indices (or mask) idx, in that order."""
        idx = np.flatnonzero(idx) if np.asarray(idx).dtype == bool else np.asarray(idx)
        trajectories = None if self.trajectories is None else [self.trajectories[i] for i in idx]
        return TrialBatch(**{name: getattr(self, name)[idx] for name in _per_trial_arrays()}, trajectories=trajectories)

    @staticmethod
    def concatenate(parts: list[TrialBatch]) -> TrialBatch:
        trajectories = None
        if all(p.trajectories is not None for p in parts):
            trajectories = [t for p in parts for t in p.trajectories]  # type: ignore[union-attr]
        arrays = {name: np.concatenate([getattr(p, name) for p in parts]) for name in _per_trial_arrays()}
        return TrialBatch(**arrays, trajectories=trajectories)


def _per_trial_arrays() -> tuple[str, ...]:
    return tuple(f.name for f in fields(TrialBatch) if f.name != "trajectories")


def sway_amplitude(time: np.ndarray, velocity: np.ndarray, window: float = SWAY_WINDOW_S) -> float:
    """Half the range of velocity over the last `window` seconds of time (the whole trial if shorter)."""
    last = velocity[time >= time[-1] - window]
    return float(0.5 * (last.max() - last.min()))


def settle_time(time: np.ndarray, speed: np.ndarray, threshold: float = SETTLE_SPEED) -> float:
    """First time after which |speed| stays below threshold to the end; NaN if it is above at the end."""
    above = np.flatnonzero(np.abs(speed) >= threshold)
    if above.size == 0:
        return float(time[0])
    if above[-1] == len(speed) - 1:
        return float("nan")
    return float(time[above[-1] + 1])


class ActivationWindow:
    """The latest `steps` control steps' mean activations (n_muscles,) of each of n batch slots, a ring."""

    def __init__(self, n: int, steps: int, n_muscles: int):
        self.recent = np.zeros((n, steps, n_muscles))
        self.count = np.zeros(n, dtype=int)

    def clear(self, slots: np.ndarray) -> None:
        self.count[slots] = 0

    def add(self, slots: np.ndarray, step_activation: np.ndarray) -> None:
        """One control step of the slots given (k,), from the batch's step_activation (n, n_muscles)."""
        self.recent[slots, self.count[slots] % self.recent.shape[1]] = step_activation[slots]
        self.count[slots] += 1

    def mean(self, slot: int) -> np.ndarray:
        """Mean over the slot's latest min(count, steps) control steps (n_muscles,); zeros before any."""
        k = min(int(self.count[slot]), self.recent.shape[1])
        return self.recent[slot, :k].mean(axis=0) if k else np.zeros(self.recent.shape[2])


def run_trials(
    controller: Controller,
    initial_ankle: np.ndarray,
    n_envs: int = 64,
    muscles: MuscleParameters | None = None,
    keep_trajectories: bool = False,
    seed: int = 0,
    rest_exit: RestExit | None = None,
    full_history: bool = False,
    on_trials_ended: Callable[[int], None] | None = None,
    stochastic: bool = False,
    latency_ms: float | None = None,
) -> TrialBatch:
    """Run one episode per row of initial_ankle (K, 2) with the controller on one batched environment.

    The batch stays full: an environment whose trial ends starts the next waiting trial at once, so the
    per-step cost of the batch is not spent on a few long trials at the end of each group.
    rest_exit: end trials early at rest (see RestExit); None runs every trial to the end.
    on_trials_ended(k) is called whenever k more trials have ended (progress).
    stochastic: a learned controller's actions are drawn from its policy's Gaussian (seeded by `seed`), as in
    training, instead of its mean.
    latency_ms: the sensorimotor latency of the body (engine.sim.latency) instead of the controller's config's.
    """
    if latency_ms is not None:
        controller = with_latency(controller, latency_ms)
    if stochastic:
        if not isinstance(controller, LearnedController):
            raise ValueError(f"controller: {controller.name} has no stochastic policy, only a learned one has")
        controller = controller.sampling(seed)
    initial_ankle = np.asarray(initial_ankle, dtype=float).reshape(-1, 2)
    K = len(initial_ankle)
    n = max(1, min(n_envs, K))
    env = make_env(controller, n, seed=seed, muscles=muscles)
    rest_steps = None if rest_exit is None else max(1, round(rest_exit.seconds * controller.env_config.control_hz))
    trial_of = np.full(n, -1)  # the trial each environment runs; -1: idle
    at_rest = np.zeros(n, dtype=int)
    rows: list[list[np.ndarray]] = [[] for _ in range(K)]
    window = ActivationWindow(n, round(SWAY_WINDOW_S * controller.env_config.control_hz), env.step_activation.shape[1])
    final_activation = np.zeros((K, window.recent.shape[2]))
    initial_com = np.zeros((K, 2))
    final_joints = np.zeros((K, 7))
    final_com = np.zeros((K, 2))
    reason = np.zeros(K, dtype=int)
    end_time = np.zeros(K)
    waiting = iter(range(K))

    def row(time: np.ndarray, com: np.ndarray) -> np.ndarray:
        if full_history:
            return np.column_stack([time, com, env.joint_angles(), env.activation])
        return np.column_stack([time, com])

    def start(slots: np.ndarray) -> np.ndarray:
        trials = [t for _, t in zip(slots, waiting, strict=False)]
        slots = slots[: len(trials)]
        trial_of[slots] = trials
        if not trials:
            return env.observation()
        mask = np.zeros(n, dtype=bool)
        mask[slots] = True
        obs = env.reset(mask, initial_ankle=initial_ankle[trials])
        com = env.com_state()
        first = row(np.zeros(n), com)
        for slot, trial in zip(slots, trials, strict=True):
            initial_com[trial] = final_com[trial] = com[slot]
            final_joints[trial] = env.joint_angles()[slot]
            rows[trial].append(first[slot])
        at_rest[slots] = 0
        window.clear(slots)
        return obs

    obs = start(np.arange(n))
    while (trial_of >= 0).any():
        running = trial_of >= 0
        obs, _, _, _, info = env.step(controller.targets(obs))
        window.add(np.flatnonzero(running), env.step_activation)
        com = env.com_state()
        current = row(info["time"], com)
        joints = env.joint_angles()
        for slot in np.flatnonzero(running):
            trial = trial_of[slot]
            rows[trial].append(current[slot])
            final_joints[trial], final_com[trial] = joints[slot], com[slot]
        if rest_exit is not None:
            still = (np.abs(com[:, 1]) < rest_exit.speed) & (
                np.abs(com[:, 0] - rest_exit.anchor_x) < rest_exit.distance
            )
            at_rest = np.where(still & env.alive & running, at_rest + 1, 0)
            done = np.flatnonzero(env.alive & running & (at_rest >= rest_steps))
            if done.size:
                env.end(done, "settled")
        ended = np.flatnonzero(running & ~env.alive)
        for slot in ended:
            trial = trial_of[slot]
            reason[trial], end_time[trial] = env.reason[slot], env.end_time[slot]
            final_activation[trial] = window.mean(slot)
        trial_of[ended] = -1
        if ended.size:
            obs = start(ended)
            if on_trials_ended is not None:
                on_trials_ended(int(ended.size))
    trajectories = [np.array(r) for r in rows]
    settle = np.array([settle_time(t[:, 0], t[:, 2]) for t in trajectories])
    sway = np.array([sway_amplitude(t[:, 0], t[:, 2]) for t in trajectories])
    return TrialBatch(
        initial_ankle=initial_ankle.copy(),
        initial_com=initial_com,
        reason=reason,
        end_time=end_time,
        final_joints=final_joints,
        final_com=final_com,
        settle_time=settle,
        final_sway=sway,
        final_activation=final_activation,
        trajectories=trajectories if keep_trajectories else None,
    )


@dataclass(frozen=True)
class TrialChunk:
    """One worker's share of a run: trials stepped on one refilling batched environment, with `run_trials`.

    The unit that every back end runs (a pool process or a Ray task); the plan of chunks depends only on the
    trials and the number of chunks, so a back end never changes which trials share a batch."""

    initial_ankle: np.ndarray  # (K, 2)
    n_envs: int
    keep_trajectories: bool
    seed: int
    rest_exit: RestExit | None
    full_history: bool
    stochastic: bool = False
    latency_ms: float | None = None

    def run(
        self,
        controller: Controller,
        muscles: MuscleParameters | None,
        on_trials_ended: Callable[[int], None] | None = None,
    ) -> TrialBatch:
        return run_trials(
            controller,
            self.initial_ankle,
            self.n_envs,
            muscles,
            self.keep_trajectories,
            self.seed,
            self.rest_exit,
            self.full_history,
            on_trials_ended,
            self.stochastic,
            self.latency_ms,
        )


def plan_chunks(
    initial_ankle: np.ndarray,
    chunks: int,
    n_envs: int,
    keep_trajectories: bool,
    seed: int,
    rest_exit: RestExit | None,
    full_history: bool,
    stochastic: bool = False,
    latency_ms: float | None = None,
) -> list[TrialChunk]:
    """The trials cut into `chunks` consecutive chunks of equal size (the last may be shorter); each chunk's
    seed is `seed` plus the index of its first trial.

    One chunk per worker: its batch refills throughout, so only the chunk's last trials run in a part-empty
    batch. (Chunks of 4 batches kept 66% of the batch slots busy on the 10,000-trial reference; one chunk
    per worker keeps 96%.)"""
    K = len(initial_ankle)
    size = max(1, -(-K // max(1, chunks)))
    return [
        TrialChunk(
            initial_ankle[i : i + size],
            n_envs,
            keep_trajectories,
            seed + i,
            rest_exit,
            full_history,
            stochastic,
            latency_ms,
        )
        for i in range(0, K, size)
    ]


class TrialBackend(Protocol):
    """Where a TrialRunner's chunks run: in this process, on a local process pool or on a Ray cluster."""

    width: int
    """Chunks a run is cut into (workers running at once); known after `open`."""

    def open(self, spec: str, controller: Controller, muscles: MuscleParameters | None) -> None:
        """Get ready to run trials of this controller (`spec` is where it was loaded from) and profile."""
        ...

    def map(self, chunks: list[TrialChunk], ended: Callable[[int], None]) -> list[TrialBatch]:
        """Run every chunk (`TrialChunk.run`); their batches in order. Calls `ended(trials ended so far)`
        from this thread every PROGRESS_POLL_S or so; an exception it raises stops the chunks still running
        and propagates (that is how a run is cancelled)."""
        ...

    def close(self) -> None: ...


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
    ):
        """rest_exit_s: end trials early after this long at rest (RestExit), anchored where this controller
        and profile come to rest from the target posture (one full trial, run on first use); no early exit
        when None or when that trial fails. backend: where the chunks run; None: `default_backend(workers)`.
        latency_ms: the body's sensorimotor latency (engine.sim.latency; a profile's), else the controller's."""
        self.spec, self.workers, self.n_envs = str(spec), workers, n_envs
        self.latency_ms = latency_ms
        self.muscles, self.rest_exit_s = muscles, rest_exit_s
        self.backend = backend
        self._open: TrialBackend | None = None
        self._local: Controller | None = None
        self._rest_exit: RestExit | None = None
        self._rest_probed = False

    def __enter__(self) -> TrialRunner:
        # Loaded here even for the pool: a pool whose initializer raises respawns its workers forever, so a
        # missing or unreadable controller must fail in this process, before any worker starts.
        self._local = load_controller(self.spec)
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
        """The controller the trials run (loaded on first use outside `with`): its env_config is their task."""
        if self._local is None:
            self._local = load_controller(self.spec)
        return self._local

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
