"""Profiles from what clinics measure (issue 33, section 3) and a visit's profile corrected in the dashboard
(issue 34): a hand-held dynamometer's force and lever arm, manual muscle test grades as ranges of the norm
(grade 3 from the model's own segment weights), a measured latency, a ranged profile's region at both ends
of its ranges, the forms and their errors. Real MuJoCo, a real SQLite file, a real worker child process."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from fastapi.testclient import TestClient
from pdf_text import pdf_text
from pydantic import ValidationError
from service_fixtures import (
    login,
    migrated_database,
    new_key,
    post_form,
    settings_for,
    shipped_dir,
    square_geojson,
)
from sqlalchemy import func, select

from app.jobs.worker import Worker
from app.main import create_app
from app.models.tables import AuditEntry, Region, Subject
from app.services.regions import band_summary
from app.web.profile_form import parse_profile, profile_values
from engine.model.compiled import model_index, pose_legs
from engine.sim.human.body import Body
from engine.sim.human.calibration import human_reference_muscles, norm_torques
from engine.sim.human.manual_muscle_test import GRADE_FIVE_LOW, grade_range
from engine.sim.human.measured import subject_latency_ms, target_range, target_torque
from engine.sim.human.measures import ActionMeasure
from engine.sim.human.norms import ACTIONS, ANDERSON_GRAVITY, action_norm
from engine.sim.human.scaling import body_model
from engine.sim.human.strength import isometric_torques
from engine.sim.human.subject import human_muscles
from engine.sim.profiles import MuscleProfile

MAN = Body(1.80, 75.0, "male")
KE = ACTIONS.index("knee_extension")
TINY_ADAPTIVE = {"rays": 4, "rounds": 1, "extra_rays": 0}  # 5 trials an end: the centre, then 4 rays x 1 round


def _measured(measures: dict, **fields) -> MuscleProfile:
    return MuscleProfile.model_validate({"joint_strength": measures, **fields})


# ---- conversions ------------------------------------------------------------------------------------------


def test_a_dynamometer_force_times_its_lever_arm_is_the_torque():
    push = ActionMeasure(force_n=200.0, lever_arm_m=0.3)
    assert target_torque(push, "knee_extension", MAN) == pytest.approx(60.0, abs=1e-12)
    in_kg = ActionMeasure(force_kg=20.0, lever_arm_m=0.3)
    assert target_torque(in_kg, "knee_extension", MAN) == pytest.approx(20.0 * 9.80665 * 0.3, abs=1e-12)
    spread = ActionMeasure(force_n=180.0, up_to=220.0, lever_arm_m=0.25)
    assert target_range(spread, "knee_extension", MAN) == pytest.approx((45.0, 55.0), abs=1e-12)
    assert target_torque(spread, "knee_extension", MAN) == pytest.approx(45.0)  # one value: the weaker end
    # The model's knee extension on that side makes the 60 N m; the other side keeps the norm.
    profile = _measured({"knee_extension_l": {"force_n": 200, "lever_arm_m": 0.3}})
    torque = isometric_torques(body_model(MAN), human_muscles(MAN, profile)[0], MAN.sex)
    assert torque[1, KE] == pytest.approx(60.0, rel=1e-2)
    assert torque[0, KE] == pytest.approx(norm_torques(MAN)[KE], rel=1e-3)


def _knee_gravity_torque(body: Body) -> float:
    """The largest gravitational torque about the right knee, from MuJoCo's inverse dynamics: seated (hip 90
    deg), ankle at 0, the knee swept through every angle at rest, |qfrc_bias| at the knee's dof."""
    m = body_model(body)
    d = mujoco.MjData(m)
    knee_dof = model_index(m).actuated_dofs[1]
    largest = 0.0
    for knee in np.arange(40.0, -180.0, -0.05):
        pose_legs(m, d, np.array([90.0, knee, 0.0]), legs=2)
        d.qvel[:] = 0.0
        mujoco.mj_rne(m, d, 0, d.qfrc_bias)
        largest = max(largest, abs(float(d.qfrc_bias[knee_dof])))
    return largest


