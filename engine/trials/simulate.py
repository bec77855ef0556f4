"""One trial of a controller from a chosen initial ankle state, written out as time series (CSV and an OpenSim
.mot); `balance page` draws its page from them."""

from __future__ import annotations

import csv
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from engine.control.controller import Controller
from engine.model.compiled import SIDED_MUSCLE_NAMES
from engine.sim.balance_env import TERMINATION_REASONS
from engine.sim.muscles import MuscleParameters
from engine.trials.episodes import run_trials
from engine.trials.opensim_mot import write_mot

JOINT_COLUMNS = ("pelvis_tilt", "hip_r", "knee_r", "ankle_r", "hip_l", "knee_l", "ankle_l")


@dataclass(frozen=True)
class Trial:
    time: np.ndarray  # (T,) s, one row per control step, the initial state first
    com: np.ndarray  # (T, 2) COM x relative to the mean ankle (m), COM x velocity (m/s)
    joints: np.ndarray  # (T, 7) rad, JOINT_COLUMNS
    activations: np.ndarray  # (T, 18)
    reason: str
    end_time: float
    controller: str


def run_trial(
    controller: Controller,
    ankle_angle: float,
    ankle_velocity: float,
    seconds: float,
    muscles: MuscleParameters | None = None,
) -> Trial:
    """One closed-loop trial of `seconds` (or until it ends early) from the given initial ankle state (rad, rad/s),
    with the healthy muscles or `muscles` (a subject profile's)."""
    timed = replace(controller, env_config=replace(controller.env_config, episode_seconds=seconds))
    initial = np.array([[ankle_angle, ankle_velocity]])
    batch = run_trials(timed, initial, n_envs=1, muscles=muscles, keep_trajectories=True, full_history=True)
    history = batch.trajectories[0]
    return Trial(
        time=history[:, 0],
        com=history[:, 1:3],
        joints=history[:, 3:10],
        activations=history[:, 10:],
        reason=TERMINATION_REASONS[int(batch.reason[0])],
        end_time=float(batch.end_time[0]),
        controller=controller.name,
    )


def write_trial(trial: Trial, out: Path) -> dict[str, Path]:
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "com": out / "com.csv",
        "joints": out / "joints.csv",
        "mot": out / "joints.mot",
        "activations": out / "activations.csv",
    }
    _write_csv(paths["com"], ["time_s", "com_x_m", "com_v_m_s"], trial.time, trial.com)
    _write_csv(paths["joints"], ["time_s", *(f"{j}_deg" for j in JOINT_COLUMNS)], trial.time, np.degrees(trial.joints))
    write_mot(paths["mot"], f"{trial.controller} trial", trial.time, trial.joints)
    _write_csv(paths["activations"], ["time_s", *SIDED_MUSCLE_NAMES], trial.time, trial.activations)
    return paths


def _write_csv(path: Path, header: list[str], time: np.ndarray, values: np.ndarray) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for t, row in zip(time, values, strict=True):
            w.writerow([f"{t:.5f}", *(f"{v:.6g}" for v in row)])
