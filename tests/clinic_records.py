"""Shared by the report and FHIR tests: a clinic whose subject has two visits, real regions of the frozen
first generation read against their matched reference, and recordings."""

from __future__ import annotations

import json

from service_fixtures import FROZEN_REGIONS, insert_region

from app.models.recordings import Recording
from app.models.tables import Subject

SHIPPED = FROZEN_REGIONS / "profiles"  # real regions whose figures stay as they are


def shipped_region(db, name: str, clinic_id: int | None, subject_id: int | None, profile_id: int | None) -> int:
    payload = json.loads((SHIPPED / name / "region.json").read_text())
    fields = {k: payload[k] for k in ("strategy", "polygons", "figures", "provenance")}
    return insert_region(
        db, "method1", clinic_id=clinic_id, subject_id=subject_id, profile_id=profile_id,
        is_reference=clinic_id is None, **fields,
    )  # fmt: skip


def add_recording(db, subject_id: int, profile_id: int, label: str) -> int:
    """A recording row as an upload stores it, with one short COM trace per method (x m, v m/s)."""
    trace = {"time_s": [0.0, 0.01, 0.02], "x_m": [0.01, 0.012, 0.011], "v_m_s": [0.0, 0.02, -0.01]}
    with db.write() as session:
        clinic_id = session.get(Subject, subject_id).clinic_id
        row = Recording(
            clinic_id=clinic_id, subject_id=subject_id, profile_id=profile_id, label=label, source="bds",
            file_sha256="0" * 64, mass_kg=70.0, ankle_ap_m=-0.1, height_m=1.7, rate_hz=100.0, samples=3,
            duration_s=0.02, reader={}, figures={}, platform={},
            traces={"cop_filter": trace, "force_integration": trace},
        )  # fmt: skip
        session.add(row)
        session.flush()
        return row.id


def subject_with_region(client, db, headers: dict, label: str, **details) -> tuple[int, int]:
    """(subject id, region id): a subject whose first visit has the left_weak30 region, read against the
    matched healthy reference."""
    body = {"label": label, "visit_date": "2026-11-02", "profile": {"side_strength": {"l": 0.7}}} | details
    created = client.post("/api/v1/subjects", json=body, headers=headers)
    assert created.status_code == 201, created.text
    sid = created.json()["id"]
    with db.read() as session:
        subject = session.get(Subject, sid)
        clinic_id, profile_id = subject.clinic_id, subject.profiles[0].id
    shipped_region(db, "healthy", None, None, None)
    return sid, shipped_region(db, "left_weak30", clinic_id, sid, profile_id)
