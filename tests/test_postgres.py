"""The service on PostgreSQL: migrations up and down, the API and the job queue over a real server.

Each run creates a throwaway cluster with the Debian binaries (initdb, pg_ctl) on a free loopback port and
removes it afterwards; the module is skipped where PostgreSQL or the psycopg driver is not installed.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import socket
import subprocess
import tempfile
from pathlib import Path

import pytest
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from fastapi.testclient import TestClient
from service_fixtures import insert_square_region, migrated_database, new_key, settings_for
from sqlalchemy import inspect

from app import migrate
from app.db import make_engine
from app.jobs import queue
from app.main import create_app
from app.models import Base, Subject

PG_BINARIES = sorted(Path("/usr/lib/postgresql").glob("*/bin/pg_ctl"))
pytestmark = pytest.mark.skipif(
    not PG_BINARIES or importlib.util.find_spec("psycopg") is None, reason="PostgreSQL or psycopg not installed"
)


@pytest.fixture(scope="module")
def postgres_url():
    bin_dir = PG_BINARIES[-1].parent
    root = Path(tempfile.mkdtemp(prefix="balance-pg-"))
    as_postgres: list[str] = []
    if os.geteuid() == 0:  # the server refuses to run as root
        shutil.chown(root, "postgres")
        as_postgres = ["runuser", "-u", "postgres", "--"]
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    data = root / "data"
    subprocess.run(
        [*as_postgres, bin_dir / "initdb", "-D", data, "-U", "balance", "-A", "trust"], check=True, capture_output=True
    )
    options = f"-p {port} -k {root} -c listen_addresses=127.0.0.1 -c fsync=off"
    subprocess.run(
        [*as_postgres, bin_dir / "pg_ctl", "-D", data, "-o", options, "-l", root / "log", "-w", "start"],
        check=True,
        capture_output=True,
    )
    try:
        yield f"postgresql+psycopg://balance@127.0.0.1:{port}/postgres"
    finally:
        subprocess.run([*as_postgres, bin_dir / "pg_ctl", "-D", data, "-m", "immediate", "stop"], capture_output=True)
        shutil.rmtree(root, ignore_errors=True)


def test_migrations_up_and_down_on_postgres(postgres_url):
    migrate.upgrade(postgres_url)
    engine = make_engine(postgres_url)
    try:
        assert {"clinics", "subjects", "profiles", "jobs", "regions"} <= set(inspect(engine).get_table_names())
        with engine.connect() as connection:
            assert compare_metadata(MigrationContext.configure(connection), Base.metadata) == []
        migrate.downgrade(postgres_url)
        assert set(inspect(engine).get_table_names()) <= {"alembic_version"}
    finally:
        engine.dispose()


def test_api_and_queue_on_postgres(postgres_url, tmp_path):
    settings = settings_for(tmp_path, database_url=postgres_url)
    db = migrated_database(settings)
    keys = [new_key(db, "Clinic P", "p@example.org"), new_key(db, "Clinic Q", "q@example.org")]
    try:
        with TestClient(create_app(settings)) as client:
            mine, theirs = ({"X-API-Key": k} for k in keys)
            created = client.post("/api/v1/subjects", json={"label": "pg", "profile": {"strength": 0.8}}, headers=mine)
            assert created.status_code == 201, created.text
            sid = created.json()["id"]
            updated = client.put(f"/api/v1/subjects/{sid}/profile", json={"strength": 0.7}, headers=mine).json()
            assert updated["profile"]["version"] == 2
            assert client.get(f"/api/v1/subjects/{sid}", headers=theirs).status_code == 404
            bad = client.post("/api/v1/subjects", json={"label": "x", "profile": {"strength": -1}}, headers=mine)
            assert bad.status_code == 422 and "strength" in bad.text

            with db.read() as session:
                clinic_id = session.get(Subject, sid).clinic_id
            region_id = insert_square_region(db, clinic_id, sid)
            margins = client.post(f"/api/v1/regions/{region_id}/margins", json={"states": [[0.0, 0.0]]}, headers=mine)
            assert margins.json()["states"]["margin_m"] == pytest.approx([0.05])

            job = {"kind": "evaluate", "controller": "baseline", "trials": 1, "idempotency_key": "pg-1"}
            first = client.post("/api/v1/jobs", json=job, headers=mine).json()
            again = client.post("/api/v1/jobs", json=job, headers=mine).json()
            assert first["id"] == again["id"]
        claimed = queue.claim(db, "worker-a", 30.0)
        assert claimed is not None and claimed.id == first["id"] and claimed.status == "running"
        assert queue.claim(db, "worker-b", 30.0) is None  # claimed once
    finally:
        db.dispose()
