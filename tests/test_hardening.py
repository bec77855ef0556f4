"""Issue 15 over a real SQLite file: every bad input of the fuzzer's list is a 422 naming the field; dashboard
sessions and CSRF; security headers and local docs; roles, keys, quotas, fair claims; clinics' controllers
kept apart; a deleted subject's jobs cancelled; /health; short job errors."""

from __future__ import annotations

import json

import pytest
from fastapi.testclient import TestClient
from service_fixtures import csrf_token, login, migrated_database, new_key, post_form, settings_for
from sqlalchemy import func, select

from app.jobs import queue
from app.jobs.executor import client_error
from app.main import create_app
from app.models.service import DashboardSession
from app.models.tables import Controller, Job, Subject

HUGE = 2**63  # one past the largest 64-bit id


@pytest.fixture()
def service(tmp_path):
    settings = settings_for(tmp_path, max_active_jobs=3, max_trials=5000, max_sim_workers=2, max_train_envs=32)
    db = migrated_database(settings)
    keys = {
        "a": new_key(db, "Clinic A", "a@example.org"),
        "b": new_key(db, "Clinic B", "b@example.org"),
        "nurse": new_key(db, "Clinic A", "nurse@example.org", role="clinician"),
    }
    with TestClient(create_app(settings)) as client:
        yield client, db, keys
    db.dispose()


def auth(key: str) -> dict:
    return {"X-API-Key": key}


def subject_of(client, key: str) -> int:
    return client.post("/api/v1/subjects", json={"label": "s"}, headers=auth(key)).json()["id"]


def jobs_count(db) -> int:
    with db.read() as session:
        return session.scalar(select(func.count()).select_from(Job))


def detail(response) -> dict:
    assert response.status_code == 422, response.text
    return response.json()["detail"][0]


# ---- bad input: 422 naming the field ---------------------------------------------------------------------


def test_ids_past_64_bits_are_422_anywhere(service):
    client, db, keys = service
    h = auth(keys["a"])
    sid = subject_of(client, keys["a"])
    for path, field in [
        (f"/api/v1/subjects/{HUGE}", "subject_id"),
        (f"/api/v1/jobs/{HUGE}", "job_id"),
        (f"/api/v1/regions/{HUGE}", "region_id"),
        (f"/api/v1/regions/compare?a=1&b={HUGE}", "b"),
        (f"/api/v1/regions?subject_id={HUGE}", "subject_id"),
        (f"/api/v1/regions.geojson?region_id={HUGE}", "region_id[0]"),
        (f"/api/v1/subjects/{sid}/recordings/{HUGE}", "recording_id"),
    ]:
        d = detail(client.get(path, headers=h))
        assert d["field"] == field and d["allowed"] == f"[1, {HUGE - 1}]", (path, d)
    before = jobs_count(db)
    body = detail(client.post("/api/v1/jobs", json={"kind": "region", "subject_id": HUGE}, headers=h))
    assert body["field"] == "region.subject_id" and body["allowed"] == f"[1, {HUGE - 1}]"
    assert jobs_count(db) == before
    margins = detail(client.post(f"/api/v1/regions/{HUGE}/margins", json={"states": [[0, 0]]}, headers=h))
    assert margins["field"] == "region_id"


def test_a_lone_surrogate_is_a_422_not_a_crash(service):
    client, db, keys = service
    h = {**auth(keys["a"]), "content-type": "application/json"}
    for raw, field in [
        ('{"label": "\\ud800"}', "label"),
        ('{"label": "x", "notes": "a\\udfffb"}', "notes"),
        ('{"label": "x", "\\ud800": 1}', "\ufffd"),  # an unknown field named by a lone surrogate
        ('{"label": "x", "profile": {"muscle_strength": {"\\ud800": 1.0}}}', "profile.muscle_strength"),
    ]:
        r = client.post("/api/v1/subjects", content=raw.encode(), headers=h)
        assert detail(r)["field"] in (field, "body"), raw  # valid JSON back, never the 500 it was
    job = client.post("/api/v1/jobs", content=b'{"kind": "evaluate", "idempotency_key": "\\ud800"}', headers=h)
    assert detail(job)["field"] == "evaluate.idempotency_key"
    with db.read() as session:
        assert session.scalar(select(func.count()).select_from(Subject)) == 0


