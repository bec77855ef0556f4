"""The FHIR R4 export of a visit: a Bundle that fhir.resources validates, with the Patient, an Observation per
figure (area, reaches, each recording's posturography figures, height and mass, in UCUM units), the
DiagnosticReport with the reading and the report's PDF attached, and the record history as Provenance;
withdrawn recordings left out; another clinic's visit not found; a region read against age and sex norms
carries each figure's percentile, the band's range and the reading."""

from __future__ import annotations

import base64
import json
from dataclasses import asdict

import numpy as np
import pytest
from clinic_records import add_recording, subject_with_region
from fastapi.testclient import TestClient
from fhir.resources.R4B.bundle import Bundle
from service_fixtures import insert_region, migrated_database, new_key, settings_for, shipped_dir
from shapely.geometry import box, mapping
from test_norm_readings import norm_rows

from app.core.config import SUBJECT_CONTROLLER
from app.main import create_app
from app.models.tables import Subject
from engine.norms.measure import NormSettings
from engine.norms.table import make_table
from engine.provenance import controller_hash
from engine.region.config import AdaptiveConfig
from engine.region.normalised import body_units, normalised_figures
from engine.sim.human.body import Body

NORMED_CODES = ("pbr-area", "reach-forward", "reach-backward")


@pytest.fixture()
def clinic(tmp_path):
    settings = settings_for(tmp_path)
    db = migrated_database(settings)
    me = {"X-API-Key": new_key(db, "Clinic A", "physio@example.org", "clinician")}
    other = {"X-API-Key": new_key(db, "Clinic B", "b@example.org")}
    with TestClient(create_app(settings)) as client:
        yield client, db, me, other
    db.dispose()


def resources(bundle: dict, kind: str) -> list[dict]:
    return [e["resource"] for e in bundle["entry"] if e["resource"]["resourceType"] == kind]


def test_a_visit_exports_as_a_valid_fhir_bundle(clinic):
    client, db, me, other = clinic
    sid, _ = subject_with_region(
        client, db, me, "P-12", date_of_birth="1958-04-09", sex="female", height_m=1.62, mass_kg=58.5
    )
    with db.read() as session:
        profile_id = session.get(Subject, sid).profiles[0].id
    kept = add_recording(db, sid, profile_id, "quiet stance, eyes open")
    wrong = add_recording(db, sid, profile_id, "another patient's file")
    client.post(f"/api/v1/subjects/{sid}/recordings/{wrong}/withdraw", json={"reason": "wrong patient"}, headers=me)

    answer = client.get(f"/api/v1/subjects/{sid}/visits/1/fhir", headers=me)
    assert answer.status_code == 200 and answer.headers["content-type"].startswith("application/fhir+json")
    body = answer.json()
    bundle = Bundle.model_validate(body)  # the FHIR structure definitions' own check
    assert bundle.type == "collection" and len({e.fullUrl for e in bundle.entry}) == len(bundle.entry)

    (patient,) = resources(body, "Patient")
    assert {"value": "P-12"}.items() <= patient["identifier"][0].items()
    assert patient["birthDate"] == "1958-04-09" and patient["gender"] == "female"
    observations = {o["code"]["coding"][0]["code"]: o for o in resources(body, "Observation")}
    area = observations["pbr-area"]["valueQuantity"]
    assert area["code"] == "m2/s" and area["system"] == "http://unitsofmeasure.org" and area["value"] > 0
    assert observations["pbr-area-pct"]["valueQuantity"]["value"] == pytest.approx(81, abs=1)
    assert observations["reach-backward"]["valueQuantity"] == pytest.approx(
        {"value": 2.5, "unit": "cm", "system": "http://unitsofmeasure.org", "code": "cm"}, abs=0.1
    )
    assert observations["8302-2"]["valueQuantity"]["value"] == 1.62  # LOINC body height, m
    assert observations["29463-7"]["valueQuantity"]["code"] == "kg"
    posturography = [code for code in observations if code.startswith("recording-")]
    assert f"recording-{kept}-cop_filter-inside" in posturography
    assert not [code for code in posturography if code.startswith(f"recording-{wrong}-")]  # withdrawn: left out
    patient_url = next(e["fullUrl"] for e in body["entry"] if e["resource"]["resourceType"] == "Patient")
    assert {o["subject"]["reference"] for o in observations.values()} == {patient_url}

    for observation in observations.values():  # the paper model's controller has no norms: nothing empty
        assert not {"component", "referenceRange", "interpretation"} & observation.keys()

    (report,) = resources(body, "DiagnosticReport")
    assert report["status"] == "final" and report["conclusion"].startswith("Reduced.")
    assert "virtual" not in report["conclusion"]
    assert len(report["result"]) == len(observations)
    pdf = report["presentedForm"][0]
    assert pdf["contentType"] == "application/pdf" and base64.b64decode(pdf["data"]).startswith(b"%PDF")
    history = [p["activity"]["text"] for p in resources(body, "Provenance")]
    assert f"recording {wrong} withdrawn" in history and "visit 1 created" in history
    assert next(p for p in resources(body, "Provenance") if "withdrawn" in p["activity"]["text"])["reason"] == [
        {"text": "wrong patient"}
    ]

    assert client.get(f"/api/v1/subjects/{sid}/visits/1/fhir", headers=other).status_code == 404
    assert client.get(f"/api/v1/subjects/{sid}/visits/9/fhir", headers=me).status_code == 404
    route = client.get("/openapi.json").json()["paths"]["/api/v1/subjects/{subject_id}/visits/{version}/fhir"]
    described = route["get"]["description"]  # what a receiver reads before asking: the norms' reading too
    assert "percentile" in described and "norm-percentile" in described and "referenceRange" in described


