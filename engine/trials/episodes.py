"""Closed-loop trials of a controller from given initial ankle states, batched and on several cores.

The one place that runs a controller to the end of its episodes: evaluation, balance regions and the
paper's analyses all call `run_trials`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Protocol

import numpy as np

from engine.control.controller import Controller, LearnedController, make_env, with_subject
from engine.sim.balance_env import SUCCESS_REASONS
from engine.sim.human.body import Body
from engine.sim.muscles import MuscleParameters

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
    body: Body | None = None,
) -> TrialBatch:
    """Run one episode per row of initial_ankle (K, 2) with the controller on one batched environment.

    The batch stays full: an environment whose trial ends starts the next waiting trial at once, so the
    per-step cost of the batch is not spent on a few long trials at the end of each group.
    rest_exit: end trials early at rest (see RestExit); None runs every trial to the end.
    on_trials_ended(k) is called whenever k more trials have ended (progress).
    stochastic: a learned controller's actions are drawn from its policy's Gaussian (seeded by `seed`), as in
    training, instead of its mean.
    latency_ms: the sensorimotor latency of the body (engine.sim.latency) instead of the controller's config's.
    body: the human model scaled to this body (engine.sim.human) instead of the controller's config's body;
    `muscles` must then be this body's (engine.sim.human.subject.subject_muscles).
    """
    controller = with_subject(controller, body, latency_ms)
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
    body: Body | None = None
    """The subject's body (None: the controller's own): it travels with the chunk, since a worker rebuilds
    the controller from its spec."""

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
            self.body,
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
    body: Body | None = None,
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
            body,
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
