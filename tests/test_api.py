"""The HTTP API over a real SQLite file: subjects, profiles, validation, isolation, idempotency, margins."""

from __future__ import annotations

import io
import json
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from service_fixtures import (
    FROZEN_REGIONS,
    OMEGA,
    ROOT,
    insert_shipped_region,
    insert_square_region,
    login,
    migrated_database,
    new_key,
    post_form,
    settings_for,
)
from sqlalchemy import delete, func, select

from app.bootstrap import ensure_matched_references
from app.core.config import SUBJECT_CONTROLLER
from app.core.lookups import LookupCache
from app.jobs.results import store_outcome
from app.main import create_app
from app.models.tables import Job, Profile, Subject
from app.services.accounts import revoke


@pytest.fixture()
def service(tmp_path):
    settings = settings_for(tmp_path, max_states_per_request=1000, max_body_bytes=200_000)
    db = migrated_database(settings)
    app = create_app(settings)
    keys = {"a": new_key(db, "Clinic A", "a@example.org"), "b": new_key(db, "Clinic B", "b@example.org")}
    with TestClient(app) as client:
        yield client, db, keys
    db.dispose()


def auth(key: str) -> dict:
    return {"X-API-Key": key}


def subject_with_square_region(client, db, headers) -> tuple[int, int]:
    """A new subject of the caller's clinic and a square region of its own: (subject id, region id)."""
    sid = client.post("/api/v1/subjects", json={"label": "x"}, headers=headers).json()["id"]
    with db.read() as session:
        clinic_id = session.get(Subject, sid).clinic_id
    return sid, insert_square_region(db, clinic_id, sid)


def counts(db) -> tuple[int, int, int]:
    with db.read() as session:
        return tuple(session.scalar(select(func.count()).select_from(t)) for t in (Subject, Profile, Job))


def test_requires_api_key(service):
    client, _, _ = service
    assert client.get("/api/v1/subjects").status_code == 401
    assert client.get("/api/v1/subjects", headers=auth("bk_wrong")).status_code == 401
    assert client.get("/openapi.json").json()["paths"]["/api/v1/regions/{region_id}/margins"]


def test_subject_crud_and_profile_versions(service):
    client, _, keys = service
    h = auth(keys["a"])
    created = client.post("/api/v1/subjects", json={"label": "S-001", "profile": {"strength": 0.8}}, headers=h)
    assert created.status_code == 201
    subject = created.json()
    assert subject["profile"]["version"] == 1 and subject["profile"]["profile"]["strength"] == 0.8
    assert not subject["profile"]["healthy"]
    sid = subject["id"]

    updated = client.put(
        f"/api/v1/subjects/{sid}/profile", json={"muscle_strength": {"soleus_r": 0.4}, "tau_act_scale": 2}, headers=h
    )
    assert updated.status_code == 200
    assert updated.json()["profile"]["version"] == 2
    versions = client.get(f"/api/v1/subjects/{sid}/profiles", headers=h).json()
    assert [v["version"] for v in versions] == [1, 2]
    assert versions[0]["profile"]["strength"] == 0.8  # the old version is kept as it was
    assert versions[1]["profile"]["muscle_strength"] == {"soleus_r": 0.4}

    renamed = client.patch(f"/api/v1/subjects/{sid}", json={"label": "S-001b", "notes": "left ankle"}, headers=h)
    assert renamed.json()["label"] == "S-001b" and renamed.json()["profile"]["version"] == 2
    assert client.get(f"/api/v1/subjects/{sid}", headers=h).json()["notes"] == "left ankle"
    assert client.delete(f"/api/v1/subjects/{sid}", headers=h).status_code == 204
    assert client.get(f"/api/v1/subjects/{sid}", headers=h).status_code == 404


def test_pagination(service):
    client, _, keys = service
    h = auth(keys["a"])
    for i in range(7):
        assert client.post("/api/v1/subjects", json={"label": f"S{i}"}, headers=h).status_code == 201
    page = client.get("/api/v1/subjects?limit=3&offset=5", headers=h).json()
    assert page["total"] == 7 and page["limit"] == 3 and page["offset"] == 5
    assert [s["label"] for s in page["items"]] == ["S5", "S6"]
    bad = client.get("/api/v1/subjects?limit=0", headers=h)
    assert bad.status_code == 422 and bad.json()["detail"][0]["allowed"] == "[1, 500]"


