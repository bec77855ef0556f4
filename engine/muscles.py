"""Rigid-tendon Hill muscles (Eq. 1) and activation dynamics (Eqs. 2-3), vectorised over muscles and envs.

Shapes: every array is (..., n_muscles); a batch of N environments uses (N, 18).

Curves (normalised; fibre length l in optimal lengths, fibre velocity v in vmax optimal lengths per second,
positive when lengthening). They are chosen to keep the features that the .osim's Millard curves name:
- Active force-length: zero below 0.4441 and above 1.8123 (Millard's active domain); a steep linear
  ascending limb up to the transition length 0.73, then a parabola that leaves it with the shallow slope
  0.8616 and peaks at 1.0 at l = 1; a parabolic descending limb to zero at 1.8123. At 0.55 optimal length
  (GMAX and VAS standing) it gives 0.33 of peak force; MuJoCo's default curve gives none.
- Force-velocity: Hill's hyperbola (1 + v) / (1 - v / 0.25) when shortening (zero at v = -1, slope 5 at
  v = 0: Millard's isometric slope), 1 + 0.4 v / (v + 0.08) when lengthening (same slope, tending to
  Millard's eccentric limit 1.4).
- Passive force-length: exponential, zero at l = 1, one at l = 1.7 (strain 0.7), slope 2.86 there.
Pennation: constant-thickness, l_f sin(alpha) = l_opt sin(alpha_0), so with a rigid tendon
l_f = sqrt((L_mtu - l_slack)^2 + (l_opt sin alpha_0)^2) and cos(alpha) = (L_mtu - l_slack) / l_f.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from engine.model.compiled import MUSCLE_NAMES, SIDES
from engine.model.tables import load_tables

FL_MIN, FL_TRANSITION, FL_SHALLOW_SLOPE, FL_MAX = 0.4441, 0.73, 0.8616, 1.8123
FV_CURVATURE, FV_ECCENTRIC_MAX, FV_ECCENTRIC_SCALE = 0.25, 1.4, 0.08
FP_STRAIN_AT_ONE, FP_SHAPE = 0.7, 1.6


@dataclass(frozen=True)
class MuscleParameters:
    """Per-muscle constants (18,), right side then left, in the tendon order of the MJCF."""

    names: tuple[str, ...]
    max_force: np.ndarray  # N, already multiplied by the strength scale
    optimal_length: np.ndarray  # m
    tendon_slack: np.ndarray  # m
    pennation_optimal: np.ndarray  # rad
    max_velocity: np.ndarray  # optimal lengths / s
    tau_act: np.ndarray  # s, already multiplied by the time-constant scale
    tau_deact: np.ndarray  # s

    @classmethod
    def from_tables(cls) -> MuscleParameters:
        t = load_tables()
        ordered = [t.muscle(m) for _ in SIDES for m in MUSCLE_NAMES]
        col = lambda attr: np.array([getattr(m, attr) for m in ordered])  # noqa: E731
        return cls(
            names=tuple(f"{m}_{s}" for s in SIDES for m in MUSCLE_NAMES),
            max_force=col("max_isometric_force"),
            optimal_length=col("optimal_fiber_length"),
            tendon_slack=col("tendon_slack_length"),
            pennation_optimal=col("pennation_at_optimal"),
            max_velocity=col("max_contraction_velocity"),
            tau_act=col("activation_time_constant"),
            tau_deact=col("deactivation_time_constant"),
        )

    def scaled(
        self,
        strength: np.ndarray | float = 1.0,
        tau_act_scale: np.ndarray | float = 1.0,
        tau_deact_scale: np.ndarray | float = 1.0,
    ) -> MuscleParameters:
        """A patient: peak forces and time constants multiplied per muscle (scalars or (18,))."""
        return replace(
            self,
            max_force=self.max_force * np.asarray(strength, dtype=float),
            tau_act=self.tau_act * np.asarray(tau_act_scale, dtype=float),
            tau_deact=self.tau_deact * np.asarray(tau_deact_scale, dtype=float),
        )


def active_force_length(l: np.ndarray) -> np.ndarray:
    peak_knee = 1.0 - 0.5 * FL_SHALLOW_SLOPE * (1.0 - FL_TRANSITION)
    steep = peak_knee * (l - FL_MIN) / (FL_TRANSITION - FL_MIN)
    shallow = 1.0 - 0.5 * FL_SHALLOW_SLOPE / (1.0 - FL_TRANSITION) * (1.0 - l) ** 2
    descending = 1.0 - ((l - 1.0) / (FL_MAX - 1.0)) ** 2
    out = np.where(l < FL_TRANSITION, steep, np.where(l < 1.0, shallow, descending))
    return np.where((l > FL_MIN) & (l < FL_MAX), out, 0.0)


def force_velocity(v: np.ndarray) -> np.ndarray:
    v = np.maximum(v, -1.0)
    shortening = (1.0 + v) / (1.0 - v / FV_CURVATURE)
    vp = np.maximum(v, 0.0)
    lengthening = 1.0 + (FV_ECCENTRIC_MAX - 1.0) * vp / (vp + FV_ECCENTRIC_SCALE)
    return np.where(v < 0.0, shortening, lengthening)


def passive_force_length(l: np.ndarray) -> np.ndarray:
    strain = np.maximum(l - 1.0, 0.0)
    return np.expm1(FP_SHAPE * strain / FP_STRAIN_AT_ONE) / np.expm1(FP_SHAPE)


@dataclass(frozen=True)
class MuscleState:
    """Eq. 5 terms: F = gain * a + passive, with fibre kinematics for reporting. All (..., 18)."""

    gain: np.ndarray  # dF/da (N)
    passive: np.ndarray  # F(0) (N)
    fiber_length: np.ndarray  # normalised
    fiber_velocity: np.ndarray  # normalised by vmax
    cos_pennation: np.ndarray

    def force(self, activation: np.ndarray) -> np.ndarray:
        return self.gain * activation + self.passive


def muscle_state(p: MuscleParameters, mtu_length: np.ndarray, mtu_velocity: np.ndarray) -> MuscleState:
    """Eq. 1 split into its activation-proportional and passive parts, from tendon length and speed."""
    along = mtu_length - p.tendon_slack
    height = p.optimal_length * np.sin(p.pennation_optimal)
    fiber = np.sqrt(along**2 + height**2)
    cos_alpha = np.clip(along / fiber, 0.0, 1.0)
    l_norm = fiber / p.optimal_length
    v_norm = mtu_velocity * cos_alpha / (p.optimal_length * p.max_velocity)
    scale = p.max_force * cos_alpha
    return MuscleState(
        gain=scale * active_force_length(l_norm) * force_velocity(v_norm),
        passive=scale * passive_force_length(l_norm),
        fiber_length=l_norm,
        fiber_velocity=v_norm,
        cos_pennation=cos_alpha,
    )


def activation_step(p: MuscleParameters, activation: np.ndarray, excitation: np.ndarray, dt: float) -> np.ndarray:
    """Eqs. 2-3 over one step, exact for the step's time constant (stable for any dt), clamped to [0, 1]."""
    u = np.clip(excitation, 0.0, 1.0)
    a = np.clip(activation, 0.0, 1.0)
    rising = u > a
    tau = np.where(rising, p.tau_act * (0.5 + 1.5 * a), p.tau_deact / (0.5 + 1.5 * a))
    return np.clip(a + (u - a) * -np.expm1(-dt / tau), 0.0, 1.0)
