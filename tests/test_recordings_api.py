"""Recordings, exports and the margins endpoint's file inputs, over the real app and a real SQLite file."""

from __future__ import annotations

import csv
import io
import json
import subprocess
import sys

import numpy as np
import pytest
from c3d_files import DATA, bds_columns, write_bds_as_c3d
from fastapi.testclient import TestClient
from service_fixtures import ROOT, insert_square_region, migrated_database, new_key, settings_for

from app.main import create_app
from app.models.recordings import Recording
from app.models.tables import Subject

SAMPLES = {"BDS00001": (54.2, 1.575), "BDS00043": (68.35, 1.64)}  # mass (kg), height (m): BDSinfo-selected.txt
ANKLE = -0.12  # m on the platform's AP axis: the COM then sits a few cm ahead of it, as in quiet standing


@pytest.fixture()
def service(tmp_path):
    settings = settings_for(tmp_path)
    db = migrated_database(settings)
    keys = {"a": new_key(db, "Clinic A", "a@example.org"), "b": new_key(db, "Clinic B", "b@example.org")}
    with TestClient(create_app(settings)) as client:
        yield client, db, {k: {"X-API-Key": v} for k, v in keys.items()}
    db.dispose()


def subject_and_region(client, db, headers) -> tuple[int, int]:
    sid = client.post("/api/v1/subjects", json={"label": "R-1"}, headers=headers).json()["id"]
    with db.read() as session:
        clinic_id = session.get(Subject, sid).clinic_id
    return sid, insert_square_region(db, clinic_id, sid)


def upload(client, headers, sid, name, content, **fields):
    form = {"ankle_ap_m": str(ANKLE), **{k: str(v) for k, v in fields.items()}}
    return client.post(
        f"/api/v1/subjects/{sid}/recordings", files={"file": (name, content)}, data=form, headers=headers
    )


@pytest.mark.parametrize("name", SAMPLES)
def test_upload_a_bds_sample_both_methods_and_margins(service, name):
    client, db, h = service
    sid, region_id = subject_and_region(client, db, h["a"])
    mass, height = SAMPLES[name]
    created = upload(
        client, h["a"], sid, f"{name}.txt", (DATA / f"{name}.txt").read_bytes(), mass_kg=mass, height_m=height
    )
    assert created.status_code == 201, created.text
    rec = created.json()
    assert rec["source"] == "bds" and rec["samples"] == 6000 and rec["rate_hz"] == pytest.approx(100)
    assert rec["label"] == f"{name}.txt" and rec["reader"] == {"format": "bds"}
    cop_mean = bds_columns(name)[:, 7].mean() / 100 - ANKLE  # the COP's mean relative to the ankle (m)
    for method, figures in rec["figures"]["methods"].items():
        assert abs(figures["x_m"]["mean"] - cop_mean) < 0.01, method
    detail = client.get(f"{rec['links']['self']}?region_id={region_id}", headers=h["a"]).json()
    for method, trace in detail["traces"].items():
        x, v = np.array(trace["x_m"]), np.array(trace["v_m_s"])
        assert np.isfinite(x).all() and np.isfinite(v).all() and len(trace["margin_m"]) == len(x)
        assert abs(x.mean() - cop_mean) < 0.01, method  # within 1 cm of the COP's mean
        summary = detail["margins"][method]
        inside = np.array(trace["margin_m"]) > 0
        assert summary["samples"] == len(x) and summary["fraction_inside"] == pytest.approx(inside.mean(), abs=0.01)
        assert summary["min_margin_m"] == pytest.approx(min(trace["margin_m"]))
    listed = client.get(f"/api/v1/subjects/{sid}/recordings?region_id={region_id}", headers=h["a"]).json()
    assert listed["total"] == 1 and listed["items"][0]["margins"] == detail["margins"]
    assert "traces" not in listed["items"][0]
    table = client.get(f"{rec['links']['margins_csv']}?region_id={region_id}&method=force_integration", headers=h["a"])
    rows = list(csv.DictReader(io.StringIO(table.text)))
    assert table.status_code == 200 and len(rows) == len(detail["traces"]["force_integration"]["x_m"])
    assert float(rows[0]["margin_m"]) == pytest.approx(detail["traces"]["force_integration"]["margin_m"][0])


