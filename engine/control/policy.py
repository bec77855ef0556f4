"""The policy of a learned controller: the actor-critic networks, the running observation normaliser, and
PPOConfig, the settings the policy was built and trained with (saved with every controller)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated

import numpy as np
import torch
from annotated_types import Ge, Interval
from torch import nn


@dataclass(frozen=True)
class PPOConfig:
    """PPO hyper-parameters; defaults from the paper's Table 1 where it states them."""

    gamma: Annotated[float, Interval(gt=0, le=1)] = 0.99
    """Discount factor."""
    gae_lambda: Annotated[float, Interval(ge=0, le=1)] = 0.95
    """GAE lambda (not stated in the paper)."""
    learning_rate: Annotated[float, Interval(gt=0, le=1)] = 1e-4
    """Adam step size for both networks."""
    final_learning_rate: Annotated[float | None, Interval(ge=0, le=1)] = None
    """Adam step size at the run's last iteration, reached linearly from learning_rate over
    TrainConfig.iterations (CleanRL's annealing); None: learning_rate throughout."""
    minibatch_size: Annotated[int, Interval(ge=1, le=10**6)] = 128
    """Transitions per gradient step."""
    transitions_per_iteration: Annotated[int, Interval(ge=1, le=10**7)] = 2048
    """Policy transitions collected per iteration, over all environments."""
    epochs: Annotated[int, Interval(ge=1, le=1000)] = 10
    """Passes over each iteration's batch."""
    clip: Annotated[float, Interval(gt=0, le=1)] = 0.2
    """PPO probability-ratio clip."""
    value_coef: float = 0.5
    """Weight of the value loss."""
    entropy_coef: Annotated[float, Ge(0)] = 0.0
    """Weight of the entropy bonus."""
    min_std: Annotated[float | None, Interval(gt=0, le=2)] = None
    """Floor on the policy's action SD (units of the action scale), held after every Adam step; None: no
    floor. PPO shrinks the SD run after run until the deterministic policy drifts off (method 3's collapse);
    a floor keeps the exploration that training had when the policy was at its best."""
    max_grad_norm: float = 0.5
    """Gradient-norm clip."""
    hidden: tuple[int, ...] = (256, 256)
    """Hidden layer widths of the policy and of the value network."""
    initial_std: float = 0.5
    """Initial policy SD, in units of the action scale."""
    action_scale: float = 0.3
    """Radians of target-angle offset per unit action."""
    reward_scale: float = 0.1
    """Multiplier on the environment's reward before it enters the returns."""


def _mlp(n_in: int, hidden: tuple[int, ...], n_out: int, out_gain: float) -> nn.Sequential:
    layers: list[nn.Module] = []
    width = n_in
    for h in hidden:
        linear = nn.Linear(width, h)
        nn.init.orthogonal_(linear.weight, np.sqrt(2))
        nn.init.zeros_(linear.bias)
        layers += [linear, nn.Tanh()]
        width = h
    last = nn.Linear(width, n_out)
    nn.init.orthogonal_(last.weight, out_gain)
    nn.init.zeros_(last.bias)
    layers.append(last)
    return nn.Sequential(*layers)


class ActorCritic(nn.Module):
    """Gaussian policy mean(obs) with a learned state-independent log-std, and a value network."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...] = (256, 256), initial_std: float = 0.5):
        super().__init__()
        self.policy = _mlp(obs_dim, hidden, act_dim, 0.01)
        self.value = _mlp(obs_dim, hidden, 1, 1.0)
        self.log_std = nn.Parameter(torch.full((act_dim,), float(np.log(initial_std))))

    def hold_std_floor(self, min_std: float | None) -> None:
        """Raise any action SD below min_std to it (None: no floor)."""
        if min_std is not None:
            with torch.no_grad():
                self.log_std.clamp_(min=math.log(min_std))

    def distribution(self, obs: torch.Tensor) -> torch.distributions.Normal:
        return torch.distributions.Normal(self.policy(obs), self.log_std.exp().expand(obs.shape[0], -1))

    def act(self, obs: torch.Tensor, deterministic: bool = False) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """obs (N, obs_dim) normalised -> action (N, act_dim), log-prob (N,), value (N,)."""
        dist = self.distribution(obs)
        action = dist.mean if deterministic else dist.sample()
        return action, dist.log_prob(action).sum(-1), self.value(obs)[:, 0]


class RunningNorm:
    """Running mean and variance of observations (Chan et al.'s parallel update)."""

    def __init__(self, dim: int, clip: float = 10.0):
        self.mean = np.zeros(dim)
        self.var = np.ones(dim)
        self.count = 1e-4
        self.clip = clip

    def update(self, x: np.ndarray) -> None:
        """x (N, dim)."""
        n = x.shape[0]
        if n == 0:
            return
        delta = x.mean(axis=0) - self.mean
        total = self.count + n
        self.mean = self.mean + delta * n / total
        self.var = (self.var * self.count + x.var(axis=0) * n + delta**2 * self.count * n / total) / total
        self.count = total

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return np.clip((x - self.mean) / np.sqrt(self.var + 1e-8), -self.clip, self.clip)

    def state_dict(self) -> dict:
        return {"mean": self.mean.tolist(), "var": self.var.tolist(), "count": self.count, "clip": self.clip}

    @classmethod
    def from_state_dict(cls, state: dict) -> RunningNorm:
        norm = cls(len(state["mean"]), state["clip"])
        norm.mean, norm.var, norm.count = np.array(state["mean"]), np.array(state["var"]), float(state["count"])
        return norm