@pytest.mark.parametrize(
    ("body", "field", "needle"),
    [
        ({"label": "x", "profile": {"strength": 2.5}}, "profile.strength", "[0.0, 2.0]"),
        ({"label": "x", "profile": {"tau_act_scale": 0.1}}, "profile.tau_act_scale", "[0.25, 4.0]"),
        ({"label": "x", "profile": {"muscle_strength": {"biceps": 1.0}}}, "profile.muscle_strength", "unknown muscle"),
        ({"label": "x", "profile": {"muscle_strength": {"soleus": 3.0}}}, "profile.muscle_strength", "[0.0, 2.0]"),
        ({"label": "x", "profile": {"side_strength": {"up": 1.0}}}, "profile.side_strength", "unknown side"),
        ({"label": "x", "profile": {"wings": 1}}, "profile.wings", "Extra inputs"),
        ({"label": ""}, "label", "at least 1 character"),
    ],
)
def test_invalid_subject_is_422_naming_field_and_nothing_stored(service, body, field, needle):
    client, db, keys = service
    before = counts(db)
    r = client.post("/api/v1/subjects", json=body, headers=auth(keys["a"]))
    assert r.status_code == 422
    detail = r.json()["detail"][0]
    assert detail["field"] == field
    assert needle in detail["msg"] + detail.get("allowed", "")
    assert counts(db) == before


def test_non_finite_numbers_rejected(service):
    client, db, keys = service
    before = counts(db)
    raw = '{"label": "x", "profile": {"strength": NaN}}'
    r = client.post("/api/v1/subjects", content=raw, headers={**auth(keys["a"]), "content-type": "application/json"})
    assert r.status_code == 422
    assert r.json()["detail"][0]["field"] == "profile.strength"
    assert "finite" in r.json()["detail"][0]["msg"] and r.json()["detail"][0]["allowed"] == "[0.0, 2.0]"
    assert counts(db) == before


def test_oversized_body_is_422_and_nothing_stored(service):
    client, db, keys = service
    before = counts(db)
    r = client.post("/api/v1/subjects", json={"label": "x", "notes": "n" * 300_000}, headers=auth(keys["a"]))
    assert r.status_code == 422
    assert "max_body_bytes=200000" in r.json()["detail"][0]["msg"]
    assert counts(db) == before


def test_profile_update_rejected_keeps_version(service):
    client, _, keys = service
    h = auth(keys["a"])
    sid = client.post("/api/v1/subjects", json={"label": "x"}, headers=h).json()["id"]
    r = client.put(f"/api/v1/subjects/{sid}/profile", json={"tau_deact_scale": 9}, headers=h)
    assert r.status_code == 422 and r.json()["detail"][0]["allowed"] == "[0.25, 4.0]"
    assert len(client.get(f"/api/v1/subjects/{sid}/profiles", headers=h).json()) == 1


def test_clinic_isolation_is_404(service):
    client, db, keys = service
    a, b = auth(keys["a"]), auth(keys["b"])
    sid = client.post("/api/v1/subjects", json={"label": "A's subject"}, headers=a).json()["id"]
    job = client.post("/api/v1/jobs", json={"kind": "region", "subject_id": sid, "trials": 16}, headers=a).json()
    with db.read() as session:
        clinic_a = session.get(Subject, sid).clinic_id
    region_id = insert_square_region(db, clinic_a, sid)
    for method, path in [
        ("get", f"/api/v1/subjects/{sid}"),
        ("patch", f"/api/v1/subjects/{sid}"),
        ("put", f"/api/v1/subjects/{sid}/profile"),
        ("delete", f"/api/v1/subjects/{sid}"),
        ("get", f"/api/v1/subjects/{sid}/regions"),
        ("get", f"/api/v1/jobs/{job['id']}"),
        ("post", f"/api/v1/jobs/{job['id']}/cancel"),
        ("get", f"/api/v1/regions/{region_id}"),
        ("get", f"/api/v1/regions/{region_id}/trials.csv"),
        ("get", f"/api/v1/regions/compare?a={region_id}&b={region_id}"),
    ]:
        kwargs = {"json": {}} if method in ("patch", "put") else {}
        assert client.request(method, path, headers=b, **kwargs).status_code == 404, path
    r = client.post(f"/api/v1/regions/{region_id}/margins", json={"states": [[0, 0]]}, headers=b)
    assert r.status_code == 404
    # B cannot queue work on A's subject either, and nothing is written.
    before = counts(db)
    assert client.post("/api/v1/jobs", json={"kind": "region", "subject_id": sid}, headers=b).status_code == 404
    assert counts(db) == before
    assert client.get("/api/v1/subjects", headers=b).json()["total"] == 0
    assert client.get("/api/v1/jobs", headers=b).json()["total"] == 0
    assert client.get(f"/api/v1/subjects/{sid}", headers=a).status_code == 200