def test_a_grade_is_a_range_of_the_norm_from_the_segments_own_weight():
    """Grade 3 holds the shank and foot against gravity (Dvir 1997): their largest gravitational torque over
    Anderson et al.'s knee-extension norm (c1 x m x 9.81 x h). Grades 3 to 4+ split the span from there to 0.70
    (grade 5's lower end, after Bohannon 2005) into five equal steps: grade 4 is the fourth."""
    norm = action_norm("knee_extension", "male").torque_per_weight_height * 75.0 * ANDERSON_GRAVITY * 1.80
    gravity = _knee_gravity_torque(MAN) / norm
    assert 0.05 < gravity < 0.08  # Dvir 1997: 5-8% for men's knee muscles
    step = (0.70 - gravity) / 5
    assert grade_range("4", "knee_extension", MAN) == pytest.approx((gravity + 3 * step, gravity + 4 * step), rel=1e-5)
    assert grade_range("3", "knee_extension", MAN) == pytest.approx((gravity, gravity + step), rel=1e-5)
    assert grade_range("2+", "knee_extension", MAN) == pytest.approx((0.0, gravity), rel=1e-5)
    assert grade_range("5", "knee_extension", MAN) == (GRADE_FIVE_LOW, 1.0)
    assert grade_range("0", "knee_extension", MAN) == (0.0, 0.0)
    # Segment masses take the body mass, distances the height, the norm their product: the sex alone counts.
    assert grade_range("4", "knee_extension", Body(1.55, 50.0, "male")) == pytest.approx(
        grade_range("4", "knee_extension", MAN), rel=1e-9
    )


def test_a_graded_profile_has_two_ends_whose_muscles_differ_as_the_range_says():
    profile = _measured({"knee_extension_l": {"mmt_grade": "4-"}, "ankle_dorsiflexion": {"nm": 30.0}})
    assert profile.has_ranges() and _measured({"knee_extension": {"nm": 90}}).range_ends() is None
    weaker, stronger = profile.range_ends()
    assert not weaker.has_ranges() and not stronger.has_ranges()
    low, high = grade_range("4-", "knee_extension", MAN)
    reference = human_reference_muscles(MAN).max_force
    names = human_reference_muscles(MAN).names
    scales = {end: human_muscles(MAN, p)[0].max_force / reference for end, p in (("w", weaker), ("s", stronger))}
    for muscle in ("vasti_l", "rect_fem_l"):
        k = names.index(muscle)
        assert scales["w"][k] == pytest.approx(low, rel=1e-2) and scales["s"][k] == pytest.approx(high, rel=1e-2)
    tib_ant = names.index("tib_ant_r")
    assert scales["w"][tib_ant] == scales["s"][tib_ant] == pytest.approx(30.0 / norm_torques(MAN)[1], rel=1e-2)
    assert np.array_equal(scales["w"][names.index("vasti_r")], scales["s"][names.index("vasti_r")])  # right: 1
    torque = isometric_torques(body_model(MAN), human_muscles(MAN, stronger)[0], MAN.sex)
    assert torque[1, KE] == pytest.approx(high * norm_torques(MAN)[KE], rel=1e-2)


# ---- errors ------------------------------------------------------------------------------------------------


KNEE_L = "knee extension (left)"
NOT_A_GRADE = "is not a manual muscle test grade: allowed 0, 1, 2-, 2, 2+, 3-, 3, 3+, 4-, 4, 4+, 5"


@pytest.mark.parametrize(
    ("measure", "message"),
    [
        ({"force_n": 200, "lever_arm_m": 0.9}, "lever arm must be between 0.05 and 0.6 m, got 0.9"),
        ({"force_n": 200}, "a dynamometer force needs its lever arm (lever_arm_m, joint centre to pad, in m)"),
        ({"nm": 90, "lever_arm_m": 0.3}, "lever arm is only for a dynamometer force (force_n or force_kg)"),
        ({"force_kg": 200, "lever_arm_m": 0.3}, "force_kg must be a finite number in [0, 150] kg"),
        ({"nm": 90, "up_to": 80}, "the range's upper end (up_to) must be above 90 and at most 600 N m, got 80"),
        ({"mmt_grade": "4", "up_to": 5}, "up_to is for a measured number; a grade is a range already"),
        ({"mmt_grade": "6"}, f"'6' {NOT_A_GRADE}"),
        ({"mmt_grade": "4++"}, f"'4++' {NOT_A_GRADE}"),
        ({"mmt_grade": "x"}, f"'x' {NOT_A_GRADE}"),
    ],
)
def test_a_bad_measure_is_refused_naming_its_action_and_side_in_words(measure, message):
    with pytest.raises(ValidationError) as refused:
        _measured({"knee_extension_l": measure})
    assert refused.value.errors()[0]["msg"] == f"Value error, {KNEE_L}: {message}"


