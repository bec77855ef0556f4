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
    state: dict[str, torch.Tensor], n_hidden: int, obs_dim: int, act_dim: int, columns: np.ndarray | None = None
) -> dict[str, torch.Tensor]:
    """An ActorCritic state_dict of observation size obs_dim and action size act_dim from a smaller one.

    state: the smaller network's (first layers (h, obs_small), last policy layer (act_small, h)). columns
    (obs_dim,): the old column each new one is, -1 for a new one, whose weights start at zero (default: the
    old columns first, new ones appended; layout_columns maps two observation layouts). act_dim must equal
    act_small or be twice a symmetric 3.
    """
    out = dict(state)
    for net in ("policy", "value"):
        first = state[f"{net}.0.weight"]
        source = appended_columns(first.shape[1], obs_dim) if columns is None else np.asarray(columns)
        widened = first.new_zeros(first.shape[0], obs_dim)
        kept = np.flatnonzero(source >= 0)
        widened[:, kept] = first[:, source[kept]]
        out[f"{net}.0.weight"] = widened
    last = f"policy.{2 * n_hidden}"
    small = state["log_std"].shape[0]
    if act_dim != small:
        if act_dim != 2 * small:
            raise ValueError(f"cannot widen an action of {small} to {act_dim}: only a symmetric one to both sides")
        out[f"{last}.weight"] = state[f"{last}.weight"].repeat(2, 1)
        out[f"{last}.bias"] = state[f"{last}.bias"].repeat(2)
        out["log_std"] = state["log_std"].repeat(2)
    return out


def appended_columns(old_dim: int, new_dim: int) -> np.ndarray:
    """(new_dim,) the old column each new one is (-1: none): the old columns first, new ones appended."""
    if new_dim < old_dim:
        raise ValueError(f"cannot narrow the observation from {old_dim} to {new_dim}")
    return np.concatenate([np.arange(old_dim), np.full(new_dim - old_dim, -1)])


def layout_columns(old: tuple[tuple[str, int], ...], new: tuple[tuple[str, int], ...]) -> tuple[np.ndarray, np.ndarray]:
    """Where each new observation column comes from, between two observation layouts
    (engine.sim.config.observation_layout): (new_dim,) the old column of the same block (-1: a block the old
    observation lacks), and (new_dim,) the old column whose statistics it takes (a stacked past body state
    "bodyK" takes the newest one's, "body0"; -1: none)."""
    starts, start = {}, 0
    for name, size in old:
        starts[name], start = (start, size), start + size
    weights, statistics = [], []
    for name, size in new:
        if name in starts and starts[name][1] == size:
            columns = list(range(starts[name][0], starts[name][0] + size))
            weights += columns
            statistics += columns
            continue
        weights += [-1] * size
        twin = starts.get("body0") if name.startswith("body") else None
        statistics += list(range(twin[0], twin[0] + size)) if twin and twin[1] == size else [-1] * size
    return np.array(weights), np.array(statistics)


def widen_norm_columns(state: dict, statistics: np.ndarray, new_mean: np.ndarray, new_var: np.ndarray) -> dict:
    """A RunningNorm state_dict over new columns: each takes the old column `statistics` names, or where that
    is -1 its entry of new_mean and new_var ((new_dim,) each)."""
    old_mean, old_var = np.asarray(state["mean"], float), np.asarray(state["var"], float)
    kept = statistics >= 0
    mean, var = np.array(new_mean, float), np.array(new_var, float)
    mean[kept], var[kept] = old_mean[statistics[kept]], old_var[statistics[kept]]
    return {**state, "mean": mean.tolist(), "var": var.tolist()}