def test_job_idempotency_key_header_and_field(service):
    client, _db, keys = service
    h = auth(keys["a"])
    sid = client.post("/api/v1/subjects", json={"label": "x"}, headers=h).json()["id"]
    body = {"kind": "region", "subject_id": sid, "strategy": "adaptive", "adaptive": {"rays": 8, "rounds": 2}}
    first = client.post("/api/v1/jobs", json=body, headers={**h, "Idempotency-Key": "visit-1"})
    again = client.post("/api/v1/jobs", json=body, headers={**h, "Idempotency-Key": "visit-1"})
    assert first.status_code == 202 and again.status_code == 200
    assert first.json()["id"] == again.json()["id"]
    by_field = client.post("/api/v1/jobs", json={**body, "idempotency_key": "visit-1"}, headers=h)
    assert by_field.json()["id"] == first.json()["id"]
    other = client.post("/api/v1/jobs", json={**body, "idempotency_key": "visit-2"}, headers=h)
    assert other.status_code == 202 and other.json()["id"] != first.json()["id"]
    # The same key in another clinic is another job.
    b_sid = client.post("/api/v1/subjects", json={"label": "y"}, headers=auth(keys["b"])).json()["id"]
    b_job = client.post(
        "/api/v1/jobs", json={**body, "subject_id": b_sid}, headers={**auth(keys["b"]), "Idempotency-Key": "visit-1"}
    )
    assert b_job.status_code == 202 and b_job.json()["id"] != first.json()["id"]
    job = first.json()
    assert job["status"] == "queued" and job["params"]["profile_version"] == 1
    assert job["links"]["self"] == f"/api/v1/jobs/{job['id']}"
    listed = client.get("/api/v1/jobs?status=queued", headers=h).json()
    assert listed["total"] == 2
    cancelled = client.post(f"/api/v1/jobs/{job['id']}/cancel", headers=h).json()
    assert cancelled["status"] == "cancelled"


def test_job_validation(service):
    client, db, keys = service
    h = auth(keys["a"])
    sid = client.post("/api/v1/subjects", json={"label": "x"}, headers=h).json()["id"]
    before = counts(db)
    for body, field in [
        ({"kind": "region", "subject_id": sid, "trials": 5}, "region.trials"),
        ({"kind": "region", "subject_id": sid, "controller": "nope"}, "controller"),
        ({"kind": "region", "subject_id": sid, "adaptive": {"rays": 1}}, "region.adaptive.rays"),
        ({"kind": "paint"}, "body"),
    ]:
        r = client.post("/api/v1/jobs", json=body, headers=h)
        assert r.status_code == 422, body
        assert r.json()["detail"][0]["field"] == field, r.json()
    # The range named is the job kind's own: an evaluate job's trials start at 1, a region job's at 10.
    evaluate = client.post("/api/v1/jobs", json={"kind": "evaluate", "trials": 0}, headers=h).json()["detail"][0]
    region = client.post("/api/v1/jobs", json={"kind": "region", "subject_id": sid, "trials": 0}, headers=h)
    assert evaluate["allowed"] == "[1, 100000]" and region.json()["detail"][0]["allowed"] == "[10, 100000]"
    unknown = client.post("/api/v1/jobs", json={"kind": "evaluate", "controller": "nope"}, headers=h).json()
    assert unknown["detail"][0]["msg"] == "controller: unknown controller 'nope'"
    assert unknown["detail"][0]["allowed"] == "one of: adaptive, baseline, clinic, human_lqr, method1, method2, method3"
    assert counts(db) == before


