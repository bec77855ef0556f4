"""The report to file: the clinic's name and address, the clinician, the subject's identifier and date of
birth, the test's date and time, the reading and its interpretation on page 1 with units and a legend,
"page 1 of 2", a review line and a compact provenance at the end; names in any script (Latin, Greek,
Cyrillic, CJK) drawn in Unicode fonts, control characters stripped."""

from __future__ import annotations

import pytest
from clinic_records import subject_with_region
from fastapi.testclient import TestClient
from pdf_text import pdf_pages
from service_fixtures import login, migrated_database, new_key, settings_for

from app.main import create_app
from app.services.pdf_fonts import drawable, find_fonts, strip_controls

NAME = "Zoë Ångström 李小龍"


@pytest.fixture()
def clinic(tmp_path):
    settings = settings_for(
        tmp_path, report_clinic_name="Clinique du Lac", report_clinic_address="12 rue des Saules; 1003 Lausanne"
    )
    db = migrated_database(settings)
    key = new_key(db, "Clinic A", "physio@example.org", "clinician")
    with TestClient(create_app(settings)) as client:
        login(client, key)
        yield client, db, {"X-API-Key": key}
    db.dispose()


def test_the_fonts_cover_latin_greek_cyrillic_and_cjk():
    fonts = find_fonts()
    assert fonts.body and fonts.cjk is not None, (
        "the reports need DejaVu Sans and a CJK font (Debian: fonts-dejavu-core, fonts-wqy-microhei)"
    )
    assert strip_controls("a\x00b\x07c\td\u202eé") == "abc dé"
    assert drawable("Zoë 😀", frozenset(map(ord, "Zoë "))) == "Zoë [U+1F600]"


def test_the_report_files_with_its_clinic_subject_reading_and_review(clinic):
    client, db, me = clinic
    notes = "falls\x00 twice; Ελένη Иванова"
    sid, region = subject_with_region(
        client, db, me, f"{NAME} 😀", date_of_birth="1958-04-09", sex="female", height_m=1.62, notes=notes
    )
    other, _ = subject_with_region(client, db, me, "李小虎 😀")
    pdf = client.get(f"/subjects/{sid}/visits/1/report.pdf")
    assert pdf.status_code == 200 and b"\x00 twice" not in pdf.content
    pages = pdf_pages(pdf.content)
    first, last = " ".join(pages[0].split()), " ".join(pages[-1].split())
    assert len(pages) == 2 and "page 1 of 2" in first and "page 2 of 2" in last
    for said in ("Clinique du Lac", "12 rue des Saules", "1003 Lausanne", NAME, "1958-04-09"):
        assert said in first, said
    assert f"{NAME} 😀" in first or f"{NAME} [U+1F600]" in first  # drawn, or its code point where no font has it
    assert "physio@example.org" in first and "68 years" in first and "1.62 m" in first
    assert "visit v1 of 1, 2026-11-02 (entered" in first and f"region #{region} (dense), computed" in first
    assert "Reading Reduced." in first and "% of the reference" in first and "m·m/s" in first
    assert "cm, " in first and "% of foot length" in first
    assert "COM position x relative to the ankle (m)" in first and "COM velocity v (m/s)" in first
    assert "region: BR, dashed" in first and "healthy reference: PBR" in first
    assert "falls twice; Ελένη Иванова" in first  # NUL gone, Greek and Cyrillic drawn
    assert "Muscle profile" in last and "strength (× healthy; 1 = healthy)" in last
    assert "Record history" in last and "reviewed by (name)" in last and "signature" in last
    assert last.index("Provenance") > last.index("reviewed by") and "code version" in last
    twin = " ".join(pdf_pages(client.get(f"/subjects/{other}/visits/1/report.pdf").content)[0].split())
    assert "李小虎" in twin and NAME not in twin  # two CJK names stay apart

    page = client.get(f"/subjects/{sid}/visits/1/report").text
    assert "Clinique du Lac" in page and "1003 Lausanne" in page and "1958-04-09" in page
    assert page.index('id="report-region"') < page.index('id="report-profile"')  # the reading first
    assert 'id="report-review"' in page and 'id="report-history"' in page
