"""A visit as a FHIR R4 Bundle (a collection): the Patient, an Observation per figure (the region's area and
its share of the healthy reference, the zero-velocity reaches, each recording's posturography figures, the
body's height and mass), a DiagnosticReport with the reading as its conclusion and the report's PDF attached,
and a Provenance per change in the visit's record history. Where the region is read against the norms of the
subject's age and sex (app.services.norms), its area and reach Observations carry that reading too (see
_with_norm) and the conclusion names the band and the reading.

fhir.resources checks the bundle against the FHIR structure definitions (its R4B models: FHIR 4.3, the R4
line, the same for these resources) before it is answered, so a malformed export is never sent."""

from __future__ import annotations

import base64
import hashlib
import uuid
from typing import Any

from fhir.resources.R4B.bundle import Bundle

from app.services.norms import READ_FIGURES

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

NORMED_FIGURES = {"pbr-area": "area", "reach-forward": "forward_reach", "reach-backward": "backward_reach"}
"""The region's Observations read against the norms: their code -> the norm figure (app.services.norms)."""
FROM_METRE = {"m2/s": 1.0, "cm": 100.0}
"""An Observation's unit per metric unit of its norm figure (metric_units: m * m/s for area, m for reaches)."""
INTERPRETATION = "http://terminology.hl7.org/CodeSystem/v3-ObservationInterpretation"
REFERENCE_RANGE_MEANING = "http://terminology.hl7.org/CodeSystem/referencerange-meaning"
SNOMED = "http://snomed.info/sct"
SEX_CODES = {"female": ("248152002", "Female"), "male": ("248153007", "Male")}
"""SNOMED CT codes of the reference range's appliesTo value set (FHIR's referencerange-appliesto)."""
LOW_LEVEL = "below the 5th percentile"
"""The norms' level (engine.norms.table.READING_LEVELS) that reads as HL7's "L" (below the reference range)."""


def _ref(kind: str, seed: str) -> str:
    """A stable urn:uuid for a resource of the export (the same visit exports the same ids)."""
    return f"urn:uuid:{uuid.uuid5(uuid.NAMESPACE_URL, f'{SYSTEM}{kind}/{seed}')}"


def _quantity(value: float, unit: str) -> dict:
    return {"value": round(float(value), 6) + 0.0, "unit": UNITS[unit], "system": UCUM, "code": unit}  # no -0.0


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


def _norm_interpretation(figure: dict) -> dict:
    """Observation.interpretation of a figure's norm level: HL7 v3 "L" (Low: below the lower limit of the
    reference range) below the 5th percentile, where the range's low is that percentile; text only between the
    5th and 25th percentile and above it, which v3 has no code for ("N" would call a reduced figure normal)."""
    text = f"{figure['reading']} ({figure['level']})"
    if figure["level"] == LOW_LEVEL:
        return {"coding": [{"system": INTERPRETATION, "code": "L", "display": "Low"}], "text": text}
    return {"text": text}


def _norm_range(figure: dict, norms: dict, unit: str) -> dict:
    """Observation.referenceRange of a figure: its band's 5th-95th percentile in the Observation's unit (when
    the region's body units are known), the band's ages in years and its sex."""
    band_range: dict[str, Any] = {
        "type": {"coding": [{"system": REFERENCE_RANGE_MEANING, "code": "normal", "display": "Normal Range"}]},
        "text": f"5th-95th percentile of {norms['n']} virtual {norms['sex']}s aged {norms['band']} under the same "
        "controller (model-based norms, not measured people)",
    }
    units = norms.get("metric_units")
    if units is not None:
        scale = units[figure["key"]] * FROM_METRE[unit]
        percentiles = figure["band_percentiles"]
        band_range["low"] = _quantity(percentiles["5"] * scale, unit)
        band_range["high"] = _quantity(percentiles["95"] * scale, unit)
    code, display = SEX_CODES[norms["sex"]]
    band_range["appliesTo"] = [{"coding": [{"system": SNOMED, "code": code, "display": display}]}]
    first, last = norms["band_years"]
    band_range["age"] = {"low": _age(first), "high": _age(last)}
    return band_range