def test_job_defaults_come_from_the_engine_configs(service):
    from engine.learn.config import TrainConfig
    from engine.region.config import AdaptiveConfig

    client, _, keys = service
    h = auth(keys["a"])
    sid = client.post("/api/v1/subjects", json={"label": "x"}, headers=h).json()["id"]
    train = client.post("/api/v1/jobs", json={"kind": "train", "name": "fresh"}, headers=h).json()["params"]
    defaults = TrainConfig()
    assert (train["method"], train["iterations"], train["envs_per_worker"]) == (1, 3000, 16)
    for name in ("method", "iterations", "envs_per_worker", "mcn_pretrain_steps", "checkpoint_every", "seed"):
        assert train[name] == getattr(defaults, name), name
    assert "out_dir" not in train  # the service's own path stays private
    body = {"kind": "region", "subject_id": sid, "strategy": "adaptive", "adaptive": {}}
    region = client.post("/api/v1/jobs", json=body, headers=h).json()["params"]
    assert (
        region["adaptive"]
        == {"rays": 32, "rounds": 6, "extra_rays": 8}
        == {k: getattr(AdaptiveConfig(), k) for k in ("rays", "rounds", "extra_rays")}
    )
    # A subject's job runs the shipped conditioned controller (the fallback is in test_subject_controller).
    assert (region["controller"], region["controller_choice"]) == (SUBJECT_CONTROLLER, "conditioned")
    assert "controller_path" not in region
    schema = client.get("/openapi.json").json()["components"]["schemas"]
    assert schema["AdaptiveParams"]["properties"]["rays"]["description"].startswith("Directions of the first pass")


def test_margins_on_a_square_region_match_hand_computation(service):
    client, db, keys = service
    h = auth(keys["a"])
    sid, region_id = subject_with_square_region(client, db, h)
    # Normalised square: x in [-0.05, 0.10], v / omega in [-0.1, 0.1].
    r = client.post(
        f"/api/v1/regions/{region_id}/margins", json={"states": [[0.0, 0.0], [0.2, 0.0], [0.0, 0.15]]}, headers=h
    )
    assert r.status_code == 200, r.text
    s = r.json()["states"]
    assert s["recoverable"] == [True, False, True]
    assert s["margin_m"] == pytest.approx([0.05, -0.10, 0.05], abs=1e-9)  # (0, 0.15): v/omega = 0.05
    assert s["xcom_m"] == pytest.approx([0.0, 0.2, 0.05])
    assert s["mos_toe_m"] == pytest.approx([0.15, -0.05, 0.10])
    assert s["mos_heel_m"] == pytest.approx([0.049, 0.249, 0.099])
    assert s["inside_lip"] == [True, False, True]

    trajectory = {"time": [0.0, 1.0, 2.0, 3.0], "com_x": [0.0, 0.05, 0.2, 0.0], "com_v": [0.0, 0.0, 0.0, 0.0]}
    t = client.post(f"/api/v1/regions/{region_id}/margins", json={"trajectory": trajectory}, headers=h).json()
    summary = t["trajectory_summary"]
    assert summary["samples"] == 4 and summary["first_exit_time_s"] == 2.0
    assert summary["min_margin_m"] == pytest.approx(-0.10) and summary["min_margin_time_s"] == 2.0
    assert summary["fraction_inside"] == pytest.approx(2 / 3)

    csv_text = "time,com_x,com_v\n0,0.0,0.0\n1,0.05,0\n2,0.2,0\n3,0,0\n"
    upload = client.post(
        f"/api/v1/regions/{region_id}/margins",
        files={"file": ("walk.csv", io.BytesIO(csv_text.encode()), "text/csv")},
        headers=h,
    ).json()
    assert upload["trajectory_summary"] == summary and upload["count"] == 4

    listed = client.get(f"/api/v1/subjects/{sid}/regions", headers=h).json()
    assert listed["total"] == 1 and listed["items"][0]["br_area"] == pytest.approx(0.15 * 0.6)
    region = client.get(f"/api/v1/regions/{region_id}", headers=h).json()
    assert region["polygons"]["br"]["type"] == "Polygon" and region["figures"]["omega_per_s"] == OMEGA


