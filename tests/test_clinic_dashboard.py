"""The clinic's dashboard without a browser, over the real app and a real SQLite file: subject and profile
forms (presets, errors that name the field and its range and keep what was typed), visits with their
timeline, reports as HTML and PDF, and importing a recording."""

from __future__ import annotations

import json
import re

import pytest
from c3d_files import DATA
from fastapi.testclient import TestClient
from pdf_text import pdf_text
from service_fixtures import FROZEN_REGIONS, insert_region, login, migrated_database, new_key, post_form, settings_for
from sqlalchemy import func, select

from app.jobs import queue
from app.main import create_app
from app.models.recordings import Recording
from app.models.tables import Profile, Subject
from app.web.profile_form import PRESETS, compact_profile, parse_profile, profile_values
from engine.model.compiled import MUSCLE_NAMES, SIDES
from engine.sim.profiles import MuscleProfile

SHIPPED = FROZEN_REGIONS / "profiles"  # real regions whose figures stay as they are


@pytest.fixture()
def dashboard(tmp_path):
    settings = settings_for(tmp_path)
    db = migrated_database(settings)
    keys = {"a": new_key(db, "Clinic A", "a@example.org"), "b": new_key(db, "Clinic B", "b@example.org")}
    with TestClient(create_app(settings)) as client:
        login(client, keys["a"])
        yield client, db, keys
    db.dispose()


def subject_form(label: str = "P-7", preset: str = "left_weak30", **fields) -> dict:
    form = {
        "label": label,
        "age_years": "61",
        "sex": "male",
        "height_m": "1.64",
        "mass_kg": "68.35",
        "notes": "one fall in 12 months",
        "visit_date": "2026-11-02",
        "visit_note": "first assessment",
        **profile_values(PRESETS[preset][1]),
    }
    return form | fields


def subject_id(created) -> int:
    """The new subject's id from the redirect to its page (/subjects/ID?done=...)."""
    return int(created.headers["location"].split("?")[0].rsplit("/", 1)[1])


def count(db, table) -> int:
    with db.read() as session:
        return session.scalar(select(func.count()).select_from(table))


def shipped_region(db, name: str, clinic_id: int | None, subject_id: int | None, profile_id: int | None) -> int:
    payload = json.loads((SHIPPED / name / "region.json").read_text())
    fields = {k: payload[k] for k in ("strategy", "polygons", "figures", "provenance")}
    return insert_region(
        db,
        "method1",
        clinic_id=clinic_id,
        subject_id=subject_id,
        profile_id=profile_id,
        is_reference=clinic_id is None,
        **fields,
    )


def test_profile_form_round_trip_and_compact_form():
    for _, profile in PRESETS.values():
        parsed = parse_profile(profile_values(profile))
        assert parsed.errors == {}
        assert parsed.profile.strength_vector().tolist() == profile.strength_vector().tolist()
    assert parse_profile(profile_values(PRESETS["left_weak30"][1])).profile.side_strength == {"l": 0.7}
    strengths = {(m, s): 1.0 for s in SIDES for m in MUSCLE_NAMES} | {("soleus", "l"): 0.4}
    assert (
        compact_profile(strengths, 1.0, 1.0).model_dump()
        == MuscleProfile(muscle_strength={"soleus_l": 0.4}).model_dump()
    )
    values = profile_values(MuscleProfile()) | {"strength_soleus_l": "2.5", "tau_act_scale": "0,1"}
    parsed = parse_profile(values)
    assert parsed.profile is None and parsed.errors == {
        "strength_soleus_l": "soleus (left) strength: 2.5 is above the allowed range (0 to 2)",
        "tau_act_scale": "activation time constant (x healthy): 0.1 is below the allowed range (0.25 to 4)",
    }


