"""The training run's settings and PPO's, apart from the trainer (which imports torch): the service reads
their defaults, ranges and descriptions for its API, and `balance train` makes its flags of them."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Literal

from annotated_types import Ge, Gt, Interval

from engine.options import SEED_MAX
from engine.sim.rsi import REFERENCE_ANKLE_RAD, InitialStateDistribution, method_distribution


@dataclass(frozen=True)
class TrainConfig:
    """Everything about a training run except the PPO hyper-parameters and the task."""

    method: Annotated[int, Interval(ge=1, le=3)] = 1
    """Training method of section 2.2: 1, 2 or 3 (curriculum)."""
    iterations: Annotated[int, Interval(ge=1, le=10**6)] = 3000
    """PPO iterations to run (in total, counting those before a resume)."""
    workers: Annotated[int, Interval(ge=1, le=64)] = 2
    """Rollout processes."""
    envs_per_worker: Annotated[int, Interval(ge=1, le=1024)] = 16
    """Environments each worker steps together."""
    seed: Annotated[int, Interval(ge=0, le=SEED_MAX)] = 0
    """Seeds the networks, the workers' initial states and the minibatch order."""
    angle_mean: float = REFERENCE_ANKLE_RAD
    """Initial ankle angle mean (rad)."""
    angle_sd: Annotated[float, Ge(0)] = 0.1
    """Initial ankle angle SD (rad)."""
    velocity_sd: Annotated[float, Ge(0)] = 0.1
    """Initial ankle velocity SD (rad/s) of method 2."""
    velocity_slope: float | None = None
    """s of method 2 (1/s); None: -omega of the model."""
    curriculum_switch: Annotated[int, Interval(ge=0, le=10**6)] = 1000
    """Method 3: iteration at which training moves from method 1 to method 2 (from the best networks)."""
    mcn_pretrain_transitions: Annotated[int, Interval(ge=1, le=10**7)] = 16384
    """Control steps of exact-solver rollouts whose Eq. 7 tuples pre-train the MCN."""
    mcn_pretrain_steps: Annotated[int, Interval(ge=0, le=10**6)] = 4000
    """Adam steps of MCN pre-training."""
    mcn_pretrain_learning_rate: Annotated[float, Gt(0)] = 1e-3
    """Adam step size during pre-training."""
    mcn_learning_rate: Annotated[float, Gt(0)] = 1e-4
    """Adam step size of the MCN updates during PPO."""
    mcn_steps_per_iteration: Annotated[int, Ge(0)] = 48
    """MCN Adam steps per PPO iteration (MASS: about 48)."""
    mcn_minibatch: Annotated[int, Ge(1)] = 128
    """Tuples per MCN step."""
    mcn_buffer: Annotated[int, Ge(1)] = 200_000
    """Tuples kept for MCN training."""
    mcn_mirror: bool = True
    """Mirror (right and left swapped) the second half of every MCN minibatch, pre-training included."""
    checkpoint_every: Annotated[int, Interval(ge=1, le=10**5)] = 10
    """Iterations between checkpoints."""
    best_window: Annotated[int, Ge(1)] = 20
    """Iterations over which the success fraction that selects the best networks is averaged."""
    validate_every: Annotated[int, Interval(ge=0, le=10**5)] = 0
    """Iterations between validations of the deterministic policy on held-out method-2 test states
    (engine.learn.validation), which then select the best networks; 0: the training success window does."""
    validation_trials: Annotated[int, Interval(ge=1, le=10**5)] = 200
    """Method-2 test states a validation runs on each validation profile."""
    validation_seed: Annotated[int, Interval(ge=1, le=SEED_MAX)] = 1
    """Seed of the validation states; never 0, the seed of `balance evaluate` and of the shipped regions."""
    validation_score: Literal["mean", "worst"] = "mean"
    """What the validation keeps the best of over its profiles: their mean success, or the worst profile's
    (for a controller that must hold up on every profile)."""
    init_std: Annotated[float | None, Interval(gt=0, le=2)] = None
    """With init_from: the policy's action SD (scaled targets) to restart from; None keeps the loaded
    controller's own. A fine-tune that must find a new way to stand needs a fresh run's exploration."""
    policy_average: Annotated[float, Interval(ge=0, lt=1)] = 0.0
    """Decay per iteration of an exponential moving average of the policy's weights, taken after every PPO
    update; the averaged networks are the ones validated, kept and shipped (the rollouts still run the
    current ones). 0: no averaging. Smooths out the iteration-to-iteration swings of the deterministic
    policy that PPO's steps leave; 0.9 averages over about the last 10 iterations."""
    patient_profiles: bool = False
    """Train one controller over patients: every episode draws its muscles from an
    engine.sim.profiles.ProfileDistribution, the CPN observes the profile and sets each side's targets."""

    def distribution(self, phase: int) -> InitialStateDistribution:
        return method_distribution(
            self.method, phase, self.angle_mean, self.angle_sd, self.velocity_sd, self.velocity_slope
        )