def _age(years: float) -> dict:
    return {"value": years, "unit": "a", "system": UCUM, "code": "a"}


def _with_norm(observation: dict, code: str, norms: dict | None) -> dict:
    """A region figure's Observation with its reading against the age and sex band, when it has one.

    The percentile is a component of the figure's own Observation, not an Observation of its own (as US Core's
    pediatric BMI-for-age percentile is). That pattern fits a percentile with its own LOINC code, read from a
    published chart; this one has no standard code and means nothing apart from the figure and this service's
    virtual band. On the figure's Observation the value, the band's range in the value's unit and the flag sit
    together, as on a lab result, and a receiver that files Observations one by one cannot separate them. The
    interpretation follows the figure's percentile (docs/norms.md); the range is the band's interpolated 5th to
    95th percentile, so with a few subjects a value at its edge can sit just outside it without the "L"."""
    key = NORMED_FIGURES.get(code)
    if not norms or not norms.get("available") or key not in norms["figures"]:
        return observation
    figure = {"key": key, **norms["figures"][key]}
    unit = observation["valueQuantity"]["code"]
    percentile = {
        "code": {
            "coding": [
                {"system": f"{SYSTEM}figure", "code": "norm-percentile", "display": "percentile for age and sex"}
            ],
            "text": f"percentile among virtual {norms['sex']}s aged {norms['band']}",
        },
        "valueQuantity": _quantity(figure["percentile"], "%"),
    }
    return observation | {
        "interpretation": [_norm_interpretation(figure)],
        "referenceRange": [_norm_range(figure, norms, unit)],
        "component": [percentile],
    }


def _norm_conclusion(norms: dict | None) -> str | None:
    """The reading against the age and sex band in a sentence, naming the band and the figure it follows."""
    if not norms or not norms.get("available"):
        return None
    limiting = norms["figures"][norms["limiting"]]
    what = READ_FIGURES[norms["limiting"]]
    return (
        f"Against virtual {norms['sex']}s aged {norms['band']} (n = {norms['n']}, model-based norms): "
        f"{norms['reading']}, following the {what} at percentile {limiting['percentile']:.0f}."
    )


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
    """(code, display, value, UCUM unit) of the visit's region and its reading; the reaches from the norms'
    figures (in the region's foot lengths) where there is no reference to read them against but norms."""
    region, summary = report["region"], report["summary"]
    figures = []
    if region is not None and region.pbr_area is not None:
        figures.append(("pbr-area", "balance region (PBR) area", region.pbr_area, "m2/s"))
    norms = summary.norms if summary is not None else None
    if summary is not None and summary.text is not None:
        figures.append(
            ("pbr-area-pct", "PBR area, % of the matched healthy reference", summary.area_pct_of_reference, "%")
        )
        for direction in ("forward", "backward"):
            figures.append(
                (f"reach-{direction}", f"zero-velocity reach {direction}", summary.reach[f"{direction}_cm"], "cm")
            )
    elif norms and norms.get("available") and norms.get("metric_units"):
        for direction in ("forward", "backward"):
            key = f"{direction}_reach"
            cm = norms["figures"][key]["value"] * norms["metric_units"][key] * FROM_METRE["cm"]
            figures.append((f"reach-{direction}", f"zero-velocity reach {direction}", cm, "cm"))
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
    summary = report["summary"]
    norms = summary.norms if summary is not None else None
    figures = _region_figures(report) + _recording_figures(report)
    observations = [
        _with_norm(_observation(f"{seed}/{code}", code, display, value, unit, report, patient_url), code, norms)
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
    reading = f"{summary.reading.capitalize()}. {summary.text}" if summary is not None and summary.text else None
    conclusion = " ".join(part for part in (reading, _norm_conclusion(norms)) if part) or None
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
