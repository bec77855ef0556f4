"""PPO for the control policy network (CPN): networks, advantage estimation, loss and update.

The defaults are the paper's Table 1 (discount 0.99, Adam 1e-4, minibatch 128, 2048 transitions an
iteration, 10 epochs, clip 0.2, 2x256 policy). Choices the paper leaves open, made here:
- GAE with lambda 0.95; a separate 2x256 value network (tanh), trained with the same optimiser.
- Observations normalised by running mean and variance (clipped at 10 SD), frozen within an iteration.
- Gaussian policy with a state-independent log-std (initial SD 0.5); the action a is unbounded and the
  environment's target angles are `target_posture + action_scale * a`, clipped to the joint ranges.
- No entropy bonus (coefficient 0 by default) and no floor on the SD (`min_std`, off by default);
  gradient-norm clipping 0.5 on each network; advantages normalised per minibatch. Rewards are
  multiplied by `reward_scale` (0.1) before learning so that returns are O(10) and the value network
  reaches them within a few iterations at Adam 1e-4.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from engine.control.policy import ActorCritic, PPOConfig


def learning_rate_at(ppo: PPOConfig, iteration: int, iterations: int) -> float:
    """Adam step size of iteration `iteration` (0-based) of a run of `iterations`: ppo.learning_rate, or with
    ppo.final_learning_rate a straight line from the one at the first iteration to the other at the last."""
    if ppo.final_learning_rate is None:
        return ppo.learning_rate
    fraction = min(1.0, iteration / max(1, iterations - 1))
    return ppo.learning_rate + fraction * (ppo.final_learning_rate - ppo.learning_rate)


def gae_advantages(
    rewards: np.ndarray,
    values: np.ndarray,
    next_values: np.ndarray,
    terminated: np.ndarray,
    ends: np.ndarray,
    gamma: float,
    lam: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Generalised advantage estimation over (T, N) arrays of one rollout.

    values[t] is V(s_t); next_values[t] is V(s_{t+1}) of the same episode (the bootstrap after a
    truncation, ignored after a true termination). terminated[t]: s_{t+1} is terminal (value 0);
    ends[t]: the episode ends at t (terminated or truncated), so the trace is cut there.
    Returns advantages and returns (advantage + value), both (T, N).
    """
    T = rewards.shape[0]
    advantages = np.zeros_like(rewards)
    running = np.zeros(rewards.shape[1:])
    for t in reversed(range(T)):
        bootstrap = np.where(terminated[t], 0.0, next_values[t])
        delta = rewards[t] + gamma * bootstrap - values[t]
        running = delta + gamma * lam * np.where(ends[t], 0.0, running)
        advantages[t] = running
    return advantages, advantages + values


def ppo_losses(
    model: ActorCritic,
    obs: torch.Tensor,
    actions: torch.Tensor,
    old_log_prob: torch.Tensor,
    advantages: torch.Tensor,
    returns: torch.Tensor,
    clip: float,
) -> dict[str, torch.Tensor]:
    """Clipped surrogate policy loss, value loss (0.5 MSE), entropy and approximate KL for one minibatch."""
    dist = model.distribution(obs)
    log_prob = dist.log_prob(actions).sum(-1)
    ratio = (log_prob - old_log_prob).exp()
    adv = (advantages - advantages.mean()) / (advantages.std() + 1e-8) if advantages.numel() > 1 else advantages
    policy_loss = -torch.min(ratio * adv, ratio.clamp(1 - clip, 1 + clip) * adv).mean()
    value_loss = 0.5 * (model.value(obs)[:, 0] - returns).pow(2).mean()
    entropy = dist.entropy().sum(-1).mean()
    approx_kl = ((ratio - 1) - (log_prob - old_log_prob)).mean()
    return {"policy": policy_loss, "value": value_loss, "entropy": entropy, "approx_kl": approx_kl}


def ppo_update(
    model: ActorCritic,
    optimiser: torch.optim.Optimizer,
    batch: dict[str, np.ndarray],
    config: PPOConfig,
    rng: np.random.Generator,
) -> dict[str, float]:
    """config.epochs passes of minibatch PPO over a flat batch (obs, actions, log_prob, advantages, returns).

    Returns the mean of each loss term over all minibatches.
    """
    tensors = {k: torch.as_tensor(v, dtype=torch.float32) for k, v in batch.items()}
    n = tensors["obs"].shape[0]
    sums: dict[str, float] = {}
    count = 0
    for _ in range(config.epochs):
        order = torch.as_tensor(rng.permutation(n))
        for start in range(0, n, config.minibatch_size):
            idx = order[start : start + config.minibatch_size]
            losses = ppo_losses(
                model,
                tensors["obs"][idx],
                tensors["actions"][idx],
                tensors["log_prob"][idx],
                tensors["advantages"][idx],
                tensors["returns"][idx],
                config.clip,
            )
            loss = losses["policy"] + config.value_coef * losses["value"] - config.entropy_coef * losses["entropy"]
            optimiser.zero_grad()
            loss.backward()
            # Each network is clipped on its own so that a large value gradient cannot shrink the policy's.
            nn.utils.clip_grad_norm_([*model.policy.parameters(), model.log_std], config.max_grad_norm)
            nn.utils.clip_grad_norm_(model.value.parameters(), config.max_grad_norm)
            optimiser.step()
            model.hold_std_floor(config.min_std)
            for k, v in losses.items():
                sums[k] = sums.get(k, 0.0) + v.item()
            count += 1
    return {k: v / max(count, 1) for k, v in sums.items()}
