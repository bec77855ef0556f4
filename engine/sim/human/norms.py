"""Young-adult maximum isometric joint torques by sex, scaled to the body, each with its posture and source.

Source of every norm: Anderson, Madigan and Nussbaum 2007, "Maximum voluntary joint torque as a function of
joint angle and angular velocity: model development and application to the lower limb", J Biomech 40(14):
3105-3113, Table 3, young adults (18-25 y), read as transcribed in RBDL's muscle addon
(rbdl/rbdl, addons/muscle/Millard2016TorqueMuscle.cc, Anderson2007Table3Mean, which scales c1 by
height x mass x 9.81 exactly as here). Per joint action and sex:
- c1: the peak active isometric torque over body weight x height (N m per N m), so that a norm scales with
  the body as torque = c1 x mass x g x height (N m/kg = c1 g height);
- c3: the joint angle (rad) of that peak, anatomical: hip and knee flexion, ankle dorsiflexion positive;
- c2: the width of the active torque-angle curve, torque = c1 x cos(c2 (angle - c3)) x body weight x height
  (their Eq. 1 at zero velocity).
Each norm's posture puts its own joint at c3; the other joints' angles are this module's choice (the text
read gave none), stated in POSTURE_NOTES. docs/human-model.md sets the norms beside other sources.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from engine.sim.human.body import Body, Sex

ANDERSON_GRAVITY = 9.81
"""The g of Anderson et al.'s normalisation (RBDL's comment: it must stay 9.81 whatever the model's gravity)."""

ACTIONS = (
    "ankle_plantarflexion",
    "ankle_dorsiflexion",
    "knee_extension",
    "knee_flexion",
    "hip_extension",
    "hip_flexion",
)
"""The joint actions, in the order of every (..., 6) array here."""

SOURCE = (
    "Anderson, Madigan & Nussbaum 2007, J Biomech 40(14):3105-3113, Table 3 (young adults 18-25 y; c1 = peak "
    "isometric torque / (body weight x height), c3 = its joint angle), as transcribed in RBDL "
    "addons/muscle/Millard2016TorqueMuscle.cc (Anderson2007Table3Mean)"
)

# (c1, c2, c3 in rad) per action, (male, female): Table 3's young-adult rows.
_TABLE3_YOUNG: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "hip_extension": ((0.161, 0.958, 0.932), (0.181, 0.697, 1.242)),
    "hip_flexion": ((0.113, 0.738, -0.214), (0.127, 0.650, -0.350)),
    "knee_extension": ((0.163, 1.258, 1.133), (0.159, 1.187, 1.274)),
    "knee_flexion": ((0.087, 0.869, 0.522), (0.080, 0.873, 0.635)),
    "ankle_plantarflexion": ((0.095, 1.391, 0.408), (0.104, 1.399, 0.424)),
    "ankle_dorsiflexion": ((0.033, 1.510, -0.187), (0.027, 1.079, -0.302)),
}

SEATED_HIP_DEG = 90.0
"""Hip flexion (deg) of the knee norms' posture: seated, as a knee dynamometer is used (this module's choice)."""

POSTURE_NOTES = {
    "ankle": "ankle at the norm's peak angle; knee extended (0 deg) and hip at 0 deg (leg straight)",
    "knee": f"knee at the norm's peak angle; seated, hip flexed {SEATED_HIP_DEG:g} deg; ankle 0 deg",
    "hip": "hip at the norm's peak angle; knee extended (0 deg), ankle 0 deg (leg straight)",
}
"""The postures of the norms: the joint's own angle is Anderson et al.'s c3; the rest is chosen here."""


@dataclass(frozen=True)
class ActionNorm:
    """One joint action's norm for one sex."""

    action: str
    sex: Sex
    torque_per_weight_height: float  # c1 (N m / (N m))
    peak_angle_deg: float  # c3, anatomical: hip and knee flexion, ankle dorsiflexion positive
    angle_width: float  # c2 (1/rad)

    @property
    def joint(self) -> str:
        return self.action.split("_")[0]

    def torque_nm(self, body: Body) -> float:
        """The norm for this body (N m): c1 x mass x g x height."""
        return self.torque_per_weight_height * body.mass_kg * ANDERSON_GRAVITY * body.height_m

    def torque_at_nm(self, body: Body, angle_deg: float) -> float:
        """The norm's active isometric torque (N m) at another angle of its joint (deg, anatomical as c3)."""
        return self.torque_nm(body) * math.cos(self.angle_width * math.radians(angle_deg - self.peak_angle_deg))

    def nm_per_kg(self, body: Body) -> float:
        """The norm over body mass (N m/kg) at this body's height."""
        return self.torque_per_weight_height * ANDERSON_GRAVITY * body.height_m

    def posture_deg(self) -> tuple[float, float, float]:
        """(hip_flexion, knee_angle, ankle_angle) of the model (deg, its signs: knee < 0 is flexion, ankle > 0
        dorsiflexion) at which the norm applies."""
        angle = self.peak_angle_deg
        if self.joint == "ankle":
            return (0.0, 0.0, angle)
        if self.joint == "knee":
            return (SEATED_HIP_DEG, -angle, 0.0)
        return (angle, 0.0, 0.0)

    def posture(self) -> str:
        return POSTURE_NOTES[self.joint]


def action_norm(action: str, sex: Sex) -> ActionNorm:
    """The norm of one joint action for one sex."""
    if action not in _TABLE3_YOUNG:
        raise ValueError(f"unknown joint action {action!r}: allowed {', '.join(ACTIONS)}")
    c1, c2, c3 = _TABLE3_YOUNG[action][0 if sex == "male" else 1]
    return ActionNorm(action, sex, c1, round(math.degrees(c3), 2), c2)


def norms(sex: Sex) -> tuple[ActionNorm, ...]:
    """The six norms of a sex, in ACTIONS order."""
    return tuple(action_norm(a, sex) for a in ACTIONS)
