"""Closed-loop trials of a controller from given initial ankle states, batched and on several cores.

The one place that runs a controller to the end of its episodes: evaluation, balance regions and the
paper's analyses all call `run_trials`.
"""

from __future__ import annotations

import multiprocessing as mp
from dataclasses import dataclass

import numpy as np

from engine.balance_env import TERMINATION_REASONS
from engine.controller import Controller, load_controller, make_env
from engine.muscles import MuscleParameters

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
    trajectories: list[np.ndarray] | None  # K arrays (T_k, 3): time, COM x, COM v at the control rate

    @property
    def success(self) -> np.ndarray:
        return self.reason == TERMINATION_REASONS.index("time_limit")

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
) -> TrialBatch:
    """Run one episode per row of initial_ankle (K, 2) with the controller, n_envs at a time."""
    initial_ankle = np.asarray(initial_ankle, dtype=float).reshape(-1, 2)
    parts = []
    for start in range(0, len(initial_ankle), n_envs):
        chunk = initial_ankle[start : start + n_envs]
        parts.append(_run_chunk(controller, chunk, muscles, keep_trajectories, seed + start))
    return TrialBatch.concatenate(parts)


def _run_chunk(
    controller: Controller,
    initial_ankle: np.ndarray,
    muscles: MuscleParameters | None,
    keep_trajectories: bool,
    seed: int,
) -> TrialBatch:
    k = len(initial_ankle)
    env = make_env(controller, k, seed=seed, muscles=muscles)
    obs = env.reset(initial_ankle=initial_ankle)
    com0 = env.com_state()
    rows = [np.column_stack([np.zeros(k), com0])]
    final_joints = env.joint_angles()
    final_com = com0.copy()
    while env.alive.any():
        live = env.alive.copy()
        obs, _, _, _, info = env.step(controller.targets(obs))
        com = env.com_state()
        rows.append(np.column_stack([info["time"], com]))
        final_joints[live] = env.joint_angles()[live]
        final_com[live] = com[live]
        rows[-1][~live] = np.nan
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


def _trials_worker(args: tuple) -> TrialBatch:
    import torch

    torch.set_num_threads(1)
    spec, initial_ankle, n_envs, muscles, keep, seed = args
    return run_trials(load_controller(spec), initial_ankle, n_envs, muscles, keep, seed)


def run_trials_parallel(
    spec: str,
    initial_ankle: np.ndarray,
    workers: int = 2,
    n_envs: int = 32,
    muscles: MuscleParameters | None = None,
    keep_trajectories: bool = False,
    seed: int = 0,
) -> TrialBatch:
    """run_trials over `workers` spawned processes; spec is a controller directory or 'baseline'."""
    initial_ankle = np.asarray(initial_ankle, dtype=float).reshape(-1, 2)
    if workers <= 1 or len(initial_ankle) <= n_envs:
        return _trials_worker((spec, initial_ankle, n_envs, muscles, keep_trajectories, seed))
    # Chunks of n_envs trials, dealt out so both processes finish at about the same time.
    chunks = [initial_ankle[i : i + n_envs] for i in range(0, len(initial_ankle), n_envs)]
    jobs = [(spec, c, n_envs, muscles, keep_trajectories, seed + i * n_envs) for i, c in enumerate(chunks)]
    with mp.get_context("spawn").Pool(workers) as pool:
        parts = pool.map(_trials_worker, jobs, chunksize=1)
    return TrialBatch.concatenate(parts)
