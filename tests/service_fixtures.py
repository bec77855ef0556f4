"""Shared helpers of the service tests: a migrated SQLite file, users, regions built from GeoJSON."""

from __future__ import annotations

import json
from pathlib import Path

from app.core import migrate
from app.core.config import Settings
from app.core.db import Database
from app.models.tables import Controller, Region
from app.services.accounts import create_user
from app.services.controllers import register_shipped

ROOT = Path(__file__).parents[1]
OMEGA = 3.0


def settings_for(tmp_path: Path, **overrides) -> Settings:
    return Settings(**({"data_dir": tmp_path / "data", "trained_dir": ROOT / "trained"} | overrides))


def migrated_database(settings: Settings) -> Database:
    url = settings.resolved_database_url()
    migrate.upgrade(url)
    db = Database(url)
    with db.write() as session:
        register_shipped(session, settings.trained_dir)
    return db


def new_key(db: Database, clinic: str, email: str, role: str = "admin") -> str:
    with db.write() as session:
        return create_user(session, clinic, email, role)[1]


def csrf_token(html: str) -> str:
    """The CSRF token of a dashboard page's forms."""
    return html.split('name="csrf_token" value="')[1].split('"')[0]


def login(client, key: str):
    """Log a TestClient into the dashboard as a browser would: the login page's token, then the form."""
    token = csrf_token(client.get("/").text)
    return client.post("/login", data={"api_key": key, "csrf_token": token}, follow_redirects=False)


def post_form(client, path: str, data: dict, page: str = "/", **kwargs):
    """A dashboard form POST with the token of the page it is on (as the browser sends it)."""
    token = csrf_token(client.get(page).text)
    return client.post(path, data={**data, "csrf_token": token}, **kwargs)


def square_geojson(x0: float, x1: float, v0: float, v1: float) -> dict:
    return {"type": "Polygon", "coordinates": [[[x0, v0], [x1, v0], [x1, v1], [x0, v1], [x0, v0]]]}


def insert_region(db: Database, controller: str, **fields) -> int:
    """A region row of the named controller with the given columns: its id."""
    with db.write() as session:
        region = Region(controller_id=session.query(Controller).filter_by(name=controller).one().id, **fields)
        session.add(region)
        session.flush()
        return region.id


def insert_square_region(db: Database, clinic_id: int | None, subject_id: int | None) -> int:
    """A region whose PBR and BR are the square x in [-0.05, 0.10] m, v in [-0.3, 0.3] m/s (omega = 3)."""
    square = square_geojson(-0.05, 0.10, -0.1 * OMEGA, 0.1 * OMEGA)
    return insert_region(
        db,
        "baseline",
        clinic_id=clinic_id,
        subject_id=subject_id,
        strategy="dense",
        is_reference=clinic_id is None,
        polygons={"pbr": square, "br": square, "coverage": square},
        figures={"omega_per_s": OMEGA, "pbr_area": 0.15 * 0.6, "br_area": 0.15 * 0.6},
        provenance={"source": "test square"},
        trials_csv="trial,com_x_m,com_v_m_s,success\n0,0.0,0.0,1\n",
    )


FROZEN_REGIONS = Path(__file__).parents[1] / "trained" / "experiments" / "gen1_method1"
"""Real regions that stay as they are (the first generation's method 1: reference, adaptive, profiles), for
tests whose figures are theirs; the shipped trained/method1 regions change whenever they are regenerated."""


def insert_shipped_region(
    db: Database, directory: Path, clinic_id: int | None, subject_id: int | None, reference: bool = False
) -> int:
    """A region row from a region.json written by `balance region` (real polygons and figures)."""
    payload = json.loads((directory / "region.json").read_text())
    fields = {k: payload[k] for k in ("strategy", "polygons", "figures", "provenance")}
    return insert_region(db, "method1", clinic_id=clinic_id, subject_id=subject_id, is_reference=reference, **fields)


def children_of(pid: int) -> list[int]:
    """The live processes whose parent is pid (from /proc)."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(entry.name))
    return out


def alive(pid: int) -> bool:
    """Running (not gone, not a zombie)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


SHIPPED_METHOD1 = ROOT / "trained" / "method1"


LEARNED_CLINIC_CONTROLLER = "clinic"
"""The human model's learned profile-conditioned controller (docs/clinic-controller.md)."""


def shipped_dir(root: Path, conditioned: bool) -> Path:
    """A trained/ directory of method1 and, if `conditioned`, the profile-conditioned controller (the
    repository's, linked): a deployment with or without it."""
    from app.core.config import SUBJECT_CONTROLLER

    root.mkdir(parents=True, exist_ok=True)
    (root / "method1").symlink_to(SHIPPED_METHOD1, target_is_directory=True)
    if conditioned:  # the subjects' default and the learned profile-conditioned controller of the human model
        for name in dict.fromkeys((SUBJECT_CONTROLLER, LEARNED_CLINIC_CONTROLLER)):
            (root / name).symlink_to(ROOT / "trained" / name, target_is_directory=True)
    return root