def test_margins_limits_and_validation(service):
    client, db, keys = service
    h = auth(keys["a"])
    region_id = insert_square_region(db, None, None)  # the healthy reference: visible to every clinic
    too_many = client.post(f"/api/v1/regions/{region_id}/margins", json={"states": [[0, 0]] * 1001}, headers=h)
    assert too_many.status_code == 422
    assert "max_states_per_request=1000" in too_many.json()["detail"][0]["msg"]
    nan = client.post(
        f"/api/v1/regions/{region_id}/margins",
        content='{"states": [[0, NaN]]}',
        headers={**h, "content-type": "application/json"},
    )
    assert nan.status_code == 422 and nan.json()["detail"][0]["field"] == "states[0][1]"
    both = client.post(f"/api/v1/regions/{region_id}/margins", json={}, headers=h)
    assert both.status_code == 422 and "exactly one" in both.json()["detail"][0]["msg"]
    bad_csv = client.post(
        f"/api/v1/regions/{region_id}/margins", content="t,x\n1,2\n", headers={**h, "content-type": "text/csv"}
    )
    assert bad_csv.status_code == 422
    assert bad_csv.json()["detail"][0]["msg"] == (
        "file: CSV needs columns time, com_x, com_v; missing ['time', 'com_x', 'com_v'] "
        "(or columns time_s, com_x_m, com_v_m_s, or a BDS recording)"
    )


def test_compare_two_regions(service):
    client, db, keys = service
    h = auth(keys["a"])
    _, a = subject_with_square_region(client, db, h)
    b = insert_square_region(db, None, None)
    result = client.get(f"/api/v1/regions/compare?a={a}&b={b}", headers=h).json()
    br = next(c for c in result["comparisons"] if c["polygon"] == "br")
    assert br["iou"] == pytest.approx(1.0) and br["a_exceeds_b_area"] == pytest.approx(0.0)
    assert br["area_a"] == pytest.approx(0.09)


def test_serve_bootstrap_imports_reference_or_queues_it_once(tmp_path):
    import json
    import shutil

    from service_fixtures import square_geojson

    from app.bootstrap import REFERENCE_IDEMPOTENCY_KEY, prepare
    from app.jobs.schemas import RegionJobParams
    from engine.provenance import controller_hash

    trained = tmp_path / "trained"
    (trained / "method1").mkdir(parents=True)
    shutil.copy(ROOT / "trained" / "method1" / "controller.pt", trained / "method1" / "controller.pt")
    queued_settings = settings_for(tmp_path / "queued").model_copy(update={"trained_dir": trained})
    notes = prepare(queued_settings)
    assert "method1" in notes[0] and notes[1].startswith("queued reference region job")
    assert notes[2].startswith("first user admin@localhost")  # a fresh start can be logged into at once
    again = prepare(queued_settings)
    assert again[1].endswith("pending")  # a restart does not queue it twice
    assert again[2] == "users: existing"  # ... nor create another first user
    first_key = (Path(queued_settings.data_dir) / "first-api-key.txt").read_text().strip()
    with TestClient(create_app(queued_settings)) as client:
        assert client.get("/api/v1/subjects", headers=auth(first_key)).status_code == 200
    db = migrated_database(queued_settings)
    with db.read() as session:
        jobs = session.scalars(select(Job)).all()
        assert [j.idempotency_key for j in jobs] == [REFERENCE_IDEMPOTENCY_KEY]
        reference_job = RegionJobParams.model_validate(jobs[0].params)
        assert reference_job.reference and reference_job.strategy == "dense" and reference_job.trials == 10_000
        assert reference_job.profile.is_healthy() and reference_job.subject_id is None
        assert reference_job.controller_sha256 == controller_hash(trained / "method1")
    db.dispose()

    reference = trained / "method1" / "reference"
    reference.mkdir()
    square = square_geojson(-0.05, 0.1, -0.3, 0.3)
    payload = {
        "strategy": "dense",
        "polygons": {"pbr": square, "br": square, "coverage": square},
        "figures": {"omega_per_s": OMEGA},
        "provenance": {"controller": "trained/method1"},
    }
    (reference / "region.json").write_text(json.dumps(payload))
    (reference / "trials.csv").write_text("trial,success\n0,1\n")
    imported_settings = settings_for(tmp_path / "imported").model_copy(update={"trained_dir": trained})
    assert prepare(imported_settings)[1].startswith("imported reference region")
    app = create_app(imported_settings)
    db = app.state.db
    key = new_key(db, "Clinic R", "r@example.org")
    with TestClient(app) as client:
        ref = client.get("/api/v1/regions/reference?controller=method1", headers=auth(key)).json()
        assert ref["is_reference"] and ref["br_area"] == pytest.approx(0.09)
        assert client.get(ref["links"]["trials_csv"], headers=auth(key)).text.startswith("trial,success")