def test_the_region_s_percentiles_for_age_and_sex_travel_on_its_observations(tmp_path):
    body = Body(height_m=1.70, mass_kg=68.0, sex="male")
    units = body_units(body)
    trained = shipped_dir(tmp_path / "trained", conditioned=True)
    spec = str(trained / SUBJECT_CONTROLLER)
    provenance = {"controller": spec, "controller_sha256": controller_hash(spec), "body": asdict(body)}
    (trained / "norms" / "test").mkdir(parents=True)
    rows = norm_rows()  # 20-39 males: areas 0.10-0.16, forward reaches 0.5-0.8, backward 0-0.15 foot lengths
    table = make_table(rows, provenance, NormSettings())
    (trained / "norms" / "test" / "norms.json").write_text(json.dumps(table))
    settings = settings_for(tmp_path, trained_dir=trained)
    db = migrated_database(settings)
    me = {"X-API-Key": new_key(db, "Clinic A", "physio@example.org", "clinician")}
    client = TestClient(create_app(settings))
    created = client.post(
        "/api/v1/subjects", json={"label": "P-30", "age_years": 30, "sex": "male", "height_m": 1.70}, headers=me
    )
    assert created.status_code == 201, created.text
    sid = created.json()["id"]
    with db.read() as session:
        subject = session.get(Subject, sid)
        clinic_id, profile_id = subject.clinic_id, subject.current_profile.id
    # from the ankle to 0.65 foot lengths ahead (percentile 50), none behind it (equal to the band's lowest:
    # 12.5), and an area below the band's smallest (percentile 0)
    forward_m = 0.65 * units.foot_length_m
    region = box(0.0, -0.28, forward_m, 0.28)
    normalised = normalised_figures({"adaptive": region}, units)
    search = asdict(AdaptiveConfig())
    figures = {"omega_per_s": 3.0, "adaptive_area": region.area, "normalised": normalised, "search": search}
    rid = insert_region(
        db, SUBJECT_CONTROLLER, clinic_id=clinic_id, subject_id=sid, profile_id=profile_id, strategy="adaptive",
        polygons={"adaptive": mapping(region), "br": mapping(region)}, figures=figures, provenance=provenance,
    )  # fmt: skip

    def export() -> dict:
        answer = client.get(f"/api/v1/subjects/{sid}/visits/1/fhir", headers=me)
        assert answer.status_code == 200, answer.text
        Bundle.model_validate(answer.json())  # the FHIR structure definitions' own check
        return answer.json()

    alone = {o["code"]["coding"][0]["code"]: o for o in resources(export(), "Observation")}
    healthy = box(-0.04, -0.4, 0.15, 0.4)  # a matched healthy reference: the reaches now come from the summary
    insert_region(
        db, SUBJECT_CONTROLLER, clinic_id=None, subject_id=None, is_reference=True, strategy="adaptive",
        polygons={"adaptive": mapping(healthy), "br": mapping(healthy)}, provenance=provenance,
        figures={"omega_per_s": 3.0, "adaptive_area": healthy.area, "search": search},
    )  # fmt: skip
    bundle = export()
    observations = {o["code"]["coding"][0]["code"]: o for o in resources(bundle, "Observation")}
    norms = client.get(f"/api/v1/regions/{rid}", headers=me).json()["summary"]["norms"]
    assert norms["available"] and norms["reading"] == "impaired for age and sex"

    for code, key in (("pbr-area", "area"), ("reach-forward", "forward_reach"), ("reach-backward", "backward_reach")):
        (percentile,) = observations[code]["component"]
        assert percentile["code"]["coding"][0]["code"] == "norm-percentile"
        assert percentile["valueQuantity"] == {
            "value": norms["figures"][key]["percentile"],
            "unit": "%",
            "system": "http://unitsofmeasure.org",
            "code": "%",
        }
        (band,) = observations[code]["referenceRange"]
        assert band["age"]["low"] == {"value": 20, "unit": "a", "system": "http://unitsofmeasure.org", "code": "a"}
        assert band["age"]["high"]["value"] == 39
        assert band["appliesTo"][0]["coding"][0] == {
            "system": "http://snomed.info/sct", "code": "248153007", "display": "Male"
        }  # fmt: skip
        values = [row["figures"][key] for row in rows]
        scale = units.area_unit if key == "area" else 100 * units.foot_length_m
        assert band["low"]["value"] == pytest.approx(np.percentile(values, 5) * scale, rel=1e-4)
        assert band["high"]["value"] == pytest.approx(np.percentile(values, 95) * scale, rel=1e-4)
        assert band["low"]["code"] == observations[code]["valueQuantity"]["code"]
        assert observations[code]["valueQuantity"]["value"] == pytest.approx(alone[code]["valueQuantity"]["value"])
    assert [norms["figures"][k]["percentile"] for k in ("area", "forward_reach", "backward_reach")] == [0, 50, 12.5]
    area, forward, backward = (observations[c]["interpretation"][0] for c in NORMED_CODES)
    assert area["coding"] == [
        {"system": "http://terminology.hl7.org/CodeSystem/v3-ObservationInterpretation", "code": "L", "display": "Low"}
    ]
    assert "coding" not in forward and forward["text"].startswith("within the norm for age and sex")
    assert "coding" not in backward and backward["text"].startswith("reduced for age and sex")
    assert observations["reach-forward"]["valueQuantity"]["value"] == pytest.approx(100 * forward_m)
    assert "component" not in observations["pbr-area-pct"]  # no norm for the share of the reference

    (report,) = resources(bundle, "DiagnosticReport")
    assert "aged 20-39 (n = 4" in report["conclusion"]
    assert "impaired for age and sex, following the area at percentile 0" in report["conclusion"]
    assert "pbr-area-pct" not in alone  # no reference yet: the reaches came from the norms' figures