def test_create_a_subject_with_a_preset_and_see_its_errors_with_what_was_typed(dashboard):
    client, db, _ = dashboard
    page = client.get("/subjects/new").text
    assert page.count('class="preset"') == 5 and "left side 0% (hemiplegia)" in page
    assert page.count('name="strength_') == 18 and 'name="tau_deact_scale"' in page
    answer = post_form(client, "/subjects/new", data=subject_form(height_m="3.1", strength_soleus_l="2.5"))
    assert answer.status_code == 422
    text = answer.text
    assert "height: 3.1 is above the allowed range (0.5 to 2.5 m)" in text
    assert "soleus (left) strength: 2.5 is above the allowed range (0 to 2)" in text
    assert 'value="3.1"' in text and 'value="2.5"' in text and 'value="P-7"' in text  # kept as typed
    both = post_form(client, "/subjects/new", data=subject_form(date_of_birth="1964-03-01"))
    assert both.status_code == 422 and "age: give the date of birth or the age, not both" in both.text
    assert count(db, Subject) == 0 and count(db, Profile) == 0  # nothing half-written

    created = post_form(client, "/subjects/new", data=subject_form(), follow_redirects=False)
    assert created.status_code == 303
    sid = subject_id(created)
    subject = client.get(f"/api/v1/subjects/{sid}").json()
    assert subject["age_years"] == 61 and subject["sex"] == "male" and subject["height_m"] == 1.64
    assert subject["mass_kg"] == 68.35 and subject["notes"] == "one fall in 12 months"
    assert subject["profile"]["profile"]["side_strength"] == {"l": 0.7}
    assert subject["profile"]["visit_date"] == "2026-11-02" and subject["profile"]["note"] == "first assessment"
    page = client.get(f"/subjects/{sid}").text
    assert "left side 30% weaker" in page and "age 61" in page and "68.35 kg" in page


def test_edit_a_subject_and_record_a_new_visit(dashboard):
    client, _, keys = dashboard
    sid = subject_id(post_form(client, "/subjects/new", data=subject_form(), follow_redirects=False))
    edit = client.get(f"/subjects/{sid}/edit").text
    assert 'value="61"' in edit and 'value="1.64"' in edit
    changed = subject_form(label="P-7b", age_years="", date_of_birth="1964-03-01", mass_kg="70")
    assert post_form(client, f"/subjects/{sid}/edit", data=changed, follow_redirects=False).status_code == 303
    subject = client.get(f"/api/v1/subjects/{sid}").json()
    assert subject["label"] == "P-7b" and subject["date_of_birth"] == "1964-03-01" and subject["age_years"] is None
    assert subject["mass_kg"] == 70.0 and subject["updated_at"] is not None
    wrong = post_form(client, f"/subjects/{sid}/edit", data=changed | {"mass_kg": "700", "label": ""})
    assert wrong.status_code == 422 and "mass: 700 is above the allowed range (10 to 300 kg)" in wrong.text
    assert "label: " in wrong.text and 'value="700"' in wrong.text
    assert client.get(f"/api/v1/subjects/{sid}").json()["mass_kg"] == 70.0

    form = client.get(f"/subjects/{sid}/profile").text
    assert 'id="strength_soleus_l" value="0.7"' in form  # starts from the current profile
    visit = profile_values(PRESETS["left_hemiplegia"][1]) | {"visit_date": "2026-12-15", "visit_note": "after stroke"}
    bad = post_form(client, f"/subjects/{sid}/profile", data=visit | {"visit_date": "15/12/2026"})
    assert bad.status_code == 422 and "visit date: " in bad.text and 'value="15/12/2026"' in bad.text
    assert post_form(client, f"/subjects/{sid}/profile", data=visit, follow_redirects=False).status_code == 303
    versions = client.get(f"/api/v1/subjects/{sid}/profiles").json()
    assert [(v["version"], v["visit_date"]) for v in versions] == [(1, "2026-11-02"), (2, "2026-12-15")]
    assert versions[1]["profile"]["side_strength"] == {"l": 0.0}
    other = client.post(
        f"/api/v1/subjects/{sid}/profiles",
        json={"profile": {"strength": 0.7}, "visit_date": "2026-12-20"},
        headers={"X-API-Key": keys["b"]},
    )
    assert other.status_code == 404  # another clinic's subject


def timeline_traces(page: str) -> list[dict]:
    """The visits page's timeline as Plotly draws it: its traces."""
    timeline = re.search(r'Plotly.newPlot\(\s*"timeline-plot",\s*(\[.*?\]),\s*\{', page, re.S)
    return json.loads(timeline.group(1))


