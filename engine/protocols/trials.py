"""Running a protocol's trials: one environment per trial, a controller to the end of a fixed trial length."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from engine.control.controller import Controller, with_subject
from engine.sim.balance_env import TERMINATION_REASONS, BatchedBalanceEnv
from engine.sim.human.body import Body
from engine.sim.muscles import MuscleParameters

RECOVERED = TERMINATION_REASONS.index("time_limit")


def protocol_controller(
    controller: Controller, seconds: float, latency_ms: float | None, body: Body | None = None, **config
) -> Controller:
    """The controller on a task of `seconds` per trial (and the subject's latency and body, None: the
    controller's own, and other EnvConfig fields). `muscles` given to a protocol must be that body's
    (engine.sim.human.subject.subject_muscles)."""
    controller = with_subject(controller, body, latency_ms)
    env_config = replace(controller.env_config, episode_seconds=seconds, **config)
    return replace(controller, env_config=env_config)  # type: ignore[type-var]


def protocol_env(controller: Controller, n: int, muscles: MuscleParameters | None) -> BatchedBalanceEnv:
    return BatchedBalanceEnv(n, controller.env_config, controller.coordinator(), muscles, seed=0)


def hold_muscles(env: BatchedBalanceEnv, activation: np.ndarray) -> None:
    """Start every environment's muscles at these activations (N, 18), not at the first excitations."""
    env.start_unexpectedly(np.arange(env.n_envs), activation)


def run_to_end(env: BatchedBalanceEnv, controller: Controller) -> np.ndarray:
    """Step every (reset) environment with the controller until each ends; (N,) whether each recovered: it
    reached the trial length with no fall, foot slide or lift."""
    obs = env.observation()
    while env.alive.any():
        obs, *_ = env.step(controller.targets(obs))
    return env.reason == RECOVERED