def test_a_measured_latency_needs_its_value_and_an_unmeasured_one_keeps_the_models_default():
    with pytest.raises(ValidationError, match=r"a measured latency \(onset\) needs latency_ms, within \[40, 250\] ms"):
        MuscleProfile(latency_measure="onset")
    assert MuscleProfile(latency_ms=140, latency_measure="reaction").latency_ms == 140
    assert subject_latency_ms(None) is None  # engine.sim.latency's default applies
    assert subject_latency_ms(140.0, 80, "female", latency_norm=lambda age, sex: 130.0) == 140.0
    assert subject_latency_ms(None, 80, "female", latency_norm=lambda age, sex: 100.0 + age / 2) == 140.0


# ---- a ranged profile's region job: both ends stored, the band read --------------------------------------


def test_a_region_job_of_a_graded_profile_runs_both_ends_and_the_page_shows_the_band(tmp_path):
    """Plantarflexors graded 4: 0.42 to 0.56 of the norm. At the weaker end the model falls even from upright
    (no region: 0.42 of the norm is about what holding the COM over the toes takes), at the stronger end it
    stands: one job runs both, stores the stronger end's region and the band with both ends, and the visit's
    page reads the band."""
    trained = shipped_dir(tmp_path / "trained", conditioned=True)  # human_lqr: the subjects' default
    settings = settings_for(tmp_path, trained_dir=trained, poll_seconds=0.2, heartbeat_seconds=0.5)
    db = migrated_database(settings)
    key = new_key(db, "Clinic M", "m@example.org")
    graded = {"joint_strength": {"ankle_plantarflexion": {"mmt_grade": "4"}}}
    with TestClient(create_app(settings)) as client:
        client.headers["X-API-Key"] = key
        subject = client.post("/api/v1/subjects", json={"label": "M-1", "height_m": 1.7, "profile": graded})
        assert subject.status_code == 201, subject.text
        sid = subject.json()["id"]
        choice = {"strategy": "adaptive", "adaptive": TINY_ADAPTIVE, "sim_workers": 1}
        job = client.post("/api/v1/jobs", json={"kind": "region", "subject_id": sid, **choice})
        assert job.status_code == 202, job.text
        assert Worker(settings).run_once()  # the job, in a worker's child process
        done = client.get(f"/api/v1/jobs/{job.json()['id']}").json()
        assert done["status"] == "succeeded", done["error"]
        region = client.get(done["links"]["region"]).json()
        login(client, key)
        page = client.get(f"/subjects/{sid}/visits").text
        report = client.get(f"/subjects/{sid}/visits/1/report").text
        pdf = pdf_text(client.get(f"/subjects/{sid}/visits/1/report.pdf").content)
    db.dispose()

    band = region["figures"]["band"]
    low, high = grade_range("4", "ankle_plantarflexion", Body(1.7, sex="male"))  # the sex decides
    assert (round(low, 2), round(high, 2)) == (0.42, 0.56)
    assert band["profile"]["joint_strength"] == graded["joint_strength"] and band["region_is"] == "stronger"
    ends = band["ends"]
    for end in ("weaker", "stronger"):
        assert ends[end]["profile"]["joint_strength"]["ankle_plantarflexion"] == {"mmt_grade": "4", "at_end": end}
    assert ends["weaker"]["stands"] is False and ends["weaker"]["polygons"] == {}
    assert ends["stronger"]["stands"] is True and ends["stronger"]["figures"]["trials"] == 5
    assert ends["stronger"]["polygons"]["adaptive"] == region["polygons"]["adaptive"]
    assert region["provenance"]["profile"]["joint_strength"]["ankle_plantarflexion"]["at_end"] == "stronger"
    summary = region["summary"]["band"]
    assert summary["ends"]["weaker"]["area"] == 0.0
    assert summary["ends"]["stronger"]["area"] == pytest.approx(region["figures"]["adaptive_area"])
    assert summary["text"] == (
        "The profile's measures are ranges: at their weaker end there is no region (the model falls even from "
        f"upright); at their stronger end the region is {summary['ends']['stronger']['area']:.4f} m·m/s (no healthy "
        "reference yet to read them against)."
    )  # the matched reference is queued after the region, not run here
    for shown in (page, report, pdf):
        assert "at their weaker end there is no region (the model falls even from upright)" in shown
    assert f'id="band-{region["id"]}"' in page and f'id="band-{region["id"]}"' in report


