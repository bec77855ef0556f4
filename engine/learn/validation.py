"""Held-out validation of a training's deterministic policy, which selects the networks it ships.

The training success (stochastic policy, training initial states, reference state initialisation) and the
test success (deterministic policy, method-2 test states) can part: method 3's second stage kept 0.62-0.70
training success while its deterministic policy lost the recoveries from the largest forward leans. With
validation on, every few iterations the current networks run `trials` method-2 test states drawn with
`seed` (the evaluation's seed is 0: keep them apart) on each validation profile, as `balance region` runs
them, and the networks with the best mean (or worst-profile) success are kept.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from engine.control.controller import load_controller
from engine.region.run import REST_EXIT_S
from engine.sim.human.subject import human_muscles
from engine.sim.profiles import MuscleProfile
from engine.trials.evaluate import sample_initial_states
from engine.trials.local import WarmPool
from engine.trials.runner import TrialRunner


@dataclass(frozen=True)
class ValidationSet:
    """What a validation runs: the same states on every profile, each profile's success reported by label."""

    trials: int
    seed: int
    profiles: tuple[tuple[str, MuscleProfile], ...]
    """(label, profile) pairs; a healthy profile runs the model's own muscles."""

    def initial_states(self) -> np.ndarray:
        """(trials, 2) ankle angle and velocity."""
        return sample_initial_states(self.trials, self.seed)


class Validator:
    """Runs a ValidationSet on a saved controller through processes kept up between validations."""

    def __init__(self, validation: ValidationSet, workers: int) -> None:
        self.validation = validation
        self.pool = WarmPool(workers)
        self._initial = validation.initial_states()

    def success(self, controller: Path) -> dict[str, float]:
        """Success fraction on each profile, by label; their mean under "mean", their minimum under "worst"."""
        result = {}
        body = load_controller(controller).env_config.body
        for label, profile in self.validation.profiles:
            muscles = profile.patient_muscles() if body is None else human_muscles(body, profile)[0]
            with TrialRunner(
                str(controller),
                muscles=muscles,
                rest_exit_s=REST_EXIT_S,
                backend=self.pool,
                latency_ms=profile.latency_ms,
            ) as runner:
                batch = runner.run(self._initial, seed=self.validation.seed)
            result[label] = float(np.mean(batch.success))
        each = list(result.values())
        result["mean"], result["worst"] = float(np.mean(each)), float(np.min(each))
        return result

    def close(self) -> None:
        self.pool.shutdown()
