"""Closed-loop trials of a controller from given initial ankle states, batched and on several cores.

The one place that runs a controller to the end of its episodes: evaluation, balance regions and the
paper's analyses all call `run_trials`.
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from engine.balance_env import SUCCESS_REASONS
from engine.controller import Controller, load_controller, make_env
from engine.muscles import MuscleParameters
from engine.processes import die_with_parent, single_thread_torch

SETTLE_SPEED = 0.01  # m/s: a trial has settled once its COM speed stays below this for good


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
    trajectories: list[np.ndarray] | None
    """K arrays (T_k, 3) at the control rate: time, COM x, COM v; with full histories (T_k, 28): then the
    7 joint angles (rad, JOINT order of final_joints) and the 18 muscle activations."""

    @property
    def success(self) -> np.ndarray:
        return np.isin(self.reason, SUCCESS_REASONS)

    @staticmethod
    def concatenate(parts: list[TrialBatch]) -> TrialBatch:
        trajectories = None
        if all(p.trajectories is not None for p in parts):
            trajectories = [t for p in parts for t in p.trajectories]  # type: ignore[union-attr]
        arrays = {
            name: np.concatenate([getattr(p, name) for p in parts])
            for name in (
                "initial_ankle",
                "initial_com",
                "reason",
                "end_time",
                "final_joints",
                "final_com",
                "settle_time",
            )
        }
        return TrialBatch(**arrays, trajectories=trajectories)


def settle_time(time: np.ndarray, speed: np.ndarray, threshold: float = SETTLE_SPEED) -> float:
    """First time after which |speed| stays below threshold to the end; NaN if it is above at the end."""
    above = np.flatnonzero(np.abs(speed) >= threshold)
    if above.size == 0:
        return float(time[0])
    if above[-1] == len(speed) - 1:
        return float("nan")
    return float(time[above[-1] + 1])


def run_trials(
    controller: Controller,
    initial_ankle: np.ndarray,
    n_envs: int = 32,
    muscles: MuscleParameters | None = None,
    keep_trajectories: bool = False,
    seed: int = 0,
    rest_exit_s: float | None = None,
    full_history: bool = False,
) -> TrialBatch:
    """Run one episode per row of initial_ankle (K, 2) with the controller, n_envs at a time.

    rest_exit_s: when set, a trial whose COM speed stays under SETTLE_SPEED for this long ends early as
    `settled`, counted as a success: the controller is a time-invariant feedback law and the COM has come
    to rest near its attractor. The agreement of this rule with full 10-s trials is measured by
    `balance bench region` and reported in the README. None runs every trial to the end.
    """
    initial_ankle = np.asarray(initial_ankle, dtype=float).reshape(-1, 2)
    parts = []
    for start in range(0, len(initial_ankle), n_envs):
        chunk = initial_ankle[start : start + n_envs]
        parts.append(_run_chunk(controller, chunk, muscles, keep_trajectories, seed + start, rest_exit_s, full_history))
    return TrialBatch.concatenate(parts)


def _run_chunk(
    controller: Controller,
    initial_ankle: np.ndarray,
    muscles: MuscleParameters | None,
    keep_trajectories: bool,
    seed: int,
    rest_exit_s: float | None,
    full_history: bool = False,
) -> TrialBatch:
    k = len(initial_ankle)
    rest_steps = None if rest_exit_s is None else max(1, round(rest_exit_s * controller.env_config.control_hz))
    at_rest = np.zeros(k, dtype=int)
    env = make_env(controller, k, seed=seed, muscles=muscles)
    obs = env.reset(initial_ankle=initial_ankle)
    com0 = env.com_state()

    def row(time: np.ndarray, com: np.ndarray) -> np.ndarray:
        if full_history:
            return np.column_stack([time, com, env.joint_angles(), env.activation])
        return np.column_stack([time, com])

    rows = [row(np.zeros(k), com0)]
    final_joints = env.joint_angles()
    final_com = com0.copy()
    while env.alive.any():
        live = env.alive.copy()
        obs, _, _, _, info = env.step(controller.targets(obs))
        com = env.com_state()
        rows.append(row(info["time"], com))
        final_joints[live] = env.joint_angles()[live]
        final_com[live] = com[live]
        rows[-1][~live] = np.nan
        if rest_steps is not None:
            resting = np.abs(com[:, 1]) < SETTLE_SPEED
            at_rest = np.where(resting & env.alive, at_rest + 1, 0)
            done = np.flatnonzero(env.alive & (at_rest >= rest_steps))
            if done.size:
                env.end(done, "settled")
    series = np.stack(rows, axis=1)  # (k, T, 3), NaN after the end
    trajectories = [s[~np.isnan(s[:, 0])] for s in series]
    settle = np.array([settle_time(t[:, 0], t[:, 2]) for t in trajectories])
    return TrialBatch(
        initial_ankle=initial_ankle.copy(),
        initial_com=com0,
        reason=env.reason.copy(),
        end_time=env.end_time.copy(),
        final_joints=final_joints,
        final_com=final_com,
        settle_time=settle,
        trajectories=trajectories if keep_trajectories else None,
    )


_WORKER: dict = {}


def _init_worker(spec: str, muscles: MuscleParameters | None) -> None:
    die_with_parent()
    single_thread_torch()
    _WORKER["controller"] = load_controller(spec)
    _WORKER["muscles"] = muscles


def _run_in_worker(args: tuple) -> TrialBatch:
    initial_ankle, n_envs, keep, seed, rest_exit_s, full = args
    return run_trials(_WORKER["controller"], initial_ankle, n_envs, _WORKER["muscles"], keep, seed, rest_exit_s, full)


class TrialRunner:
    """Runs batches of trials of one controller (and muscle profile) on `workers` spawned processes.

    The processes load the controller once and stay up between calls (a boundary search calls it once
    per bisection round). Use as a context manager. This is the engine's executor interface: anything
    that can map `run` over chunks of initial states (a process pool here, a cluster later) fits it.
    """

    def __init__(
        self,
        spec: str,
        workers: int = 2,
        n_envs: int = 32,
        muscles: MuscleParameters | None = None,
        rest_exit_s: float | None = None,
    ):
        self.spec, self.workers, self.n_envs = str(spec), workers, n_envs
        self.muscles, self.rest_exit_s = muscles, rest_exit_s
        self._pool = None
        self._local = None

    def __enter__(self) -> TrialRunner:
        if self.workers > 1:
            self._pool = mp.get_context("spawn").Pool(self.workers, _init_worker, (self.spec, self.muscles))
        else:
            self._local = load_controller(self.spec)
        return self

    def __exit__(self, *exc) -> None:
        if self._pool is not None:
            self._pool.terminate()
            self._pool.join()
            self._pool = None

    def run(
        self,
        initial_ankle: np.ndarray,
        keep_trajectories: bool = False,
        seed: int = 0,
        progress: Callable[[int, int], None] | None = None,
        full_history: bool = False,
    ) -> TrialBatch:
        """One trial per row of initial_ankle (K, 2), results in the same order."""
        initial_ankle = np.asarray(initial_ankle, dtype=float).reshape(-1, 2)
        if self._pool is None:
            controller = self._local or load_controller(self.spec)
            return run_trials(
                controller, initial_ankle, self.n_envs, self.muscles, keep_trajectories, seed, self.rest_exit_s
            )
        # Chunks no larger than n_envs and at least one per worker, so both cores stay busy.
        size = max(1, min(self.n_envs, -(-len(initial_ankle) // self.workers)))
        chunks = [initial_ankle[i : i + size] for i in range(0, len(initial_ankle), size)]
        jobs = [
            (c, size, keep_trajectories, seed + i * size, self.rest_exit_s, full_history) for i, c in enumerate(chunks)
        ]
        parts = []
        done = 0
        for part in self._pool.imap(_run_in_worker, jobs, chunksize=1):
            parts.append(part)
            done += len(part.reason)
            if progress is not None:
                progress(done, len(initial_ankle))
        return TrialBatch.concatenate(parts)


def run_trials_parallel(
    spec: str,
    initial_ankle: np.ndarray,
    workers: int = 2,
    n_envs: int = 32,
    muscles: MuscleParameters | None = None,
    keep_trajectories: bool = False,
    seed: int = 0,
    rest_exit_s: float | None = None,
) -> TrialBatch:
    """One-off TrialRunner call; spec is a controller directory or 'baseline'."""
    with TrialRunner(spec, workers, n_envs, muscles, rest_exit_s) as runner:
        return runner.run(initial_ankle, keep_trajectories, seed)