def test_the_band_says_when_its_ends_straddle_two_reading_levels():
    reference = Region(polygons={"adaptive": square_geojson(-0.05, 0.15, -0.5, 0.5)}, figures={})  # 0.20 m m/s

    def band(weaker_v: float | None, stronger_v: float) -> dict:
        """Ends of the reference's reach (the zero-velocity line) but velocities up to +-v: v / 0.5 of its area;
        no polygon for a weaker end that falls."""
        ends = {
            name: {"polygons": {"adaptive": square_geojson(-0.05, 0.15, -v, v)}, "figures": {"trials": 5}}
            for name, v in (("weaker", weaker_v), ("stronger", stronger_v))
            if v is not None
        }
        ends.setdefault("weaker", {"stands": False, "polygons": {}, "figures": {"trials": 1}})
        return band_summary(Region(polygons={}, figures={"band": {"ends": ends}}), reference)

    straddling = band(0.3, 0.45)  # areas 0.12 and 0.18: 60% and 90% of the reference's 0.20
    assert straddling["straddles"] is True
    assert straddling["ends"]["weaker"]["area_pct_of_reference"] == pytest.approx(60.0)
    assert straddling["ends"]["stronger"]["reading"] == "within the healthy range"
    assert straddling["text"] == (
        "The profile's measures are ranges: at their weaker end the region is 60% of the healthy reference "
        "(reduced); at their stronger end the region is 90% of the healthy reference (within the healthy "
        "range). The band straddles two reading levels, from reduced to within the healthy range: the measures "
        "cannot tell them apart. The reading above is the weaker end's."
    )
    within = band(0.3, 0.35)  # 60% and 70%: both reduced
    assert within["straddles"] is False
    assert within["text"].endswith("Both ends read reduced. The reading above is the weaker end's.")
    assert band(0.125, 0.45)["text"].count("all three reading levels, from markedly reduced") == 1  # 25%, 90%
    fallen = band(None, 0.45)
    assert fallen["ends"]["weaker"] == {
        "stands": False,
        "trials": 1,
        "area": 0.0,
        "area_pct_of_reference": 0.0,
        "reading": "markedly reduced",
        "limiting_figure": "area",
        "limiting_pct_of_reference": 0.0,
        "reach": None,
    }
    assert (
        "at their weaker end there is no region (the model falls even from upright), markedly reduced;"
        in (fallen["text"])
    )
    assert band_summary(Region(polygons={}, figures={}), reference) is None  # no ranges: no band


# ---- the forms ---------------------------------------------------------------------------------------------


def test_the_profile_form_round_trips_every_measure_with_its_units():
    profile = _measured(
        {
            "knee_extension_l": {"force_n": 200, "lever_arm_m": 0.3},
            "knee_extension_r": {"force_kg": 21.5, "lever_arm_m": 0.32},
            "ankle_plantarflexion": {"mmt_grade": "4-"},
            "hip_flexion_r": {"nm": 80, "up_to": 100},
            "ankle_dorsiflexion_l": {"fraction_of_norm": 0.5},
        },
        strength=0.9,
        latency_ms=140,
        latency_measure="onset",
    )
    values = profile_values(profile)
    assert values["measure_knee_extension_l_kind"] == "force_n" and values["measure_knee_extension_l_lever"] == "0.3"
    assert (
        values["measure_hip_flexion_r_value"] == "80 to 100" and values["measure_ankle_plantarflexion_r_value"] == "4-"
    )
    parsed = parse_profile(values)
    assert parsed.errors == {} and parsed.profile.model_dump(exclude_none=True) == profile.model_dump(exclude_none=True)
    typed = values | {
        "measure_hip_flexion_l_kind": "nm_per_kg",
        "measure_hip_flexion_l_value": "1,2-1,5",
        "measure_knee_flexion_r_kind": "fraction_of_norm",
        "measure_knee_flexion_r_value": "0.6 to 0.8",
        "measure_ankle_plantarflexion_l_value": "4\u2212",  # a minus sign, as a word processor writes it
    }
    measures = parse_profile(typed).profile.joint_strength
    assert measures["ankle_plantarflexion"] == ActionMeasure(mmt_grade="4-")  # both sides alike: one measure
    assert measures["hip_flexion_l"] == ActionMeasure(nm_per_kg=1.2, up_to=1.5)
    assert measures["knee_flexion_r"] == ActionMeasure(fraction_of_norm=0.6, up_to=0.8)