def test_restart_keeps_queued_jobs_and_regions(service, tmp_path):
    client, db, keys = service
    h = auth(keys["a"])
    sid = client.post("/api/v1/subjects", json={"label": "x"}, headers=h).json()["id"]
    job_id = client.post("/api/v1/jobs", json={"kind": "region", "subject_id": sid}, headers=h).json()["id"]
    with db.read() as session:
        region_id = insert_square_region(db, session.get(Subject, sid).clinic_id, sid)
    settings = client.app.state.settings
    with TestClient(create_app(settings)) as restarted:
        assert restarted.get(f"/api/v1/jobs/{job_id}", headers=h).json()["status"] == "queued"
        assert restarted.get(f"/api/v1/regions/{region_id}", headers=h).status_code == 200


def test_margin_cache_keys_on_region_id_and_creation_time():
    from datetime import datetime

    from service_fixtures import square_geojson

    from app.models.tables import Region
    from app.services.regions import MarginCache

    def region(x1: float) -> Region:
        # Regions are written once; the same id in two databases has another creation time.
        square = square_geojson(-0.05, x1, -0.3, 0.3)
        created = datetime(2026, 12, 13, 1, 0, int(x1 * 100))
        return Region(id=1, polygons={"br": square}, figures={"omega_per_s": OMEGA}, created_at=created)

    cache = MarginCache()
    small, large = cache.get(region(0.10)), cache.get(region(0.30))
    assert small is not large
    assert small.signed_distance([[0.2, 0.0]])[0] < 0 < large.signed_distance([[0.2, 0.0]])[0]
    assert cache.get(region(0.10)) is small


def test_dashboard_forms_without_a_browser(service):
    client, _, keys = service
    sid = client.post("/api/v1/subjects", json={"label": "Dash"}, headers=auth(keys["a"])).json()["id"]
    assert "api_key" in client.get("/").text  # the login form
    assert post_form(client, "/login", {"api_key": "bk_wrong"}).status_code == 401
    logged_in = login(client, keys["a"])
    assert logged_in.status_code == 303 and "httponly" in logged_in.headers["set-cookie"].lower()
    assert keys["a"] not in logged_in.headers["set-cookie"]  # the cookie is a session token, not the key
    assert f"/subjects/{sid}" in client.get("/").text
    queued = post_form(
        client,
        f"/subjects/{sid}/jobs",
        {"controller": "method1", "strategy": "adaptive", "trials": 100},
        page=f"/subjects/{sid}",
        follow_redirects=False,
    )
    assert queued.status_code == 303
    jobs = client.get("/api/v1/jobs").json()  # the cookie authenticates the API too
    assert jobs["total"] == 1 and jobs["items"][0]["params"]["strategy"] == "adaptive"
    page = client.get(f"/subjects/{sid}").text
    assert f'data-job="{jobs["items"][0]["id"]}"' in page and "/static/plotly-" in page
    script = client.get(page.split('<script src="')[1].split('"')[0])
    assert script.status_code == 200 and len(script.text) > 1_000_000
    assert "https://cdn" not in page
    client.cookies.clear()


def test_dashboard_escapes_what_clinics_typed_and_names_what_it_cannot_find(service):
    client, db, keys = service
    label = "<script>alert(1)</script>"
    sid = client.post("/api/v1/subjects", json={"label": label}, headers=auth(keys["a"])).json()["id"]
    others = insert_square_region(db, None, None)  # a reference: every clinic sees it
    _, b_region = subject_with_square_region(client, db, auth(keys["b"]))
    login(client, keys["a"])
    for page in (client.get("/").text, client.get(f"/subjects/{sid}").text):
        assert label not in page and "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    # Another clinic's region is not found, on the compare page and in a margins query alike.
    missing = client.get(f"/compare?a={others}&b={b_region}")
    assert missing.status_code == 404 and f"region {b_region} not found" in missing.text
    assert client.get(f"/compare?a={others}&b={others}").status_code == 200
    page = f"/subjects/{sid}"
    queried = post_form(client, f"/subjects/{sid}/query", {"region_id": b_region, "states": "0, 0"}, page)
    assert queried.status_code == 200 and f"region {b_region} not found" in queried.text
    typo = post_form(client, f"/subjects/{sid}/query", {"region_id": others, "states": "0, zero"}, page)
    assert "states: line 1: expected &#39;x, v&#39;" in typo.text
    answered = post_form(client, f"/subjects/{sid}/query", {"region_id": others, "states": "0, 0\n0.2, 0"}, page)
    assert f"Margins against region #{others} (2 states)" in answered.text
    form = {"controller": "method1", "strategy": "dense", "trials": 5}
    too_many = post_form(client, f"/subjects/{sid}/jobs", form, page)
    assert too_many.status_code == 422
    assert "trials: Input should be greater than or equal to 10 (allowed 10 to 100000)" in too_many.text
    assert client.get("/subjects/999999").status_code == 404
    client.cookies.clear()


