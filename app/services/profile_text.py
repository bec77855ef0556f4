"""Muscle profiles in words for clinicians: the muscle groups' names, the paper's conditions as presets, a
profile in a phrase and as rows of strengths."""

from __future__ import annotations

from engine.model.compiled import MUSCLE_NAMES
from engine.sim.profiles import MuscleProfile

MUSCLE_LABELS = {
    "hamstrings": "hamstrings",
    "bifemsh": "biceps femoris, short head",
    "glut_max": "gluteus maximus",
    "iliopsoas": "iliopsoas",
    "rect_fem": "rectus femoris",
    "vasti": "vasti",
    "gastroc": "gastrocnemius",
    "soleus": "soleus",
    "tib_ant": "tibialis anterior",
}
SIDE_LABELS = {"r": "right", "l": "left"}
TAU_FIELDS = {
    "tau_act_scale": "activation time constant (x healthy)",
    "tau_deact_scale": "deactivation time constant (x healthy)",
}
PRESETS: dict[str, tuple[str, MuscleProfile]] = {
    "healthy": ("healthy", MuscleProfile()),
    "weak30": ("all muscles 30% weaker", MuscleProfile(strength=0.7)),
    "left_weak30": ("left side 30% weaker", MuscleProfile(side_strength={"l": 0.7})),
    "left_hemiplegia": ("left side 0% (hemiplegia)", MuscleProfile(side_strength={"l": 0.0})),
    "slow50": ("activation and deactivation 50% slower", MuscleProfile(tau_act_scale=1.5, tau_deact_scale=1.5)),
}
"""The paper's patient conditions (trained/method1/profiles has the shipped regions of four of them)."""


def profile_rows_of(profile: MuscleProfile) -> list[tuple[str, float, float]]:
    """(muscle group, right, left) strengths of a profile, for display."""
    vector = profile.strength_vector()
    right, left = vector[: len(MUSCLE_NAMES)], vector[len(MUSCLE_NAMES) :]
    return [(MUSCLE_LABELS[m], float(r), float(l)) for m, r, l in zip(MUSCLE_NAMES, right, left, strict=True)]


def describe(profile: MuscleProfile) -> str:
    """A profile in a phrase: a preset's name when it is one, else what differs from healthy."""
    for label, preset in PRESETS.values():
        if preset.strength_vector().tolist() == profile.strength_vector().tolist() and (
            preset.tau_act_scale,
            preset.tau_deact_scale,
        ) == (profile.tau_act_scale, profile.tau_deact_scale):
            return label
    parts = []
    vector = profile.strength_vector()
    if len(set(vector.tolist())) == 1:
        parts.append(f"all muscles at {100 * vector[0]:.0f}% strength")
    else:
        weakest = min(vector)
        parts.append(f"strength {100 * weakest:.0f}% to {100 * max(vector):.0f}% by muscle")
    if profile.tau_act_scale != 1 or profile.tau_deact_scale != 1:
        parts.append(
            f"time constants x{profile.tau_act_scale:g} (activation), x{profile.tau_deact_scale:g} (deactivation)"
        )
    return "; ".join(parts)
