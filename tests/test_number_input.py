"""One number parser for every form field: comma or point decimals, the field's unit allowed, ASCII digits only,
likely unit mistakes offered as a correction; human field names in every message; a warning before a second
subject with a label in use; confirmations after each save."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient
from service_fixtures import login, migrated_database, new_key, post_form, settings_for
from sqlalchemy import func, select

from app.main import create_app
from app.models.tables import Subject
from app.web.number_input import Correction, NumberField, parse_number
from app.web.profile_form import PRESETS, number_field, profile_values

HEIGHT = NumberField("height", "m", 0.5, 2.5, corrections=(Correction(50, 250, 0.01, "cm"),))


@pytest.mark.parametrize(
    ("typed", "value"),
    [("1,62", 1.62), ("1.62", 1.62), (" 1.62 m ", 1.62), ("1,62m", 1.62), (",9", 0.9), ("2", 2.0), ("", None)],
)
def test_decimal_comma_or_point_and_the_unit(typed, value):
    parsed = parse_number(typed, HEIGHT)
    assert parsed.value == value and parsed.error is None


@pytest.mark.parametrize("typed", ["5_5", "１.６２", "١٫٦", "1.6.2", "1,6.2", "abc", "1.62 kg", "nan", "inf", "0x1"])
def test_anything_else_is_refused_naming_the_field(typed):
    parsed = parse_number(typed, HEIGHT)
    assert parsed.value is None and parsed.error.startswith("height: ") and "not a" in parsed.error


def test_likely_unit_mistakes_are_offered_as_corrections():
    assert parse_number("162", HEIGHT).error == (
        "height: 162 is above the allowed range (0.5 to 2.5 m): did you mean 1.62 m? (was it typed in cm?)"
    )
    assert parse_number("162", HEIGHT).suggestion == pytest.approx(1.62)
    assert parse_number("3.1", HEIGHT).suggestion is None  # no plausible slip: the range alone
    strength = parse_number("70", number_field("strength_soleus_l"))
    assert "did you mean 0.7? (was it typed in %?)" in strength.error
    assert parse_number("12.5", NumberField("age", "years", 0, 120, integer=True)).error == (
        "age: 12.5 is not a whole number (allowed a whole number, 0 to 120 years)"
    )


@pytest.fixture()
def dashboard(tmp_path):
    settings = settings_for(tmp_path)
    db = migrated_database(settings)
    with TestClient(create_app(settings)) as client:
        login(client, new_key(db, "Clinic A", "a@example.org"))
        yield client, db
    db.dispose()


def new_subject(**fields) -> dict:
    form = {"label": "P-9", "height_m": "1,62", "mass_kg": "58,5", "visit_date": "2026-11-02", "visit_note": ""}
    return form | profile_values(PRESETS["healthy"][1]) | fields


def test_the_forms_read_numbers_alike_and_say_what_they_did(dashboard):
    client, db = dashboard
    slip = post_form(client, "/subjects/new", new_subject(height_m="162", mass_kg="58500", strength_soleus_r="70"))
    assert slip.status_code == 422
    assert "height: 162 is above the allowed range (0.5 to 2.5 m): did you mean 1.62 m?" in slip.text
    assert "mass: 58500 is above the allowed range (10 to 300 kg): did you mean 58.5 kg?" in slip.text
    assert "soleus (right) strength: 70 is above the allowed range (0 to 2): did you mean 0.7?" in slip.text
    assert 'data-target="height_m" data-value="1.62"' in slip.text  # a button puts the correction in
    both = post_form(client, "/subjects/new", new_subject(age_years="61", date_of_birth="1964-03-01"))
    assert "give the date of birth or the age, not both" in both.text
    for internal in ("date_of_birth", "age_years", "height_m", "strength_soleus"):
        assert f"{internal}:" not in both.text + slip.text  # messages name fields as the page does

    created = post_form(client, "/subjects/new", new_subject(), follow_redirects=False)
    assert created.status_code == 303 and created.headers["location"].endswith("?done=subject-created")
    page = client.get(created.headers["location"]).text
    assert 'id="confirmation">Subject created.' in page and "1.62 m" in page and "58.5 kg" in page

    again = post_form(client, "/subjects/new", new_subject(label=" p-9 "))  # back, then submitted again
    assert again.status_code == 200 and 'id="duplicate-label"' in again.text and "already exists" in again.text
    with db.read() as session:
        assert session.scalar(select(func.count()).select_from(Subject)) == 1
    second = post_form(client, "/subjects/new", new_subject(label="p-9", confirm_label="p-9"), follow_redirects=False)
    assert second.status_code == 303
    with db.read() as session:
        assert session.scalar(select(func.count()).select_from(Subject)) == 2

    sid = int(created.headers["location"].split("?")[0].rsplit("/", 1)[1])
    visit = profile_values(PRESETS["weak30"][1]) | {"visit_date": "2026-12-01", "visit_note": ""}
    saved = post_form(client, f"/subjects/{sid}/profile", visit | {"strength_vasti_l": "0,55"})
    assert saved.status_code == 200 and "Visit saved." in saved.text
    edited = post_form(client, f"/subjects/{sid}/edit", {"label": "P-9", "height_m": "1.63 m", "mass_kg": "58.5"})
    assert "Subject details saved." in edited.text and "1.63 m" in edited.text