def test_patch_label_null_is_422_and_notes_null_clears(service):
    client, _, keys = service
    h = auth(keys["a"])
    sid = client.post("/api/v1/subjects", json={"label": "keep", "notes": "n"}, headers=h).json()["id"]
    d = detail(client.patch(f"/api/v1/subjects/{sid}", json={"label": None}, headers=h))
    assert d["field"] == "label" and "cannot be null" in d["msg"]
    cleared = client.patch(f"/api/v1/subjects/{sid}", json={"notes": None}, headers=h).json()
    assert cleared["label"] == "keep" and cleared["notes"] is None


def test_loose_numbers_are_422(service):
    client, _, keys = service
    h = auth(keys["a"])
    for body, field in [
        ({"label": "x", "profile": {"strength": "0.1"}}, "profile.strength"),
        ({"label": "x", "profile": {"strength": True}}, "profile.strength"),
        ({"label": "x", "profile": {"muscle_strength": {"soleus": "1"}}}, "profile.muscle_strength.soleus"),
    ]:
        assert detail(client.post("/api/v1/subjects", json=body, headers=h))["field"] == field
    sid = subject_of(client, keys["a"])
    trials = client.post("/api/v1/jobs", json={"kind": "region", "subject_id": sid, "trials": "100"}, headers=h)
    assert detail(trials)["field"] == "region.trials"
    seed = client.post("/api/v1/jobs", json={"kind": "evaluate", "seed": True}, headers=h)
    assert detail(seed)["field"] == "evaluate.seed"
    state = client.post("/api/v1/regions/1/margins", json={"states": [["0.1", 0]]}, headers=h)
    assert detail(state)["field"] == "states[0][0]"
    assert (
        client.post("/api/v1/subjects", json={"label": "x", "profile": {"strength": 1}}, headers=h).status_code == 201
    )


def test_odd_margins_bodies_are_422(service):
    client, _, keys = service
    h = {**auth(keys["a"]), "content-type": "application/json"}
    url = "/api/v1/regions/1/margins"
    for body in ({"trajectory": [1]}, {"trajectory": "x"}, {"trajectory": 3}, {"states": "x"}, "x", 3, [1, 2]):
        r = client.post(url, content=json.dumps(body), headers=h)
        assert r.status_code == 422, (body, r.text)
        assert r.json()["detail"][0]["field"] in ("trajectory", "states", "body"), (body, r.json())
    deep = "[" * 100_000 + "]" * 100_000
    nested = client.post(url, content=deep, headers=h)
    assert detail(nested)["field"] == "body" and "nested too deeply" in detail(nested)["msg"]
    for path in ("/api/v1/subjects", "/api/v1/jobs"):
        assert detail(client.post(path, content=deep, headers=h))["field"] == "body"


def test_bad_tables_are_422(service):
    client, _, keys = service
    h = {**auth(keys["a"]), "content-type": "text/csv"}
    url = "/api/v1/regions/1/margins"
    for text, needle in [
        ("time,com_x,com_v\n0," + "1" * 200_000 + ",0\n", "non-finite"),
        ("time,com_x,com_v\r0,0.0,0.0\r1,0.01,0.0\r", None),  # bare carriage returns: read as line ends
        ("time,com_x,com_v\n0,1_0,0\n", "not a plain number"),
        ("time,com_x,com_v\n0,\u0661,0\n", "not a plain number"),  # an Arabic-Indic digit
        ("time,com_x,com_x,com_v\n0,0,0,0\n", "more than once"),
        ("time,com_x,com_v\n0,0\n", "values"),
    ]:
        r = client.post(url, content=text.encode(), headers=h)
        if needle is None:
            assert r.status_code in (404, 422), r.text  # parsed; region 1 does not exist for this clinic
            continue
        d = detail(r)
        assert d["field"] == "file" and needle in d["msg"], (text[:40], d)


def test_timestamps_carry_their_zone_and_every_openapi_ref_resolves(service):
    client, _, keys = service
    subject = client.post("/api/v1/subjects", json={"label": "t"}, headers=auth(keys["a"])).json()
    assert subject["created_at"].endswith(("Z", "+00:00")), subject["created_at"]
    document = client.get("/openapi.json").json()
    refs = set()

    def walk(node):
        if isinstance(node, dict):
            if isinstance(node.get("$ref"), str):
                refs.add(node["$ref"])
            for value in node.values():
                walk(value)
        elif isinstance(node, list):
            for value in node:
                walk(value)

    walk(document)
    components = document["components"]["schemas"]
    missing = [r for r in refs if r.split("/")[-1] not in components]
    assert missing == [] and "#/components/schemas/Trajectory" in refs


