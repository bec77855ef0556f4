"""The FHIR R4 export of a visit: a Bundle that fhir.resources validates, with the Patient, an Observation per
figure (area, reaches, each recording's posturography figures, height and mass, in UCUM units), the
DiagnosticReport with the reading and the report's PDF attached, and the record history as Provenance;
withdrawn recordings left out; another clinic's visit not found."""

from __future__ import annotations

import base64

import pytest
from clinic_records import add_recording, subject_with_region
from fastapi.testclient import TestClient
from fhir.resources.R4B.bundle import Bundle
from service_fixtures import migrated_database, new_key, settings_for

from app.main import create_app
from app.models.tables import Subject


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

    (report,) = resources(body, "DiagnosticReport")
    assert report["status"] == "final" and report["conclusion"].startswith("Reduced.")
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
