"""SIMM interpolating cubic splines, as OpenSim's `SimmSpline` evaluates them.

SIMM uses the Forsythe-Malcolm-Moler construction: a cubic spline whose end conditions match the third
derivative of the cubic through the four end knots (parabolic ends for three knots, a line for two).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SimmSpline:
    """Piecewise cubic s(x) = y_i + b_i dx + c_i dx^2 + d_i dx^3 on knot interval i."""

    x: np.ndarray
    y: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray

    @classmethod
    def fit(cls, x: np.ndarray, y: np.ndarray) -> SimmSpline:
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        n = x.size
        if n < 2 or np.any(np.diff(x) <= 0):
            raise ValueError("spline knots must be at least two, strictly increasing")
        if n == 2:
            slope = (y[1] - y[0]) / (x[1] - x[0])
            zeros = np.zeros(2)
            return cls(x, y, np.full(2, slope), zeros, zeros)
        b, c, d = _fmm_coefficients(x, y)
        return cls(x, y, b, c, d)

    def __call__(self, q: np.ndarray | float) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        i = np.clip(np.searchsorted(self.x, q, side="right") - 1, 0, self.x.size - 1)
        dx = q - self.x[i]
        return self.y[i] + dx * (self.b[i] + dx * (self.c[i] + dx * self.d[i]))

    def derivative(self, q: np.ndarray | float) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        i = np.clip(np.searchsorted(self.x, q, side="right") - 1, 0, self.x.size - 1)
        dx = q - self.x[i]
        return self.b[i] + dx * (2.0 * self.c[i] + 3.0 * dx * self.d[i])


def _fmm_coefficients(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n = x.size
    h = np.diff(x)
    b = np.zeros(n)
    c = np.zeros(n)
    d = np.zeros(n)
    d[:-1] = h
    c[1] = (y[1] - y[0]) / h[0]
    for i in range(1, n - 1):
        b[i] = 2.0 * (h[i - 1] + h[i])
        c[i + 1] = (y[i + 1] - y[i]) / h[i]
        c[i] = c[i + 1] - c[i]
    b[0] = -h[0]
    b[-1] = -h[-1]
    c[0] = 0.0
    c[-1] = 0.0
    if n > 3:
        c[0] = c[2] / (x[3] - x[1]) - c[1] / (x[2] - x[0])
        c[-1] = c[-2] / (x[-1] - x[-3]) - c[-3] / (x[-2] - x[-4])
        c[0] = c[0] * h[0] ** 2 / (x[3] - x[0])
        c[-1] = -c[-1] * h[-1] ** 2 / (x[-1] - x[-4])
    for i in range(1, n):
        t = h[i - 1] / b[i - 1]
        b[i] -= t * h[i - 1]
        c[i] -= t * c[i - 1]
    c[-1] /= b[-1]
    for i in range(n - 2, -1, -1):
        c[i] = (c[i] - h[i] * c[i + 1]) / b[i]
    b[-1] = (y[-1] - y[-2]) / h[-1] + h[-1] * (c[-2] + 2.0 * c[-1])
    for i in range(n - 1):
        b[i] = (y[i + 1] - y[i]) / h[i] - h[i] * (c[i + 1] + 2.0 * c[i])
        d[i] = (c[i + 1] - c[i]) / h[i]
        c[i] *= 3.0
    c[-1] *= 3.0
    d[-1] = d[-2]
    return b, c, d
