"""`balance outcomes`: several controllers' trials on the same initial states, state by state.

A region's trials.csv (engine.region.run) holds one row a trial. With matched sampling (the same trial
count and seed) row i is the same initial state for every controller, so their outcomes compare state by
state: how many states every controller recovers, how many at least one does, how many one recovers and
another does not, and where the failures lie by their extrapolated COM (XcoM, Hof 2005) against the
linear inverted pendulum's heel and toe limits: a state whose XcoM is outside the base of support cannot be
recovered without a step in that model.
"""

from __future__ import annotations

from collections import Counter

import numpy as np

from engine.region.margins import HEEL_M, TOE_M, xcom

STATE_COLUMNS = ("initial_ankle_rad", "initial_ankle_velocity_rad_s")
"""The columns that identify a trial's initial state."""


def _same_states(trials: dict[str, dict[str, np.ndarray]]) -> None:
    (first, reference), *others = trials.items()
    for label, batch in others:
        same = len(batch["success"]) == len(reference["success"]) and all(
            np.array_equal(batch[c], reference[c]) for c in STATE_COLUMNS
        )
        if not same:
            raise ValueError(
                f"{label}: not the initial states of {first} ({len(batch['success'])} against "
                f"{len(reference['success'])} trials): compare regions of the same trial count and seed"
            )


def outcome_overlap(
    trials: dict[str, dict[str, np.ndarray]], omega: float, heel: float = HEEL_M, toe: float = TOE_M
) -> dict:
    """Outcomes of controllers (label: engine.region.run.read_trials_csv) on the same states, with omega
    (1/s) for the XcoM.

    Returns per controller its successes, the most forward XcoM of its failures and the most backward of
    its successes (m); the states every one and at least one recovers; those inside the LIP limits
    (heel <= XcoM <= toe); the XcoM range of the states; and for each ordered pair (a, b) the states a
    recovers and b does not, with their XcoM quartiles (min, 25%, 75%, max; m) and b's termination
    reasons on them. Raises ValueError when the trials are not of the same initial states."""
    if len(trials) < 2:
        raise ValueError("outcomes compare at least two controllers")
    _same_states(trials)
    first = next(iter(trials.values()))
    x = xcom(np.stack([first["com_x_m"], first["com_v_m_s"]], axis=-1), omega)
    success = {label: batch["success"] for label, batch in trials.items()}
    controllers = {}
    for label, ok in success.items():
        controllers[label] = {
            "successes": int(ok.sum()),
            "failure_xcom_max_m": float(x[~ok].max()) if (~ok).any() else None,
            "success_xcom_min_m": float(x[ok].min()) if ok.any() else None,
        }
    stacked = np.stack(list(success.values()))
    return {
        "trials": int(x.size),
        "omega_per_s": omega,
        "controllers": controllers,
        "recovered_by_all": int(stacked.all(axis=0).sum()),
        "recovered_by_any": int(stacked.any(axis=0).sum()),
        "inside_lip_limits": int(((x >= heel) & (x <= toe)).sum()),
        "lip_limits_m": {"heel": heel, "toe": toe},
        "xcom_range_m": [float(x.min()), float(x.max())],
        "recovered_by_a_not_b": [
            _a_not_b(a, b, success[a] & ~success[b], x, trials[b]["reason"]) for a in success for b in success if a != b
        ],
    }


def _a_not_b(a: str, b: str, states: np.ndarray, x: np.ndarray, b_reasons: np.ndarray) -> dict:
    quartiles = np.percentile(x[states], [0, 25, 75, 100]).tolist() if states.any() else None
    reasons = Counter(b_reasons[states].tolist())
    return {"a": a, "b": b, "states": int(states.sum()), "xcom_quartiles_m": quartiles, "b_ended_by": dict(reasons)}
