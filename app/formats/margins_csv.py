"""Margins as CSV: one row per state, full float precision, so that the file reads back as a trajectory."""

from __future__ import annotations

import numpy as np

from app.core.errors import InputError
from engine.region.margins import RegionMargin, state_margins

COLUMNS = ("com_x_m", "com_v_m_s", "recoverable", "margin_m", "xcom_m", "mos_toe_m", "mos_heel_m", "inside_lip")
"""After time_s (trajectories only). recoverable and inside_lip are 1 or 0; the rest in m or m/s."""


def margins_csv(region: RegionMargin, states: np.ndarray, time: np.ndarray | None) -> str:
    """states (N, 2) and time (N,) or None as CSV text; its time_s, com_x_m, com_v_m_s columns are the ones
    the margins endpoint (and `balance simulate`'s com.csv) use, so the file can be sent back as it is."""
    check_finite(states, np.zeros(len(states)))
    result = state_margins(region, states)
    check_finite(states, result["margin_m"])
    columns = [states[:, 0], states[:, 1], result["recoverable"].astype(int)]
    columns += [result[k] for k in ("margin_m", "xcom_m", "mos_toe_m", "mos_heel_m")]
    columns.append(result["inside_lip"].astype(int))
    header = list(COLUMNS)
    if time is not None:
        columns.insert(0, np.asarray(time, dtype=float))
        header.insert(0, "time_s")
    lines = [",".join(header)]
    lines.extend(",".join(map(str, row)) for row in zip(*(c.tolist() for c in columns), strict=True))
    return "\n".join(lines) + "\n"


def check_finite(states: np.ndarray, margin: np.ndarray) -> None:
    """A margins file holds finite numbers only: states that are not finite, or a region (an empty BR) that
    gives no finite margin, are refused (422) rather than written as nan or -inf."""
    bad = ~(np.isfinite(states).all(axis=1) & np.isfinite(margin))
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise InputError(
            "states", f"{int(bad.sum())} state(s) have no finite margin (the first: row {k + 1})", "finite numbers"
        )