def test_dashboard_job_form_rejects_odd_controllers_and_huge_ids(service):
    client, db, keys = service
    sid = subject_of(client, keys["a"])
    assert login(client, keys["a"]).status_code == 303
    page = f"/subjects/{sid}"
    before = jobs_count(db)
    for controller in ("../../etc", "a b"):
        form = {"controller": controller, "strategy": "dense", "trials": 100}
        r = post_form(client, f"/subjects/{sid}/jobs", form, page)
        assert r.status_code == 422 and "controller" in r.text and "should match pattern" in r.text
    huge = post_form(client, f"/subjects/{HUGE}/jobs", {"controller": "method1", "strategy": "dense", "trials": 100})
    assert huge.status_code == 422 and huge.json()["detail"][0]["field"] == "subject_id"
    assert client.get(f"/subjects/{HUGE}").status_code == 422
    assert jobs_count(db) == before


# ---- sessions, CSRF, headers, docs ----------------------------------------------------------------------


def test_login_needs_the_forms_token_and_opens_a_server_side_session(service):
    client, db, keys = service
    client.get("/")
    assert client.post("/login", data={"api_key": keys["a"]}).status_code == 403  # no token: login CSRF
    assert client.post("/login", data={"api_key": keys["a"], "csrf_token": "x" * 43}).status_code == 403
    with db.read() as session:
        assert session.scalar(select(func.count()).select_from(DashboardSession)) == 0
    r = login(client, keys["a"])
    cookie = r.headers["set-cookie"]
    assert r.status_code == 303 and "balance_session=" in cookie and keys["a"] not in cookie
    assert "httponly" in cookie.lower() and "samesite=strict" in cookie.lower() and "max-age=43200" in cookie.lower()
    with db.read() as session:
        assert session.scalar(select(func.count()).select_from(DashboardSession)) == 1
    # The cookie reads the API; it cannot write through it (a write needs the key in the header).
    assert client.get("/api/v1/subjects").status_code == 200
    assert client.post("/api/v1/subjects", json={"label": "via cookie"}).status_code == 401
    # Logout deletes the session: a copy of the cookie is worth nothing afterwards.
    stolen = client.cookies.get("balance_session")
    assert post_form(client, "/logout", {}, follow_redirects=False).status_code == 303
    with db.read() as session:
        assert session.scalar(select(func.count()).select_from(DashboardSession)) == 0
    client.cookies.set("balance_session", stolen)
    assert client.get("/api/v1/subjects").status_code == 401
    assert "api_key" in client.get("/").text  # the login form again


def test_a_post_from_another_origin_or_without_the_token_is_refused(service):
    client, db, keys = service
    sid = subject_of(client, keys["a"])
    login(client, keys["a"])
    page = client.get(f"/subjects/{sid}").text
    token = csrf_token(page)
    form = {"controller": "method1", "strategy": "dense", "trials": 100}
    before = jobs_count(db)
    other_port = {"Origin": "http://testserver:8081"}  # another port of the same host: same-site, not same-origin
    assert (
        client.post(f"/subjects/{sid}/jobs", data={**form, "csrf_token": token}, headers=other_port).status_code == 403
    )
    cross_site = {"Sec-Fetch-Site": "same-site"}
    assert (
        client.post(f"/subjects/{sid}/jobs", data={**form, "csrf_token": token}, headers=cross_site).status_code == 403
    )
    assert client.post(f"/subjects/{sid}/jobs", data=form).status_code == 403  # no token
    pre_session = client.cookies.get("balance_csrf")
    assert client.post(f"/subjects/{sid}/jobs", data={**form, "csrf_token": pre_session}).status_code == 403
    assert jobs_count(db) == before
    same = {"Origin": "http://testserver"}
    ok = client.post(f"/subjects/{sid}/jobs", data={**form, "csrf_token": token}, headers=same, follow_redirects=False)
    assert ok.status_code == 303 and jobs_count(db) == before + 1


