"""Alembic: an empty SQLite database goes to head and back to base; head matches the models."""

from __future__ import annotations

from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import inspect

from app.core import migrate
from app.core.db import make_engine
from app.models.tables import Base

TABLES = {"clinics", "users", "api_keys", "subjects", "profiles", "controllers", "jobs", "regions", "recordings"}


def test_upgrade_to_head_and_down_to_base(tmp_path):
    url = f"sqlite:///{tmp_path / 'empty.db'}"
    migrate.upgrade(url)
    engine = make_engine(url)
    try:
        assert set(inspect(engine).get_table_names()) >= TABLES
        with engine.connect() as connection:
            assert connection.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
            assert connection.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
            diff = compare_metadata(MigrationContext.configure(connection), Base.metadata)
        assert diff == [], f"models and migrations differ: {diff}"
        unique = {u["name"] for u in inspect(engine).get_unique_constraints("jobs")}
        assert "uq_jobs_clinic_idempotency_key" in unique
        migrate.downgrade(url)
        assert set(inspect(engine).get_table_names()) <= {"alembic_version"}
        migrate.upgrade(url)  # and up again
        assert set(inspect(engine).get_table_names()) >= TABLES
    finally:
        engine.dispose()


def test_clinic_visits_fills_the_rows_stored_before(tmp_path):
    """0004_clinic_visits (after 0003, the service's): a profile stored before both has its visit on the day it
    was stored; a stored recording belongs to the profile version current when it was uploaded."""
    url = f"sqlite:///{tmp_path / 'old.db'}"
    migrate.upgrade(url, "0002")
    engine = make_engine(url)
    recording = (
        "INSERT INTO recordings (id, clinic_id, subject_id, label, source, file_sha256, mass_kg, ankle_ap_m, rate_hz,"
        " samples, duration_s, reader, figures, platform, traces, created_at) VALUES ({id}, 1, 1, 'r', 'bds', 'x',"
        " 70, -0.1, 100, 1, 0.01, '{{}}', '{{}}', '{{}}', '{{}}', '{at}')"
    )
    try:
        with engine.begin() as c:
            c.exec_driver_sql("INSERT INTO clinics (id, name, created_at) VALUES (1, 'C', '2026-01-01 00:00:00')")
            c.exec_driver_sql(
                "INSERT INTO subjects (id, clinic_id, label, created_at) VALUES (1, 1, 'S', '2026-10-01 09:00:00')"
            )
            for pid, version, at in ((1, 1, "2026-10-01 09:00:00"), (2, 2, "2026-12-01 15:30:00")):
                c.exec_driver_sql(
                    "INSERT INTO profiles (id, subject_id, version, data, digest, created_at) "
                    f"VALUES ({pid}, 1, {version}, '{{}}', 'd', '{at}')"
                )
            c.exec_driver_sql(recording.format(id=1, at="2026-11-05 10:00:00"))
            c.exec_driver_sql(recording.format(id=2, at="2026-12-02 10:00:00"))
        migrate.upgrade(url)
        with engine.connect() as c:
            visits = c.exec_driver_sql("SELECT version, visit_date FROM profiles ORDER BY version").all()
            owners = c.exec_driver_sql("SELECT id, profile_id FROM recordings ORDER BY id").all()
        assert [tuple(v) for v in visits] == [(1, "2026-10-01"), (2, "2026-12-01")]
        assert [tuple(o) for o in owners] == [(1, 1), (2, 2)]
        migrate.downgrade(url, "0003")  # 0004's down revision
        assert "visit_date" not in {col["name"] for col in inspect(engine).get_columns("profiles")}
        migrate.downgrade(url, "0002")
    finally:
        engine.dispose()