KINDS_IN_WORDS = (
    "torque (N m), torque per body mass (N m/kg), share of the norm (1 = the norm), hand-held dynamometer force "
    "(N), hand-held dynamometer force (kg), manual muscle test grade (0 to 5)"
)


@pytest.mark.parametrize(
    ("kind", "value", "lever", "field", "message"),
    [
        ("force_n", "200", "0.9", "lever", " lever arm: 0.9 is above the allowed range (0.05 to 0.6 m)"),
        (
            "force_n", "200", "30", "lever",
            " lever arm: 30 is above the allowed range (0.05 to 0.6 m): did you mean 0.3 m? (was it typed in cm?)",
        ),
        (
            "force_kg", "20", "", "lever",
            ": the lever arm is missing: the distance from the joint centre to the dynamometer's pad, 0.05 to 0.6 m",
        ),
        ("force_n", "2000", "0.3", "value", " dynamometer force: 2000 is above the allowed range (0 to 1500 N)"),
        (
            "nm", "100 to 80", "", "value",
            " torque: a range goes from the lower value to the higher, as 80 to 100; got 100 to 80",
        ),
        ("nm", "90", "0.3", "lever", ": a lever arm is only for a dynamometer force (clear it, or choose a force)"),
        (
            "fraction_of_norm", "60", "", "value",
            " share of the norm: 60 is above the allowed range (0 to 2): did you mean 0.6? (was it typed in %?)",
        ),
        ("mmt_grade", "4++", "", "value", f": '4++' {NOT_A_GRADE}"),
        ("mmt_grade", "", "", "value", ": the manual muscle test grade (0 to 5) is missing"),
        ("", "80", "", "kind", f": choose what the value is ({KINDS_IN_WORDS})"),
    ],
)  # fmt: skip
def test_the_form_names_each_bad_measure_in_words_with_what_it_allows(kind, value, lever, field, message):
    typed = {"kind": kind, "value": value, "lever": lever}
    values = profile_values(MuscleProfile()) | {f"measure_knee_extension_l_{k}": v for k, v in typed.items()}
    parsed = parse_profile(values)
    assert parsed.profile is None and parsed.errors == {f"measure_knee_extension_l_{field}": KNEE_L + message}


def test_the_forms_latency():
    parsed = parse_profile(profile_values(MuscleProfile()) | {"latency_ms": "0,14", "latency_measure": "onset"})
    assert parsed.errors == {
        "latency_ms": "measured latency: 0.14 is below the allowed range (40 to 250 ms): did you mean 140 ms? "
        "(was it typed in s?)"
    }
    parsed = parse_profile(profile_values(MuscleProfile()) | {"latency_ms": "", "latency_measure": "reaction"})
    assert parsed.errors == {"latency_ms": "measured latency: missing (40 to 250 ms), or say it was not measured"}
    parsed = parse_profile(profile_values(MuscleProfile()) | {"latency_ms": "165 ms", "latency_measure": "reaction"})
    assert (parsed.profile.latency_ms, parsed.profile.latency_measure) == (165.0, "reaction")


@pytest.fixture()
def dashboard(tmp_path):
    settings = settings_for(tmp_path)
    db = migrated_database(settings)
    key = new_key(db, "Clinic A", "a@example.org")
    with TestClient(create_app(settings)) as client:
        login(client, key)
        yield client, db, key
    db.dispose()


def _subject_form(**fields) -> dict:
    base = {"label": "P-9", "sex": "female", "height_m": "1.62", "mass_kg": "64", "visit_date": "2026-11-02"}
    return base | profile_values(MuscleProfile()) | fields


