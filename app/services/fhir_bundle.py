"""A visit as a FHIR R4 Bundle (a collection): the Patient, an Observation per figure (the region's area and
its share of the healthy reference, the zero-velocity reaches, each recording's posturography figures, the
body's height and mass), a DiagnosticReport with the reading as its conclusion and the report's PDF attached,
and a Provenance per change in the visit's record history.

fhir.resources checks the bundle against the FHIR structure definitions (its R4B models: FHIR 4.3, the R4
line, the same for these resources) before it is answered, so a malformed export is never sent."""

from __future__ import annotations

import base64
import hashlib
import uuid
from typing import Any

from fhir.resources.R4B.bundle import Bundle

SYSTEM = "urn:balance-service:"
"""The service's own identifiers and codes (there are no LOINC codes for balance-region figures)."""
LOINC = "http://loinc.org"
UCUM = "http://unitsofmeasure.org"
CATEGORY = {
    "coding": [
        {
            "system": "http://terminology.hl7.org/CodeSystem/observation-category",
            "code": "exam",
            "display": "Exam",
        }
    ]
}
UNITS = {"m2/s": "m·m/s", "%": "%", "cm": "cm", "s": "s", "m": "m", "kg": "kg"}
GENDERS = {"female": "female", "male": "male", "other": "other"}


def _ref(kind: str, seed: str) -> str:
    """A stable urn:uuid for a resource of the export (the same visit exports the same ids)."""
    return f"urn:uuid:{uuid.uuid5(uuid.NAMESPACE_URL, f'{SYSTEM}{kind}/{seed}')}"


def _quantity(value: float, unit: str) -> dict:
    return {"value": round(float(value), 6), "unit": UNITS[unit], "system": UCUM, "code": unit}


def _observation(
    key: str, code: str, display: str, value: float, unit: str, report: dict, patient: str, loinc: bool = False
) -> dict:
    coding = {"system": LOINC if loinc else f"{SYSTEM}figure", "code": code, "display": display}
    return {
        "resourceType": "Observation",
        "id": _ref("observation", key).rsplit(":", 1)[1],
        "status": "final",
        "category": [CATEGORY],
        "code": {"coding": [coding], "text": display},
        "subject": {"reference": patient},
        "effectiveDateTime": report["visit"]["date"],
        "valueQuantity": _quantity(value, unit),
    }


def _patient(report: dict, clinic_id: int) -> dict:
    s = report["subject"]
    patient: dict[str, Any] = {
        "resourceType": "Patient",
        "identifier": [
            {"system": f"{SYSTEM}clinic/{clinic_id}/subject-label", "value": s.label},
            {"system": f"{SYSTEM}clinic/{clinic_id}/subject-id", "value": str(s.id)},
        ],
    }
    if s.date_of_birth is not None:
        patient["birthDate"] = s.date_of_birth.isoformat()
    if s.sex in GENDERS:
        patient["gender"] = GENDERS[s.sex]
    return patient


def _region_figures(report: dict) -> list[tuple[str, str, float, str]]:
    """(code, display, value, UCUM unit) of the visit's region and its reading."""
    region, summary = report["region"], report["summary"]
    figures = []
    if region is not None and region.pbr_area is not None:
        figures.append(("pbr-area", "balance region (PBR) area", region.pbr_area, "m2/s"))
    if summary is not None and summary.text is not None:
        figures.append(
            ("pbr-area-pct", "PBR area, % of the matched healthy reference", summary.area_pct_of_reference, "%")
        )
        for direction in ("forward", "backward"):
            figures.append(
                (f"reach-{direction}", f"zero-velocity reach {direction}", summary.reach[f"{direction}_cm"], "cm")
            )
    return figures


def _recording_figures(report: dict) -> list[tuple[str, str, float, str]]:
    """(code, display, value, unit) per recording and COM method: time inside, minimum margin, first exit."""
    figures = []
    for rec in report["recordings"]:
        for method, m in (rec["margins"] or {}).items():
            what = f"recording {rec['label']} (#{rec['id']}), {method.replace('_', ' ')}"
            base = f"recording-{rec['id']}-{method}"
            figures.append((f"{base}-inside", f"{what}: time inside the region", 100 * m["fraction_inside"], "%"))
            margin = m.get("min_margin_m")
            if margin is not None and abs(margin) != float("inf") and margin == margin:
                figures.append((f"{base}-min-margin", f"{what}: minimum margin", 100 * margin, "cm"))
            if m.get("first_exit_time_s") is not None:
                figures.append((f"{base}-first-exit", f"{what}: first exit", m["first_exit_time_s"], "s"))
    return figures