def test_security_headers_and_docs_from_local_assets(service):
    client, _, _ = service
    for path in ("/", "/api/v1/health", "/docs", "/openapi.json"):
        r = client.get(path)
        csp = r.headers["content-security-policy"]
        assert "frame-ancestors 'none'" in csp and "script-src 'self' 'nonce-" in csp and "object-src 'none'" in csp
        assert r.headers["x-content-type-options"] == "nosniff" and r.headers["x-frame-options"] == "DENY"
        assert r.headers["referrer-policy"] == "same-origin"
        assert "strict-transport-security" not in r.headers  # plain HTTP here
    assert client.get("/api/v1/health").headers["cache-control"] == "no-store"
    page = client.get("/").text
    nonce = client.get("/").headers["content-security-policy"].split("'nonce-")[1].split("'")[0]
    assert nonce and nonce not in page  # a fresh nonce per response
    for path in ("/docs", "/redoc"):
        html = client.get(path).text
        assert "cdn" not in html.lower() and "http" not in html.replace("http-equiv", "")
        scripts = [s.split('"')[0] for s in html.split('src="')[1:]]
        assert scripts and all(s.startswith("/static/docs/") for s in scripts), scripts
        for script in scripts:
            asset = client.get(script)
            assert asset.status_code == 200 and len(asset.content) > 500_000
    docs = client.get("/docs")
    nonce = docs.headers["content-security-policy"].split("'nonce-")[1].split("'")[0]
    assert f'<script nonce="{nonce}">' in docs.text


# ---- roles, keys, quotas, fairness ------------------------------------------------------------------------


def test_roles_keys_listing_and_revocation(service):
    client, _, keys = service
    nurse, admin = auth(keys["nurse"]), auth(keys["a"])
    train = {"kind": "train", "name": "mine", "iterations": 1}
    assert client.post("/api/v1/jobs", json=train, headers=nurse).status_code == 403
    assert client.get("/api/v1/keys", headers=nurse).status_code == 403
    listed = client.get("/api/v1/keys", headers=admin).json()
    assert [(k["email"], k["role"]) for k in listed] == [("a@example.org", "admin"), ("nurse@example.org", "clinician")]
    assert all(len(k["prefix"]) == 10 and k["revoked_at"] is None for k in listed)
    b_keys = client.get("/api/v1/keys", headers=auth(keys["b"])).json()
    assert [k["email"] for k in b_keys] == ["b@example.org"]  # another clinic's keys are not listed ...
    assert client.post(f"/api/v1/keys/{listed[1]['id']}/revoke", headers=auth(keys["b"])).status_code == 404  # nor hit
    # Revoking the nurse's key ends the nurse's dashboard session too.
    login(client, keys["nurse"])
    assert client.get("/api/v1/subjects").status_code == 200
    revoked = client.post(f"/api/v1/keys/{listed[1]['id']}/revoke", headers=admin).json()
    assert revoked["revoked_at"] is not None
    assert client.get("/api/v1/subjects", headers=nurse).status_code == 401
    assert client.get("/api/v1/subjects").status_code == 401


def test_quotas_are_settings_and_name_the_limit(service):
    client, db, keys = service
    h = auth(keys["a"])
    sid = subject_of(client, keys["a"])
    d = detail(client.post("/api/v1/jobs", json={"kind": "region", "subject_id": sid, "trials": 6000}, headers=h))
    assert d["field"] == "region.trials" and d["allowed"] == "[10, 5000]" and "max_trials=5000" in d["msg"]
    d = detail(client.post("/api/v1/jobs", json={"kind": "evaluate", "sim_workers": 3}, headers=h))
    assert d["field"] == "sim_workers" and d["allowed"] == "[1, 2]"
    d = detail(client.post("/api/v1/jobs", json={"kind": "train", "name": "big", "envs_per_worker": 64}, headers=h))
    assert d["field"] == "envs_per_worker" and "max_train_envs=32" in d["msg"]
    d = detail(client.post("/api/v1/jobs", json={"kind": "train", "name": "long", "iterations": 10**6}, headers=h))
    assert d["field"] == "iterations" and d["allowed"] == "[1, 5000]"
    for _ in range(3):
        assert client.post("/api/v1/jobs", json={"kind": "evaluate", "trials": 1}, headers=h).status_code == 202
    full = client.post("/api/v1/jobs", json={"kind": "evaluate", "trials": 1}, headers=h)
    assert full.status_code == 429 and "max_active_jobs=3" in full.json()["detail"][0]["msg"]
    assert full.headers["retry-after"]
    # Another clinic's quota is its own.
    assert (
        client.post("/api/v1/jobs", json={"kind": "evaluate", "trials": 1}, headers=auth(keys["b"])).status_code == 202
    )
    assert jobs_count(db) == 4