def _count(db, table) -> int:
    with db.read() as session:
        return session.scalar(select(func.count()).select_from(table))


def test_measures_through_the_forms_the_api_the_profile_page_and_a_visit_correction(dashboard):
    client, db, key = dashboard
    graded = {"measure_knee_extension_l_kind": "mmt_grade", "measure_knee_extension_l_value": "4++"}
    refused = post_form(client, "/subjects/new", data=_subject_form(**graded))
    assert refused.status_code == 422 and "&#39;4++&#39; is not a manual muscle test grade" in refused.text
    assert 'value="4++"' in refused.text and _count(db, Subject) == 0  # kept as typed, nothing saved
    too_long = {"joint_strength": {"knee_extension_l": {"force_n": 200, "lever_arm_m": 0.9}}}
    api = client.post("/api/v1/subjects", json={"label": "P-x", "profile": too_long}, headers={"X-API-Key": key})
    assert api.status_code == 422 and _count(db, Subject) == 0
    assert "knee extension (left): lever arm must be between 0.05 and 0.6 m, got 0.9" in api.json()["detail"][0]["msg"]

    pushed = {"measure_knee_extension_l_kind": "force_n", "measure_knee_extension_l_value": "200"}
    pushed["measure_knee_extension_l_lever"] = "0,3"
    created = post_form(client, "/subjects/new", data=_subject_form(**pushed), follow_redirects=False)
    assert created.status_code == 303
    sid = int(created.headers["location"].split("?")[0].rsplit("/", 1)[1])
    stored = client.get(f"/api/v1/subjects/{sid}", headers={"X-API-Key": key}).json()["profile"]["profile"]
    assert stored["joint_strength"]["knee_extension_l"]["force_n"] == 200.0
    assert stored["joint_strength"]["knee_extension_l"]["lever_arm_m"] == 0.3
    page = client.get(f"/subjects/{sid}").text
    female = Body(1.62, 64.0, "female")
    scale = 60.0 / norm_torques(female)[KE]
    assert "measured: knee extension (left) 200 N at 0.3 m" in page and 'id="profile-measures"' in page
    assert f"vasti (left) {scale:.2f}" in page and "60.0</td>" in page

    edit = client.get(f"/subjects/{sid}/visits/1/edit").text
    assert 'name="correct_profile"' in edit and 'id="measure_knee_extension_l_lever" value="0.3"' in edit
    correction = profile_values(MuscleProfile.model_validate(stored)) | {
        "measure_knee_extension_l_kind": "mmt_grade",
        "measure_knee_extension_l_value": "4",
        "measure_knee_extension_l_lever": "",
        "visit_date": "2026-11-02",
        "correct_profile": "yes",
    }
    page = f"/subjects/{sid}/visits/1/edit"
    missing_reason = post_form(client, page, data=correction | {"reason": ""}, page=page)
    assert missing_reason.status_code == 422 and "reason: " in missing_reason.text
    wrong = post_form(client, page, data=correction | {"measure_knee_extension_l_value": "6", "reason": "x"}, page=page)
    assert wrong.status_code == 422 and 'value="6"' in wrong.text
    assert client.get(f"/api/v1/subjects/{sid}/profiles", headers={"X-API-Key": key}).json()[0]["profile"] == stored
    saved = post_form(
        client, page, data=correction | {"reason": "graded, not measured"}, page=page, follow_redirects=False
    )
    assert saved.status_code == 303
    versions = client.get(f"/api/v1/subjects/{sid}/profiles", headers={"X-API-Key": key}).json()
    assert len(versions) == 1 and versions[0]["profile"]["joint_strength"] == {
        "knee_extension_l": {**_none_measure(), "mmt_grade": "4"}
    }
    with db.read() as session:
        entry = session.scalars(select(AuditEntry).where(AuditEntry.action == "corrected")).one()
        assert entry.reason == "graded, not measured" and set(entry.changes) == {"profile"}
    untouched = post_form(client, page, data=correction | {"reason": "same again"}, page=page)
    assert untouched.status_code == 422 and "nothing to correct" in untouched.text  # a respelling is no change


def _none_measure() -> dict:
    return dict.fromkeys(ActionMeasure.model_fields)