def _provenances(report: dict, targets: list[str], device: str) -> list[dict]:
    return [
        {
            "resourceType": "Provenance",
            "target": [{"reference": t} for t in targets],
            "recorded": e.at.isoformat(),
            "activity": {"text": f"{e.record_type} {e.record_id} {e.action}"},
            "reason": [{"text": e.reason}] if e.reason else None,
            "agent": [{"who": {"display": e.actor}}, {"who": {"display": device}, "type": {"text": "assembler"}}],
            "entity": [
                {
                    "role": "revision",
                    "what": {"display": "; ".join(f"{k}: {v[0]} -> {v[1]}" for k, v in e.changes.items()) or "-"},
                }
            ],
        }
        for e in report["history"]
    ]


def visit_bundle(report: dict, pdf: bytes, clinic_id: int) -> dict:
    """The FHIR R4 collection Bundle of a visit's report (app.services.report.visit_report) and its PDF."""
    s, visit = report["subject"], report["visit"]
    seed = f"clinic{clinic_id}/subject{s.id}/visit{visit['version']}"
    patient_url = _ref("patient", f"clinic{clinic_id}/subject{s.id}")
    figures = _region_figures(report) + _recording_figures(report)
    observations = [
        _observation(f"{seed}/{code}", code, display, value, unit, report, patient_url)
        for code, display, value, unit in figures
    ]
    if s.height_m:
        observations.append(
            _observation(f"{seed}/height", "8302-2", "Body height", s.height_m, "m", report, patient_url, True)
        )
    if s.mass_kg:
        observations.append(
            _observation(f"{seed}/mass", "29463-7", "Body weight", s.mass_kg, "kg", report, patient_url, True)
        )
    summary = report["summary"]
    conclusion = f"{summary.reading.capitalize()}. {summary.text}" if summary is not None and summary.text else None
    diagnostic = {
        "resourceType": "DiagnosticReport",
        "identifier": [{"system": f"{SYSTEM}visit-report", "value": seed}],
        "status": "amended" if visit["withdrawn"] else "final",
        "category": [{"text": "balance assessment (model-based estimate)"}],
        "code": {"coding": [{"system": f"{SYSTEM}report", "code": "balance-region"}], "text": "Balance region report"},
        "subject": {"reference": patient_url},
        "effectiveDateTime": visit["date"],
        "issued": report["generated_iso"],
        "result": [{"reference": f"urn:uuid:{o['id']}"} for o in observations],
        "conclusion": conclusion,
        "presentedForm": [
            {
                "contentType": "application/pdf",
                "data": base64.b64encode(pdf).decode("ascii"),
                "size": len(pdf),
                "hash": base64.b64encode(hashlib.sha1(pdf).digest()).decode("ascii"),  # FHIR's Attachment.hash
                "title": f"balance-report-subject{s.id}-v{visit['version']}-{visit['date']}.pdf",
            }
        ],
    }
    report_url = _ref("report", seed)
    entries = [(patient_url, _patient(report, clinic_id))]
    entries += [(f"urn:uuid:{o['id']}", o) for o in observations]
    entries.append((report_url, _strip(diagnostic)))
    entries += [
        (_ref("provenance", f"{seed}/{i}"), _strip(p))
        for i, p in enumerate(_provenances(report, [report_url], "balance-service"))
    ]
    body = {
        "resourceType": "Bundle",
        "identifier": {"system": f"{SYSTEM}visit-bundle", "value": seed},
        "type": "collection",
        "timestamp": report["generated_iso"],
        "entry": [{"fullUrl": url, "resource": resource} for url, resource in entries],
    }
    return Bundle.model_validate(body).model_dump(mode="json", exclude_none=True)


def _strip(resource: dict) -> dict:
    return {k: v for k, v in resource.items() if v is not None}