def test_claims_are_fair_across_clinics(service):
    client, db, keys = service
    app_settings = client.app.state.settings
    for key, count in (("a", 3), ("b", 2)):
        for _ in range(count):
            assert (
                client.post("/api/v1/jobs", json={"kind": "evaluate", "trials": 1}, headers=auth(keys[key])).status_code
                == 202
            )
    with db.read() as session:
        owner = {j.id: j.clinic_id for j in session.scalars(select(Job))}
    a, b = sorted(set(owner.values()))
    order = []
    while (job := queue.claim(db, "test-worker", app_settings.lease_seconds)) is not None:
        order.append(owner[job.id])
    # A's three were queued first, yet B's two are not left for last: the clinics take turns.
    assert order == [a, b, a, b, a], order


# ---- controllers kept apart ---------------------------------------------------------------------------


def test_train_names_are_per_clinic_reserved_at_submission_and_private(service):
    client, db, keys = service
    body = {"kind": "train", "name": "shared1", "iterations": 1, "seed": 1}
    first_a = client.post("/api/v1/jobs", json=body, headers=auth(keys["a"]))
    first_b = client.post("/api/v1/jobs", json={**body, "seed": 2}, headers=auth(keys["b"]))
    assert first_a.status_code == first_b.status_code == 202
    again = detail(client.post("/api/v1/jobs", json=body, headers=auth(keys["a"])))
    assert again["field"] == "name" and "being trained" in again["msg"]
    shipped = detail(client.post("/api/v1/jobs", json={**body, "name": "method1"}, headers=auth(keys["a"])))
    assert "exists" in shipped["msg"]
    with db.read() as session:
        a_job, b_job = session.get(Job, first_a.json()["id"]), session.get(Job, first_b.json()["id"])
        assert a_job.params["out_dir"] != b_job.params["out_dir"]
        assert (
            a_job.params["out_dir"].endswith(f"job-{a_job.id}")
            and f"clinic-{a_job.clinic_id}" in a_job.params["out_dir"]
        )
        reserved = session.scalars(select(Controller).where(Controller.name == "shared1")).all()
        assert sorted((c.clinic_id, c.status) for c in reserved) == sorted(
            [(a_job.clinic_id, "training"), (b_job.clinic_id, "training")]
        )
    names = [c["name"] for c in client.get("/api/v1/controllers", headers=auth(keys["a"])).json()]
    assert names.count("shared1") == 1 and "method1" in names
    # A training controller is not usable yet, and never by another clinic.
    use = {"kind": "evaluate", "controller": "shared1"}
    assert detail(client.post("/api/v1/jobs", json=use, headers=auth(keys["a"])))["field"] == "controller"
    # A cancelled train job frees its name.
    client.post(f"/api/v1/jobs/{a_job.id}/cancel", headers=auth(keys["a"]))
    assert client.post("/api/v1/jobs", json=body, headers=auth(keys["a"])).status_code == 202


def test_pinned_controller_hash_is_checked_when_the_job_starts(tmp_path):
    import shutil

    from service_fixtures import ROOT

    from app.jobs.tasks import ControllerChanged, run_task
    from engine.provenance import controller_hash

    directory = tmp_path / "mine"
    directory.mkdir()
    shutil.copy(ROOT / "trained" / "method1" / "controller.pt", directory / "controller.pt")
    params = {
        "kind": "evaluate",
        "controller": "mine",
        "trials": 1,
        "seed": 0,
        "sim_workers": 1,
        "controller_path": str(directory),
        "controller_sha256": controller_hash(directory),
    }
    with (directory / "controller.pt").open("ab") as f:
        f.write(b"tampered")  # the file changes after the job was queued
    with pytest.raises(ControllerChanged, match="changed since the job was queued"):
        run_task("evaluate", params, lambda fraction, message: None)
    (directory / "controller.pt").unlink()
    with pytest.raises(ControllerChanged, match="missing"):
        run_task("evaluate", params, lambda fraction, message: None)


# ---- jobs: deleted subjects, short errors, health ------------------------------------------------------