def test_upload_a_c3d_file_written_with_ezc3d(service, tmp_path):
    client, db, h = service
    sid, _ = subject_and_region(client, db, h["a"])
    mass, height = SAMPLES["BDS00001"]
    bds = upload(
        client, h["a"], sid, "BDS00001.txt", (DATA / "BDS00001.txt").read_bytes(), mass_kg=mass, height_m=height
    )
    path = write_bds_as_c3d("BDS00001", tmp_path / "quiet.c3d", forward="-y")
    c3d = upload(
        client, h["a"], sid, "quiet.c3d", path.read_bytes(), mass_kg=mass, height_m=height, ap_axis="y", anterior=-1
    )
    assert c3d.status_code == 201, c3d.text
    assert c3d.json()["source"] == "c3d" and c3d.json()["reader"] == {
        "format": "c3d",
        "platform": 1,
        "ap_axis": "y",
        "anterior": -1,
    }
    for method in ("cop_filter", "force_integration"):
        a, b = (r.json()["figures"]["methods"][method] for r in (bds, c3d))
        assert b["x_m"]["mean"] == pytest.approx(a["x_m"]["mean"], abs=1e-5)
        assert b["v_m_s"]["sd"] == pytest.approx(a["v_m_s"]["sd"], abs=1e-4)
    wrong = upload(client, h["a"], sid, "quiet.c3d", path.read_bytes(), mass_kg=mass, platform=3)
    assert wrong.status_code == 422 and wrong.json()["detail"][0] | {"msg": ""} == {
        "loc": ["body", "platform"],
        "field": "platform",
        "msg": "",
        "type": "value_error",
        "allowed": "[1, 1]",
    }


def test_upload_validation_isolation_and_cascade(service):
    client, db, h = service
    sid, _ = subject_and_region(client, db, h["a"])
    content = (DATA / "BDS00001.txt").read_bytes()
    for fields, field, needle in [
        ({}, "mass_kg", "field required"),
        ({"mass_kg": "heavy"}, "mass_kg", "not a number"),
        ({"mass_kg": 400}, "mass_kg", "out of range"),
        ({"mass_kg": 119.5}, "mass_kg", "the platform weighs 54.8 kg"),
        ({"mass_kg": 54.2, "height_m": 9}, "height_m", "out of range"),
        ({"mass_kg": 54.2, "format": "xls"}, "format", "unknown format"),
    ]:
        r = upload(client, h["a"], sid, "BDS00001.txt", content, **fields)
        assert r.status_code == 422, fields
        detail = r.json()["detail"][0]
        assert detail["field"] == field and needle in detail["msg"] and detail["msg"].count(f"{field}:") == 1
    junk = upload(client, h["a"], sid, "x.txt", b"Time[s]\tFx[N]\n0.01\t1\n", mass_kg=54.2)
    assert junk.status_code == 422 and junk.json()["detail"][0]["field"] == "file"
    assert upload(client, h["b"], sid, "BDS00001.txt", content, mass_kg=54.2).status_code == 404
    rid = upload(client, h["a"], sid, "BDS00001.txt", content, mass_kg=54.2).json()["id"]
    assert client.get(f"/api/v1/subjects/{sid}/recordings/{rid}", headers=h["b"]).status_code == 404
    assert client.get(f"/api/v1/subjects/{sid}/recordings", headers=h["b"]).status_code == 404
    assert client.delete(f"/api/v1/subjects/{sid}", headers=h["a"]).status_code == 204
    with db.read() as session:
        assert session.query(Recording).count() == 0  # deleted with its subject


def test_regions_geojson_has_the_figures(service):
    client, db, h = service
    sid, region_id = subject_and_region(client, db, h["a"])
    reference = insert_square_region(db, None, None)
    r = client.get("/api/v1/regions.geojson?reference=true", headers=h["a"])
    assert r.status_code == 200 and r.headers["content-type"].startswith("application/geo+json")
    collection = json.loads(r.text)
    assert collection["type"] == "FeatureCollection"
    features = {f["id"]: f for f in collection["features"]}
    assert set(features) == {f"{i}-{p}" for i in (region_id, reference) for p in ("pbr", "br", "coverage")}
    br = features[f"{region_id}-br"]
    assert br["type"] == "Feature" and br["geometry"]["type"] == "Polygon"
    props = br["properties"]
    assert props["region_id"] == region_id and props["subject_id"] == sid and props["polygon"] == "br"
    assert props["omega_per_s"] == 3.0 and props["br_area"] == pytest.approx(0.09)  # the region's figures
    assert props["area"] == pytest.approx(0.09) and props["controller"] == "baseline"
    only_br = client.get(f"/api/v1/regions.geojson?region_id={region_id}&polygon=br", headers=h["a"]).json()
    assert [f["id"] for f in only_br["features"]] == [f"{region_id}-br"]
    assert client.get(f"/api/v1/regions.geojson?region_id={region_id}", headers=h["b"]).status_code == 404
    assert client.get("/api/v1/regions.geojson", headers=h["b"]).json()["features"] == []


