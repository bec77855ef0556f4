"""Strength in newton-metres: the model's isometric torques, their calibration to the norms, measured inputs."""

import numpy as np
import pytest
from pydantic import ValidationError

from engine.model.compiled import MUSCLE_NAMES, load_model
from engine.sim.human.body import PAPER_BODY, Body
from engine.sim.human.calibration import calibration_scales, human_reference_muscles, norm_torques
from engine.sim.human.norms import ACTIONS, action_norm
from engine.sim.human.scaling import body_model, body_muscles
from engine.sim.human.strength import JOINT_ACTIONS, isometric_torques, torque_contributions
from engine.sim.human.subject import human_muscles
from engine.sim.muscles import MuscleParameters
from engine.sim.profiles import MuscleProfile

BODIES = [PAPER_BODY, Body(sex="female"), Body(1.62, 64.0, "female"), Body(1.95, 100.0)]
PF, DF, KF = (ACTIONS.index(a) for a in ("ankle_plantarflexion", "ankle_dorsiflexion", "knee_flexion"))


def _torques(body: Body, profile: MuscleProfile | None = None) -> np.ndarray:
    return isometric_torques(body_model(body), human_muscles(body, profile)[0], body.sex)


def test_paper_model_standing_ankle_torques_are_the_issues():
    """Eq. 1 at full activation, standing pose: 324 N m plantarflexion, 122 N m dorsiflexion a leg."""
    torque = torque_contributions(load_model(), MuscleParameters.from_tables(), np.zeros((6, 3))).sum(-1)
    assert torque[:, PF] == pytest.approx([323.1, 323.1], abs=0.5)
    assert torque[:, DF] == pytest.approx([122.8, 122.8], abs=0.5)


def test_norms_scale_with_weight_times_height():
    norm = action_norm("ankle_plantarflexion", "male")
    assert norm.torque_nm(PAPER_BODY) == pytest.approx(0.095 * 75.1646 * 9.81 * 1.80)
    assert norm.torque_nm(Body(1.62, 64.0)) / norm.torque_nm(PAPER_BODY) == pytest.approx(64 * 1.62 / (75.1646 * 1.8))


def test_agonists_pull_the_actions_way_at_the_norms_postures():
    c = torque_contributions(load_model(), MuscleParameters.from_tables(), np.array([n for n in _postures()]))
    for a, name in enumerate(ACTIONS):
        agonists = [MUSCLE_NAMES.index(m) for m in JOINT_ACTIONS[name].agonists]
        assert (c[:, a, agonists] > 0).all(), name


def _postures():
    return [action_norm(a, "male").posture_deg() for a in ACTIONS]


@pytest.mark.parametrize("body", BODIES)
def test_calibrated_reference_is_within_10_percent_of_every_norm(body):
    ratio = _torques(body) / norm_torques(body)
    assert np.allclose(ratio, 1.0, atol=1e-3)  # target: within 10%; the solve meets it to 0.1%
    assert np.array_equal(ratio[0], ratio[1])  # both legs alike


STANDING_ANKLE_DEG = (0.0, 5.6, 9.5, 15.0, 23.4)
"""Ankle dorsiflexion from upright through the standing posture's 5.6 deg to a lean's and the norm's peak."""


def _plantarflexion_at(body: Body, muscles: MuscleParameters, ankle_deg: float) -> float:
    return float(torque_contributions(body_model(body), muscles, np.tile([0.0, 0.0, ankle_deg], (6, 1)))[0, PF].sum())


@pytest.mark.parametrize("body", [PAPER_BODY, Body(1.62, 64.0, "female")])
def test_plantarflexion_follows_the_norms_torque_angle_curve_over_standing_angles(body):
    """The loaded triceps surae tendons put the calibrated plantarflexion torque within 15% of Anderson et al.'s
    curve from 0 to 23.4 deg of dorsiflexion (11.2% for the man, 14.0% for the woman); with slack tendons its
    torque at a lean's 9.5 deg is 1.5 times its torque at the norm's peak, where people's is 0.94 of it."""
    norm = action_norm("ankle_plantarflexion", body.sex)
    reference = human_reference_muscles(body)
    loaded = [_plantarflexion_at(body, reference, a) / norm.torque_at_nm(body, a) for a in STANDING_ANKLE_DEG]
    assert np.allclose(loaded, 1.0, atol=0.15), loaded
    people = norm.torque_at_nm(body, 9.5) / norm.torque_at_nm(body, 23.4)
    slack = body_muscles(body)
    assert _plantarflexion_at(body, slack, 9.5) / _plantarflexion_at(body, slack, 23.4) > 1.5 * people
    assert _plantarflexion_at(body, reference, 9.5) / _plantarflexion_at(body, reference, 23.4) < 1.2 * people


