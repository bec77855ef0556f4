"""Shared helpers of the service tests: a migrated SQLite file, users, regions built from GeoJSON."""

from __future__ import annotations

from pathlib import Path

from app import migrate
from app.accounts import create_user
from app.controllers import register_shipped
from app.core.config import Settings
from app.db import Database
from app.models import Controller, Region

ROOT = Path(__file__).parents[1]
OMEGA = 3.0


def settings_for(tmp_path: Path, **overrides) -> Settings:
    return Settings(data_dir=tmp_path / "data", trained_dir=ROOT / "trained", **overrides)


def migrated_database(settings: Settings) -> Database:
    url = settings.resolved_database_url()
    migrate.upgrade(url)
    db = Database(url)
    with db.write() as session:
        register_shipped(session, settings.trained_dir)
    return db


def new_key(db: Database, clinic: str, email: str) -> str:
    with db.write() as session:
        return create_user(session, clinic, email)[1]


def square_geojson(x0: float, x1: float, v0: float, v1: float) -> dict:
    return {"type": "Polygon", "coordinates": [[[x0, v0], [x1, v0], [x1, v1], [x0, v1], [x0, v0]]]}


def insert_square_region(db: Database, clinic_id: int | None, subject_id: int | None) -> int:
    """A region whose PBR and BR are the square x in [-0.05, 0.10] m, v in [-0.3, 0.3] m/s (omega = 3)."""
    square = square_geojson(-0.05, 0.10, -0.1 * OMEGA, 0.1 * OMEGA)
    with db.write() as session:
        controller = session.query(Controller).filter_by(name="baseline").one()
        region = Region(
            clinic_id=clinic_id,
            subject_id=subject_id,
            controller_id=controller.id,
            strategy="dense",
            is_reference=clinic_id is None,
            polygons={"pbr": square, "br": square, "coverage": square},
            figures={"omega_per_s": OMEGA, "pbr_area": 0.15 * 0.6, "br_area": 0.15 * 0.6},
            provenance={"source": "test square"},
            trials_csv="trial,com_x_m,com_v_m_s,success\n0,0.0,0.0,1\n",
        )
        session.add(region)
        session.flush()
        return region.id
