"""The support surface's prescribed motion: a platform translation of a given displacement in a given time.

Minimum jerk (Flash and Hogan 1985, J Neurosci 5:1688), from rest to rest:
    x(t) = D (10 s^3 - 15 s^4 + 6 s^5),  s = clip((t - onset) / T, 0, 1).
"""

from __future__ import annotations

import numpy as np

DEFAULT_DURATION_S = 0.3
"""s: the translation's default duration."""


def minimum_jerk(
    time: np.ndarray, displacement: np.ndarray, duration: np.ndarray, onset: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Position and velocity (N,) at time (N,) s of translations by displacement (N,) m in duration (N,) s
    starting at onset (N,) s; zero displacement stays at 0."""
    s = np.clip((time - onset) / duration, 0.0, 1.0)
    position = displacement * s**3 * (10.0 - 15.0 * s + 6.0 * s**2)
    velocity = displacement / duration * 30.0 * s**2 * (1.0 - s) ** 2
    return position, velocity


class SupportMotion:
    """Each environment's platform translation (N,): displacement (m, + forward), duration and onset (s)."""

    def __init__(self, n: int):
        self.displacement = np.zeros(n)
        self.duration = np.full(n, DEFAULT_DURATION_S)
        self.onset = np.zeros(n)

    def set(self, ids: np.ndarray, displacement: np.ndarray, duration: np.ndarray, onset: np.ndarray) -> None:
        self.displacement[ids], self.duration[ids], self.onset[ids] = displacement, duration, onset

    def state(self, time: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Position and velocity (N,) of every environment's platform at its time (N,) s."""
        return minimum_jerk(time, self.displacement, self.duration, self.onset)
