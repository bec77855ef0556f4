"""Per-muscle strength scales that put the model's isometric joint torques on the norms: the human reference.

Six actions, nine muscles a side: each action has one monoarticular agonist of its own (soleus, tibialis
anterior, vasti, biceps femoris short head, gluteus maximus, iliopsoas) and three biarticular muscles couple
pairs of actions (gastrocnemius: plantarflexion and knee flexion; rectus femoris: knee extension and hip
flexion; hamstrings: hip extension and knee flexion). The scales solve, in log space (so every scale is
positive), min ||log k - prior||^2 subject to each target action's torque matching its target (a heavily
weighted residual: the match is exact to well under 0.1%), where a muscle's prior is the mean log ratio
target / model torque of the actions it serves: a group scale, moved only as far as the coupling requires.
"""

from __future__ import annotations

from functools import cache

import numpy as np
from scipy.optimize import least_squares

from engine.sim.human.body import Body
from engine.sim.human.norms import action_norm, norms
from engine.sim.human.scaling import body_model, body_muscles
from engine.sim.human.strength import norm_postures, torque_contributions
from engine.sim.muscles import MuscleParameters

MATCH_WEIGHT = 1e4
"""Weight of the torque residuals (log target ratio) against the prior's (log scale deviations)."""


def group_prior(contributions: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """(M,) log scale per muscle: the mean of log(target / torque) over the rows (actions) it contributes to
    (contributions (A, M), targets (A,)); 0 for a muscle in none."""
    log_ratio = np.log(targets / contributions.sum(axis=1))
    serves = contributions > 0
    count = serves.sum(axis=0)
    return np.where(count > 0, (serves * log_ratio[:, None]).sum(axis=0) / np.maximum(count, 1), 0.0)


def solve_scales(contributions: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """(M,) positive scales k with contributions (A, M) @ k = targets (A,), closest to group_prior in log
    space. Muscles that contribute to no row keep 1 exactly."""
    prior = group_prior(contributions, targets)
    free = np.flatnonzero((contributions > 0).any(axis=0))
    C = contributions[:, free]

    def residuals(y: np.ndarray) -> np.ndarray:
        return np.concatenate([MATCH_WEIGHT * np.log(C @ np.exp(y) / targets), y - prior[free]])

    fit = least_squares(residuals, prior[free], xtol=1e-14, ftol=1e-14, gtol=1e-14)
    scales = np.ones(contributions.shape[1])
    scales[free] = np.exp(fit.x)
    return scales


@cache
def calibration_scales(body: Body) -> np.ndarray:
    """(9,) per-muscle (MUSCLE_NAMES) scales of the tables' peak forces that give `body` (scaled geometry and
    muscle lengths) the norms of its sex and size; the same on both sides. Read-only."""
    contributions = torque_contributions(body_model(body), body_muscles(body), norm_postures(body.sex))[0]
    targets = np.array([n.torque_nm(body) for n in norms(body.sex)])
    scales = solve_scales(contributions, targets)
    scales.setflags(write=False)
    return scales


def human_reference_muscles(body: Body) -> MuscleParameters:
    """The human model's healthy muscles for `body`: lengths scaled by height, peak forces calibrated."""
    return body_muscles(body).scaled(np.tile(calibration_scales(body), 2))


def norm_torques(body: Body) -> np.ndarray:
    """(6,) the norms (N m) of the body's sex and size, in ACTIONS order."""
    return np.array([action_norm(n.action, body.sex).torque_nm(body) for n in norms(body.sex)])
