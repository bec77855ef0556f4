"""Start a larger controller from a smaller one's networks, so that training begins where the smaller one
ended: the conditioned controller (profile in the observation, targets per side) from the healthy method 1.

The widened networks compute exactly the smaller ones' targets and values at the start: the new observation
columns enter the first layers with zero weights, and the per-side action repeats the symmetric one for both
legs (its output rows and log-std copied). Training then learns what the new inputs and the freedom of each
side are worth.
"""

from __future__ import annotations

import numpy as np
import torch


def widen_actor_critic(
    state: dict[str, torch.Tensor], n_hidden: int, obs_dim: int, act_dim: int
) -> dict[str, torch.Tensor]:
    """An ActorCritic state_dict of observation size obs_dim and action size act_dim from a smaller one.

    state: the smaller network's (first layers (h, obs_small), last policy layer (act_small, h)); the extra
    observation columns are appended, and act_dim must equal act_small or be twice a symmetric 3.
    """
    out = dict(state)
    for net in ("policy", "value"):
        first = state[f"{net}.0.weight"]
        extra = obs_dim - first.shape[1]
        if extra < 0:
            raise ValueError(f"cannot narrow the observation from {first.shape[1]} to {obs_dim}")
        out[f"{net}.0.weight"] = torch.cat([first, first.new_zeros(first.shape[0], extra)], dim=1)
    last = f"policy.{2 * n_hidden}"
    small = state["log_std"].shape[0]
    if act_dim != small:
        if act_dim != 2 * small:
            raise ValueError(f"cannot widen an action of {small} to {act_dim}: only a symmetric one to both sides")
        out[f"{last}.weight"] = state[f"{last}.weight"].repeat(2, 1)
        out[f"{last}.bias"] = state[f"{last}.bias"].repeat(2)
        out["log_std"] = state["log_std"].repeat(2)
    return out


def widen_norm(state: dict, extra_mean: np.ndarray, extra_var: np.ndarray) -> dict:
    """A RunningNorm state_dict with the statistics of the appended observation columns: (k,) each."""
    return {
        **state,
        "mean": list(state["mean"]) + np.asarray(extra_mean, float).tolist(),
        "var": list(state["var"]) + np.asarray(extra_var, float).tolist(),
    }