def test_visits_timeline_report_and_pdf(dashboard):
    client, db, keys = dashboard
    created = post_form(client, "/subjects/new", data=subject_form(preset="weak30"), follow_redirects=False)
    sid = subject_id(created)
    visit = profile_values(PRESETS["left_weak30"][1]) | {"visit_date": "2026-12-15"}
    post_form(client, f"/subjects/{sid}/profile", data=visit)
    with db.read() as session:
        subject = session.get(Subject, sid)
        clinic_id, (v1, v2) = subject.clinic_id, [p.id for p in subject.profiles]
    reference = shipped_region(db, "healthy", None, None, None)
    first = shipped_region(db, "weak30", clinic_id, sid, v1)
    second = shipped_region(db, "left_weak30", clinic_id, sid, v2)
    recording = post_form(
        client,
        f"/subjects/{sid}/recordings",
        files={"file": ("BDS00043.txt", (DATA / "BDS00043.txt").read_bytes())},
        data={"mass_kg": "68.35", "ankle_ap_m": "-0.12", "height_m": "1.64", "visit": "2"},
        follow_redirects=False,
    )
    assert recording.status_code == 303

    page = client.get(f"/subjects/{sid}/visits").text
    assert 'id="timeline-plot"' in page and "Visit v2, 2026-12-15" in page and "Visit v1, 2026-11-02" in page
    assert f"/compare?a={first}&amp;b={second}" in page  # the two visits, one click apart
    assert "89% of healthy: reduced" in page  # weak30 against the matched shipped reference
    traces = timeline_traces(page)
    assert traces[0]["x"] == ["2026-11-02", "2026-12-15"] and traces[0]["y"][0] == pytest.approx(89, abs=0.5)

    report = client.get(f"/subjects/{sid}/visits/2/report")
    assert report.status_code == 200
    text = report.text
    assert "visit</th><td>v2 of 2, 2026-12-15 (entered" in text and "61 years" in text
    assert "left side 30% weaker" in text
    assert f"Compared with healthy reference #{reference}, sampled the same way (1000 trials)" in text
    assert "Against visit v1 (2026-11-02, region #" in text and "reading reduced" in text
    assert "BDS00043.txt" in text and "cop filter" in text and "force integration" in text
    assert "code version" in text and "controller" in text and 'id="report-plot"' in text
    pdf = client.get(f"/subjects/{sid}/visits/2/report.pdf")
    assert pdf.status_code == 200 and pdf.headers["content-type"] == "application/pdf"
    assert pdf.content.startswith(b"%PDF") and "attachment" in pdf.headers["content-disposition"]
    drawn = pdf_text(pdf.content)
    assert "P-7" in drawn and "v2 of 2, 2026-12-15" in drawn and "left side 30% weaker" in drawn
    assert "BDS00043.txt" in drawn and "Against visit v1" in drawn and "code version" in drawn
    assert client.get(f"/subjects/{sid}/visits/3/report").status_code == 404
    assert client.get(f"/subjects/{sid}/visits/3/report.pdf").status_code == 404

    # One visit left: its area (left axis) and reaches (right axis) are single points that the two axes' scales
    # can put on the same spot. Each is told apart by its shape and its value written on a side of its own.
    withdraw = {"json": {"reason": "entered twice"}, "headers": {"X-API-Key": keys["a"]}}
    assert client.post(f"/api/v1/subjects/{sid}/visits/1/withdraw", **withdraw).status_code == 200
    traces = timeline_traces(client.get(f"/subjects/{sid}/visits").text)
    assert [t["x"] for t in traces] == [["2026-12-15"]] * 3
    assert all("markers" in t["mode"] and "text" in t["mode"] for t in traces)
    assert len({t["marker"]["symbol"] for t in traces}) == 3 and len({t["textposition"] for t in traces}) == 3
    assert [t["texttemplate"] for t in traces] == ["%{y:.0f}%", "%{y:.1f} cm", "%{y:.1f} cm"]