def test_deleting_a_subject_cancels_its_jobs(service):
    client, db, keys = service
    h = auth(keys["a"])
    sid = subject_of(client, keys["a"])
    queued = client.post("/api/v1/jobs", json={"kind": "region", "subject_id": sid}, headers=h).json()
    running = client.post("/api/v1/jobs", json={"kind": "evaluate", "subject_id": sid}, headers=h).json()
    claimed = queue.claim(db, "w", 30)
    assert claimed is not None and claimed.id == queued["id"]  # the oldest: now running
    assert client.delete(f"/api/v1/subjects/{sid}", headers=h).status_code == 204
    first, second = (client.get(f"/api/v1/jobs/{j['id']}", headers=h).json() for j in (queued, running))
    assert first["status"] == "running" and first["cancel_requested"] and "subject was deleted" in first["message"]
    assert second["status"] == "cancelled" and "subject was deleted" in second["message"]
    assert first["subject_id"] is None and second["subject_id"] is None


def test_client_errors_are_short_and_free_of_sql(service):
    from sqlalchemy.exc import IntegrityError

    _, db, _ = service
    with pytest.raises(IntegrityError) as raised, db.write() as session:
        session.add(Subject(clinic_id=999_999, label="x"))
        session.flush()
    text = client_error(raised.value)
    assert "INSERT" not in text and "subjects" not in text and text.startswith("IntegrityError")
    long = client_error(ValueError("x" * 1000 + "\nTraceback ..."))
    assert len(long) <= 300 and "Traceback" not in long


def test_health_says_degraded_without_a_live_worker(service):
    client, db, keys = service
    down = client.get("/api/v1/health")
    assert down.status_code == 503 and down.json()["status"] == "degraded"
    assert down.json()["workers_alive"] == 0 and "no worker" in down.json()["problems"][0]
    client.post("/api/v1/jobs", json={"kind": "evaluate", "trials": 1}, headers=auth(keys["a"]))
    queue.register_worker(db, "w1", "here", 1)
    up = client.get("/api/v1/health").json()
    assert up["status"] == "ok" and up["workers_alive"] == 1 and up["queued"] == 1
    assert up["oldest_queued_s"] is not None and up["oldest_queued_s"] >= 0 and up["expired_leases"] == 0


# ---- the command line: keys list, users revoke; the first key stays out of the log ----------------------


def test_keys_list_and_users_revoke_from_the_command_line(tmp_path, capsys):
    from app.cli import main

    settings = settings_for(tmp_path)
    db = migrated_database(settings)
    key = new_key(db, "Clinic C", "c@example.org", role="clinician")
    new_key(db, "Clinic D", "d@example.org")
    data = ["--data-dir", str(settings.data_dir)]
    assert main(["keys", "list", "--json", *data]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert [(k["clinic"], k["email"], k["role"], k["revoked_at"]) for k in listed] == [
        ("Clinic C", "c@example.org", "clinician", None),
        ("Clinic D", "d@example.org", "admin", None),
    ]
    assert all(key not in json.dumps(k) for k in listed) and listed[0]["prefix"] == key[:10]
    assert main(["users", "revoke", "--email", "c@example.org", "--json", *data]) == 0
    assert json.loads(capsys.readouterr().out) == {"revoked": [listed[0]["id"]]}
    assert main(["keys", "list", "--active", "--clinic", "Clinic C", "--json", *data]) == 0
    assert json.loads(capsys.readouterr().out) == []
    assert main(["users", "revoke", "--key-id", str(listed[1]["id"]), "--json", *data]) == 0
    assert json.loads(capsys.readouterr().out) == {"revoked": [listed[1]["id"]]}
    with TestClient(create_app(settings)) as client:
        assert client.get("/api/v1/subjects", headers=auth(key)).status_code == 401
    db.dispose()


def test_the_first_key_goes_to_its_file_only(tmp_path):
    from app.bootstrap import ensure_first_user

    settings = settings_for(tmp_path)
    db = migrated_database(settings)
    note = ensure_first_user(db, settings)
    path = settings.data_dir / "first-api-key.txt"
    key = path.read_text().strip()
    assert key.startswith("bk_") and key not in note and str(path) in note
    assert path.stat().st_mode & 0o777 == 0o600
    with TestClient(create_app(settings)) as client:  # an admin: may list the keys
        assert client.get("/api/v1/keys", headers=auth(key)).status_code == 200
    db.dispose()