def test_margin_cache_builds_a_region_once_under_concurrent_first_requests(monkeypatch):
    import threading
    import time
    from datetime import datetime

    from service_fixtures import square_geojson

    from app.models.tables import Region
    from app.services import regions

    builds = []
    real_build = regions.RegionMargin.build

    def counting_build(*args, **kwargs):  # the real build, counted and slowed to a real region's seconds
        builds.append(1)
        time.sleep(0.3)
        return real_build(*args, **kwargs)

    monkeypatch.setattr(regions.RegionMargin, "build", counting_build)
    square = square_geojson(-0.05, 0.1, -0.3, 0.3)
    region = Region(id=7, polygons={"br": square}, figures={"omega_per_s": OMEGA}, created_at=datetime(2026, 1, 1))
    cache = regions.MarginCache()
    results = []
    threads = [threading.Thread(target=lambda: results.append(cache.get(region))) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(builds) == 1 and len(results) == 8 and all(r is results[0] for r in results)


def test_lookup_cache_expires_and_evicts():
    now = [0.0]
    cache = LookupCache(ttl=5.0, size=2, clock=lambda: now[0])
    cache.put("a", 1)
    cache.put("b", 2)
    assert cache.get("a") == 1  # a is now the most recent
    cache.put("c", 3)
    assert cache.get("b") is None and cache.get("a") == 1 and cache.get("c") == 3
    now[0] = 5.0
    assert cache.get("a") is None and cache.get("c") is None
    off = LookupCache(ttl=0.0)
    off.put("a", 1)
    assert off.get("a") is None


def test_cached_lookups_never_outlive_a_deleted_subject_or_a_revoked_key(service):
    client, db, keys = service
    h = auth(keys["a"])
    sid, region_id = subject_with_square_region(client, db, h)
    url = f"/api/v1/regions/{region_id}/margins"
    assert client.post(url, json={"states": [[0.0, 0.0]]}, headers=h).status_code == 200  # now cached
    assert client.post(url, json={"states": [[0.0, 0.0]]}, headers=auth(keys["b"])).status_code == 404
    assert client.delete(f"/api/v1/subjects/{sid}", headers=h).status_code == 204
    assert client.post(url, json={"states": [[0.0, 0.0]]}, headers=h).status_code == 404

    with db.write() as session:
        assert revoke(session, keys["a"])
    assert client.get("/api/v1/subjects", headers=h).status_code == 200  # remembered for lookup_cache_seconds
    client.app.state.lookups.clear()  # what the expiry does after at most lookup_cache_seconds
    assert client.get("/api/v1/subjects", headers=h).status_code == 401


PROFILES = FROZEN_REGIONS / "profiles"


def region_payload(directory: Path) -> dict:
    return {"region": json.loads((directory / "region.json").read_text())}


def finish_region_job(db, job_id: int, directory: Path) -> int:
    """Store a shipped region as the outcome of a queued region job (as the worker would): the region's id."""
    with db.write() as session:
        job = session.get(Job, job_id)
        job.status = "succeeded"
        return store_outcome(session, job, region_payload(directory))["region_id"]


METHOD1_REGION = {"kind": "region", "controller": "method1", "trials": 1000}


def test_region_summary_waits_for_its_matched_reference_then_reads_against_it(service):
    client, db, keys = service
    h = auth(keys["a"])
    # method1, whose shipped reference is the fallback until the matched one is computed (the conditioned
    # controller a subject's job runs by default ships none).
    sid = client.post("/api/v1/subjects", json={"label": "weak", "profile": {"strength": 0.7}}, headers=h).json()["id"]
    job = client.post("/api/v1/jobs", json=METHOD1_REGION | {"subject_id": sid}, headers=h).json()
    with db.read() as session:
        assert session.scalar(select(func.count()).select_from(Job)) == 1
    unmatched = insert_shipped_region(db, FROZEN_REGIONS / "reference", None, None, reference=True)

    region_id = finish_region_job(db, job["id"], PROFILES / "weak30")
    with db.read() as session:
        queued = session.scalars(select(Job).where(Job.id != job["id"])).all()
    assert len(queued) == 1  # the matched healthy reference, queued by storing the region
    reference_params = queued[0].params
    assert reference_params["reference"] and reference_params["subject_id"] is None
    assert reference_params["trials"] == 1000 and reference_params["seed"] == 0
    assert reference_params["strategy"] == "dense" and reference_params["profile"]["strength"] == 1.0

    pending = client.get(f"/api/v1/regions/{region_id}", headers=h).json()["summary"]
    assert pending["reference_status"] == "pending" and pending["pending_job_id"] == queued[0].id
    assert pending["reference_id"] == unmatched and pending["reference_trials"] == 10_000
    assert "not a fair comparison" in pending["note"] and "fewer points is smaller" in pending["note"]
    assert "sampled with fewer trials than the reference, looks worse than it is" in pending["note"]
    assert pending["area_pct_of_reference"] == pytest.approx(54.7, abs=0.1)

    reference_id = finish_region_job(db, queued[0].id, PROFILES / "healthy")
    with db.read() as session:  # no further job: a reference needs no reference
        assert session.scalar(select(func.count()).select_from(Job)) == 2
    matched = client.get(f"/api/v1/regions/{region_id}", headers=h).json()["summary"]
    assert matched["reference_status"] == "matched" and matched["reference_id"] == reference_id
    assert matched["note"] == ""
    assert matched["area_pct_of_reference"] == pytest.approx(89.1, abs=0.1)
    assert matched["reading"] == "reduced" and matched["limiting_figure"] == "backward reach"
    assert "80%" in matched["thresholds"]
    assert matched["reach"]["backward_cm"] == pytest.approx(2.65, abs=0.01)
    assert matched["reference_reach"]["backward_cm"] == pytest.approx(4.4, abs=0.05)
    assert matched["foot_length_cm"] == pytest.approx(19.9)
    assert matched["lost"]["moving_backward_pct"] > matched["lost"]["moving_forward_pct"]

    # A restart finds nothing missing.
    assert ensure_matched_references(db) == "matched references: none missing"

    # A second region sampled the same way reuses the reference: nothing more is queued.
    job2 = client.post("/api/v1/jobs", json=METHOD1_REGION | {"subject_id": sid}, headers=h).json()
    finish_region_job(db, job2["id"], PROFILES / "left_weak30")
    with db.read() as session:
        assert session.scalar(select(func.count()).select_from(Job)) == 3


def test_typed_states_accept_commas_semicolons_spaces_and_tabs():
    from app.core.errors import InputError
    from app.services.recordings.margins_input import from_state_lines

    parsed = from_state_lines("0.01, 0.2\n0.02\t-0.1\n  0.03   0.4 \n\n0.04 ;0.5\n1e-3,-2", 10)
    assert parsed.tolist() == [[0.01, 0.2], [0.02, -0.1], [0.03, 0.4], [0.04, 0.5], [0.001, -2.0]]
    for typo in ("0.1,,0.2", "1 2 3", "0.1"):
        with pytest.raises(InputError, match="line 1"):
            from_state_lines(typo, 10)


def test_serve_start_queues_the_matched_reference_of_a_region_stored_without_one(service):
    client, db, keys = service
    h = auth(keys["a"])
    sid = client.post("/api/v1/subjects", json={"label": "old"}, headers=h).json()["id"]
    job = client.post("/api/v1/jobs", json={"kind": "region", "subject_id": sid, "trials": 1000}, headers=h).json()
    region_id = finish_region_job(db, job["id"], PROFILES / "weak30")
    with db.write() as session:  # as stored before the service queued matched references itself
        session.execute(delete(Job).where(Job.id != job["id"]))
    assert client.get(f"/api/v1/regions/{region_id}", headers=h).json()["summary"]["reference_status"] == "missing"
    note = ensure_matched_references(db)
    assert note.startswith("matched references: queued jobs [")
    assert ensure_matched_references(db) == "matched references: none missing"  # queued once
    assert client.get(f"/api/v1/regions/{region_id}", headers=h).json()["summary"]["reference_status"] == "pending"