def test_import_a_recording_in_the_dashboard_and_its_margins_over_time(dashboard):
    client, db, _ = dashboard
    sid = subject_id(post_form(client, "/subjects/new", data=subject_form(), follow_redirects=False))
    with db.read() as session:
        subject = session.get(Subject, sid)
        clinic_id, profile_id = subject.clinic_id, subject.profiles[0].id
    region = shipped_region(db, "left_weak30", clinic_id, sid, profile_id)
    page = client.get(f"/subjects/{sid}").text
    assert 'id="recording-mass" value="68.35"' in page  # the subject's mass as the default
    content = (DATA / "BDS00043.txt").read_bytes()
    wrong = post_form(
        client,
        f"/subjects/{sid}/recordings",
        files={"file": ("BDS00043.txt", content)},
        data={"mass_kg": "500", "ankle_ap_m": "-0.12", "label": "eyes closed, foam"},
    )
    assert wrong.status_code == 422 and "mass_kg: 500 is out of range; allowed [10, 300]" in wrong.text
    assert 'value="eyes closed, foam"' in wrong.text and count(db, Recording) == 0
    done = post_form(
        client,
        f"/subjects/{sid}/recordings",
        files={"file": ("BDS00043.txt", content)},
        data={"mass_kg": "68.35", "ankle_ap_m": "-0.12", "height_m": "1.64", "label": "eyes closed, foam"},
        follow_redirects=False,
    )
    assert done.status_code == 303
    page = client.get(done.headers["location"]).text
    rid = int(done.headers["location"].rsplit("/", 1)[1])
    detail = client.get(f"/api/v1/subjects/{sid}/recordings/{rid}?region_id={region}").json()
    assert detail["profile_id"] == profile_id  # made at the current visit
    for method, label in (("cop_filter", "COP filter"), ("force_integration", "force integration")):
        m = detail["margins"][method]
        row = re.search(rf'<tr data-method="{method}"><td>{label}</td><td>([\d.]+)%</td>', page)
        assert float(row.group(1)) == pytest.approx(100 * m["fraction_inside"], abs=0.05)
    assert 'id="margins-plot"' in page and f"against region #{region}" in page
    assert f'<option value="{region}" selected>' in page


def test_a_job_s_line_says_its_status_once(dashboard):
    """The progress line of a region job on the subject list and the subject's page, drawn and polled:
    "queued" (not "queued 0% (queued)"), then the percentage, time left and message while it runs."""
    client, db, keys = dashboard
    sid = subject_id(post_form(client, "/subjects/new", data=subject_form(), follow_redirects=False))
    job = client.post(
        "/api/v1/jobs", json={"kind": "region", "subject_id": sid, "trials": 16}, headers={"X-API-Key": keys["a"]}
    ).json()["id"]
    line = f'data-job="{job}"'
    for page in ("/", f"/subjects/{sid}"):
        drawn = client.get(page).text.split(line)[1]
        assert '<progress max="1" value="0.0"></progress> <span class="status">queued</span>' in drawn, page
    polled = client.get(f"/jobs/{job}/status").json()
    assert polled == {"id": job, "status": "queued", "progress": 0.0, "line": "queued"}

    assert queue.claim(db, "worker-1", 60).id == job
    queue.heartbeat(db, job, "worker-1", 60, 0.4, "adaptive: 33 trials, batch 2", 12.3)
    running = "running 40%, about 12 s left (adaptive: 33 trials, batch 2)"
    assert client.get(f"/jobs/{job}/status").json()["line"] == running
    assert f'value="0.4"></progress> <span class="status">{running}</span>' in client.get(f"/subjects/{sid}").text
    with TestClient(client.app) as elsewhere:
        assert elsewhere.get(f"/jobs/{job}/status").status_code == 401  # not logged in
        login(elsewhere, keys["b"])
        assert elsewhere.get(f"/jobs/{job}/status").status_code == 404  # another clinic's job


def test_the_clinic_forms_need_the_csrf_token(dashboard):
    """Every POST the clinic's pages added goes through the dashboard's CSRF check, like login and the rest."""
    client, db, _ = dashboard
    sid = subject_id(post_form(client, "/subjects/new", data=subject_form(), follow_redirects=False))
    forms = {
        "/subjects/new": subject_form(label="no token"),
        f"/subjects/{sid}/edit": subject_form(label="no token"),
        f"/subjects/{sid}/profile": profile_values(PRESETS["weak30"][1]),
        f"/subjects/{sid}/recordings": {"mass_kg": "68.35", "ankle_ap_m": "-0.12"},
    }
    for path, form in forms.items():
        refused = client.post(path, data=form | {"csrf_token": "x" * 43}, follow_redirects=False)
        assert refused.status_code == 403, path
        assert client.post(path, data=form, follow_redirects=False).status_code == 403, path
    assert count(db, Subject) == 1 and count(db, Profile) == 1
    page = client.get(f"/subjects/{sid}").text
    assert page.count('name="csrf_token"') == page.count('method="post"')  # every form carries the token
