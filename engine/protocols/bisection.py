"""The largest value of a monotone pass/fail experiment that passes, by bisection (several points a round)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Threshold:
    """The bracket [passed, failed] the search ended with: `passed` passed, `failed` failed (None when even
    the upper end passed; `passed` is None when even the lower end failed)."""

    passed: float | None
    failed: float | None
    tolerance: float
    evaluations: int


def largest_passing(
    passes: Callable[[np.ndarray], np.ndarray],
    low: float,
    high: float,
    tolerance: float,
    points: int = 1,
) -> Threshold:
    """Bisect [low, high] for the largest value that passes, assuming that every value below a threshold
    passes and every one above fails. passes(values (k,)) -> (k,) bool runs k experiments at once (a batch):
    the ends first, then `points` evenly spaced values a round, until the bracket is within tolerance."""
    ends = np.asarray(passes(np.array([low, high])), dtype=bool)
    evaluations = 2
    if not ends[0]:
        return Threshold(None, low, tolerance, evaluations)
    if ends[1]:
        return Threshold(high, None, tolerance, evaluations)
    passed, failed = low, high
    while failed - passed > tolerance:
        values = np.linspace(passed, failed, points + 2)[1:-1]
        outcome = np.asarray(passes(values), dtype=bool)
        evaluations += values.size
        first_fail = int(np.argmin(outcome)) if not outcome.all() else values.size
        if first_fail > 0:
            passed = float(values[first_fail - 1])
        if first_fail < values.size:
            failed = float(values[first_fail])
    return Threshold(passed, failed, tolerance, evaluations)