def test_margins_csv_round_trips(service):
    client, db, h = service
    _, region_id = subject_and_region(client, db, h["a"])
    trajectory = {"time": [0.0, 0.5, 1.0, 1.5], "com_x": [0.0, 0.05, 0.2, 1 / 3], "com_v": [0.0, 0.1, 0.0, -0.05]}
    url = f"/api/v1/regions/{region_id}/margins"
    answer = client.post(url, json={"trajectory": trajectory}, headers=h["a"]).json()
    exported = client.post(f"{url}.csv", json={"trajectory": trajectory}, headers=h["a"])
    assert exported.status_code == 200 and exported.headers["content-type"].startswith("text/csv")
    rows = list(csv.DictReader(io.StringIO(exported.text)))
    assert [float(r["com_x_m"]) for r in rows] == trajectory["com_x"]  # full precision
    assert [float(r["margin_m"]) for r in rows] == answer["states"]["margin_m"]
    assert [r["recoverable"] == "1" for r in rows] == answer["states"]["recoverable"]
    again = client.post(url, files={"file": ("margins.csv", exported.content, "text/csv")}, headers=h["a"]).json()
    assert again["states"] == answer["states"] and again["trajectory_summary"] == answer["trajectory_summary"]
    states = client.post(f"{url}.csv", json={"states": [[0.0, 0.0]]}, headers=h["a"]).text
    assert states.splitlines()[0].startswith("com_x_m,com_v_m_s,recoverable")


def test_margins_of_com_csv_written_by_balance_simulate(service, tmp_path):
    client, db, h = service
    _, region_id = subject_and_region(client, db, h["a"])
    out = tmp_path / "trial"
    done = subprocess.run(
        [sys.executable, "-m", "engine.cli", "simulate", "--ankle-deg", "3", "--seconds", "1", "--out", str(out)],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert done.returncode == 0, done.stderr
    text = (out / "com.csv").read_text()
    assert text.startswith("time_s,com_x_m,com_v_m_s")
    url = f"/api/v1/regions/{region_id}/margins"
    r = client.post(url, files={"file": ("com.csv", text.encode(), "text/csv")}, headers=h["a"])
    assert r.status_code == 200, r.text
    with (out / "com.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert r.json()["count"] == len(rows) == 31 and r.json()["states"]["x_m"][0] == float(rows[0]["com_x_m"])
    summary = r.json()["trajectory_summary"]
    assert summary["samples"] == 31 and 0 <= summary["fraction_inside"] <= 1
    for separator in ("\t", " "):
        other = text.replace(",", separator).encode()
        same = client.post(url, content=other, headers={**h["a"], "content-type": "text/csv"}).json()
        assert same["trajectory_summary"] == summary
    semicolons = client.post(url, content=text.replace(",", ";"), headers={**h["a"], "content-type": "text/csv"})
    detail = semicolons.json()["detail"][0]
    assert semicolons.status_code == 422 and detail["field"] == "file" and detail["allowed"] == "commas, tabs or spaces"
    missing = client.post(url, content="t,x\n1,2\n", headers={**h["a"], "content-type": "text/csv"}).json()["detail"][0]
    assert missing["msg"].startswith("file: CSV needs columns time, com_x, com_v; missing ['time', 'com_x', 'com_v']")
    assert "(or columns time_s, com_x_m, com_v_m_s, or a BDS recording)" in missing["msg"]
    assert "file: file:" not in missing["msg"]


def test_margins_of_a_bds_file(service):
    client, db, h = service
    _, region_id = subject_and_region(client, db, h["a"])
    url = f"/api/v1/regions/{region_id}/margins"
    content = (DATA / "BDS00043.txt").read_bytes()
    fields = {"mass_kg": "68.35", "ankle_ap_m": str(ANKLE), "method": "force_integration"}
    r = client.post(url, files={"file": ("BDS00043.txt", content)}, data=fields, headers=h["a"])
    assert r.status_code == 200, r.text
    body = r.json()
    assert 5900 < body["count"] < 6000 and body["trajectory_summary"]["samples"] == body["count"]
    assert np.isfinite(body["states"]["margin_m"]).all()
    bare = client.post(url, files={"file": ("BDS00043.txt", content)}, headers=h["a"])
    detail = bare.json()["detail"][0]
    assert bare.status_code == 422 and detail["field"] == "mass_kg" and detail["allowed"] == "[10, 300]"
    unknown = client.post(url, files={"file": ("b.txt", content)}, data={**fields, "method": "kalman"}, headers=h["a"])
    assert unknown.status_code == 422 and unknown.json()["detail"][0]["field"] == "method"