def test_norm_torque_angle_curve_peaks_at_c3():
    norm = action_norm("ankle_plantarflexion", "male")
    assert norm.torque_at_nm(PAPER_BODY, norm.peak_angle_deg) == pytest.approx(norm.torque_nm(PAPER_BODY))
    assert norm.torque_at_nm(PAPER_BODY, 9.5) == pytest.approx(
        norm.torque_nm(PAPER_BODY) * np.cos(1.391 * np.radians(9.5 - 23.38))
    )


def test_calibration_scales_take_the_body_mass():
    """Uniform scaling: moment arms take the height, the norm weight x height, so forces take the mass."""
    small, same_sex = Body(1.62, 64.0, "female"), Body(sex="female")
    assert np.allclose(calibration_scales(small), calibration_scales(same_sex) * small.mass_scale, rtol=1e-6)


def test_half_the_plantarflexion_norm_gives_plantarflexors_that_make_it():
    body = Body(1.62, 64.0, "female")
    profile = MuscleProfile.model_validate({"joint_strength": {"ankle_plantarflexion": {"fraction_of_norm": 0.5}}})
    muscles, provenance = human_muscles(body, profile)
    torque, healthy = _torques(body, profile), _torques(body)
    assert torque[:, PF] == pytest.approx(0.5 * norm_torques(body)[PF], rel=1e-2)
    scales = muscles.max_force / human_reference_muscles(body).max_force
    for side in ("r", "l"):
        for muscle in ("soleus", "gastroc"):
            k = muscles.names.index(f"{muscle}_{side}")
            assert scales[k] == pytest.approx(0.5, rel=1e-2)
            assert provenance["from_measures"][f"{muscle}_{side}"] == [
                f"ankle_plantarflexion_{side}: 0.5 of the norm = {0.5 * norm_torques(body)[PF]:.1f} N m"
            ]
    others = [a for a in range(6) if a not in (PF, KF)]  # gastrocnemius also flexes the knee
    assert np.allclose(torque[:, others], healthy[:, others], rtol=1e-12)
    assert torque[0, KF] < healthy[0, KF]


def test_torque_and_torque_per_kg_inputs_agree_and_couple_through_biarticular_muscles():
    body = Body(1.70, 80.0)
    by_nm = {"ankle_plantarflexion_l": {"nm": 60.0}, "knee_flexion_l": {"nm": 70.0}}
    by_kg = {"ankle_plantarflexion_l": {"nm_per_kg": 0.75}, "knee_flexion_l": {"nm_per_kg": 70.0 / 80.0}}
    for measures in (by_nm, by_kg):
        torque = _torques(body, MuscleProfile.model_validate({"joint_strength": measures}))
        assert torque[1, [PF, KF]] == pytest.approx([60.0, 70.0], rel=1e-2)  # both met, gastrocnemius shared
        assert np.allclose(torque[0], _torques(body)[0], rtol=1e-12)  # the right side untouched


def test_zero_torque_zeroes_the_agonists():
    profile = MuscleProfile.model_validate({"joint_strength": {"ankle_dorsiflexion_r": {"nm": 0.0}}})
    muscles, _ = human_muscles(PAPER_BODY, profile)
    assert muscles.max_force[muscles.names.index("tib_ant_r")] == 0.0
    assert _torques(PAPER_BODY, profile)[0, DF] == 0.0


def test_measures_are_validated_with_their_ranges():
    with pytest.raises(ValidationError, match=r"nm must be a finite number in \[0, 600\] N m"):
        MuscleProfile.model_validate({"joint_strength": {"ankle_plantarflexion": {"nm": 900}}})
    with pytest.raises(ValidationError, match="fraction_of_norm must be a finite number in \\[0, 2\\]"):
        MuscleProfile.model_validate({"joint_strength": {"knee_extension": {"fraction_of_norm": 3}}})
    with pytest.raises(ValidationError, match="give exactly one of nm, nm_per_kg, fraction_of_norm"):
        MuscleProfile.model_validate({"joint_strength": {"knee_extension": {"nm": 90, "fraction_of_norm": 0.5}}})
    with pytest.raises(ValidationError, match="unknown joint action 'ankle_inversion'"):
        MuscleProfile.model_validate({"joint_strength": {"ankle_inversion": {"nm": 9}}})


def test_measured_profiles_need_the_human_model_and_leave_other_profiles_as_they_were():
    measured = MuscleProfile.model_validate({"joint_strength": {"ankle_plantarflexion": {"nm": 90}}})
    assert not measured.is_healthy()
    with pytest.raises(ValueError, match="human model"):
        measured.muscles()
    plain = MuscleProfile(strength=0.5)
    assert "joint_strength" not in plain.model_dump(exclude_none=True)
    assert plain.digest() == MuscleProfile.model_validate({"strength": 0.5}).digest()
