"""What `balance serve` does before it listens: refuse an empty database in a data directory that has been used,
migrate, register controllers, provide the healthy reference."""

from __future__ import annotations

import json
import logging
from pathlib import Path

from sqlalchemy import inspect, select, text
from sqlalchemy.exc import SQLAlchemyError

from app.core import migrate
from app.core.config import DEFAULT_CONTROLLER, Settings
from app.core.db import Database, make_engine, sqlite_path
from app.jobs import queue
from app.jobs.schemas import RegionJobParams, RegionSettings
from app.jobs.submission import region_job_params
from app.models.tables import ACTIVE_JOB_STATUSES, Controller, Job, Region
from app.services.controllers import controller_named, register_shipped

log = logging.getLogger("balance.bootstrap")
REFERENCE_TRIALS = 10_000
REFERENCE_IDEMPOTENCY_KEY = f"reference-region-{DEFAULT_CONTROLLER}"
USED_MARK = ".balance-used"
"""Written into the data directory once serve has prepared a database there: the directory has been used."""
FIRST_KEY_FILE = "first-api-key.txt"


class EmptyDatabaseError(RuntimeError):
    """An empty or missing database in a data directory that held a service's data: serve stops."""


def database_exists(url: str) -> bool:
    """An SQLite file that is there and not empty, or another database with the service's tables."""
    path = sqlite_path(url)
    if path is not None:
        return path.is_file() and path.stat().st_size > 0
    engine = make_engine(url, create=False)
    try:
        with engine.connect() as connection:
            return inspect(connection).has_table("alembic_version")
    finally:
        engine.dispose()


def database_is_empty(url: str) -> bool:
    """No database, or one without a single user (a new one: nothing has been stored in it)."""
    if not database_exists(url):
        return True
    engine = make_engine(url, create=False)
    try:
        with engine.connect() as connection:
            if not inspect(connection).has_table("users"):
                return True
            return not connection.execute(text("SELECT 1 FROM users LIMIT 1")).first()
    except SQLAlchemyError:
        return False  # there, but unreadable: the migrations will say why
    finally:
        engine.dispose()


def signs_of_use(data_dir: Path) -> list[str]:
    """What shows that a service kept its data in this directory: its mark, the first key, trained controllers."""
    signs = [name for name in (USED_MARK, FIRST_KEY_FILE) if (data_dir / name).exists()]
    controllers = data_dir / "controllers"
    if controllers.is_dir() and any(controllers.iterdir()):
        signs.append("controllers/")
    return signs


def refuse_empty_database(settings: Settings) -> None:
    """Raise EmptyDatabaseError when the database is empty or missing but the data directory has been used:
    the data went missing, and a new database would make a new admin and lock out every key."""
    url = settings.resolved_database_url()
    signs = signs_of_use(Path(settings.data_dir))
    if signs and database_is_empty(url):
        where = sqlite_path(url) or "the database"
        raise EmptyDatabaseError(
            f"the database {where} is missing or empty, but the data directory {settings.data_dir} has been "
            f"used ({', '.join(signs)}): restore it (`balance db restore BACKUP`), or start on a new empty "
            "database with --allow-empty-database"
        )


def import_reference(session, controller: Controller, directory: Path) -> Region:
    payload = json.loads((directory / "region.json").read_text())
    trials = directory / "trials.csv"
    region = Region(
        controller_id=controller.id,
        strategy=payload["strategy"],
        is_reference=True,
        polygons=payload["polygons"],
        figures=payload["figures"],
        provenance={**payload["provenance"], "imported_from": str(directory)},
        trials_csv=trials.read_text() if trials.is_file() else None,
    )
    session.add(region)
    session.flush()
    return region


def ensure_reference(db: Database, settings: Settings) -> str:
    """Import trained/<DEFAULT_CONTROLLER>/reference/region.json, or queue a dense healthy region job (once)."""
    with db.write() as session:
        controller = controller_named(session, DEFAULT_CONTROLLER)
        if controller is None:
            return f"no {DEFAULT_CONTROLLER} controller: no reference region"
        existing = session.scalar(
            select(Region).where(Region.is_reference.is_(True), Region.controller_id == controller.id)
        )
        if existing is not None:
            return f"reference region #{existing.id}"
        directory = Path(controller.path) / "reference"
        if (directory / "region.json").is_file():
            return f"imported reference region #{import_reference(session, controller, directory).id}"
        pending = session.scalar(
            select(Job).where(Job.idempotency_key == REFERENCE_IDEMPOTENCY_KEY, Job.status.in_(ACTIVE_JOB_STATUSES))
        )
        if pending is not None:
            return f"reference region job #{pending.id} pending"
        choice = RegionSettings(strategy="dense", trials=REFERENCE_TRIALS, seed=0)  # no subject: DEFAULT_CONTROLLER
        params = region_job_params(session, settings, choice, reference=True)
        job, _ = queue.submit(session, None, params, priority=-1)
        # Set after submit, which would otherwise return an earlier (finished or failed) reference job.
        job.idempotency_key = REFERENCE_IDEMPOTENCY_KEY
        return f"queued reference region job #{job.id}"


def ensure_matched_references(db: Database) -> str:
    """Queue the matched healthy reference of every region job's region that has none (regions stored before
    the service queued them itself); regions without a job (imported) are left as they are."""
    from app.jobs.results import queue_matched_reference

    queued = []
    with db.write() as session:
        stored = session.scalars(select(Region).where(Region.is_reference.is_(False), Region.job_id.is_not(None)))
        for region in stored.all():
            params = RegionJobParams.model_validate(session.get(Job, region.job_id).params)
            job = queue_matched_reference(session, region, params)
            if job is not None:
                session.flush()
                queued.append(job.id)
    return f"matched references: queued jobs {queued}" if queued else "matched references: none missing"


FIRST_CLINIC = "Local clinic"
FIRST_EMAIL = "admin@localhost"


def ensure_first_user(db: Database, settings: Settings) -> str:
    """On an empty database, create one clinic user so that a fresh `balance serve` can be logged into.

    The key is printed once and written to DATA_DIR/first-api-key.txt (readable by the owner only).
    """
    from app.models.tables import User
    from app.services.accounts import create_user

    with db.write() as session:
        if session.scalar(select(User).limit(1)) is not None:
            return "users: existing"
        _, key = create_user(session, FIRST_CLINIC, FIRST_EMAIL, role="admin")
    path = Path(settings.data_dir) / FIRST_KEY_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    path.touch(mode=0o600)
    path.chmod(0o600)
    path.write_text(key + "\n")
    # The key itself goes to that file only, never to the log.
    return f"first user {FIRST_EMAIL} ({FIRST_CLINIC}, admin); its API key is in {path} (owner-only)"


def backfill_margin_grids(settings: Settings) -> list[int]:
    """Build and store the margin grid of every region stored without one (imported references, regions
    stored before grids were): the ids done. `balance serve` runs it in a niced process after start-up."""
    from app.models.service import MarginGrid
    from app.services import margin_grids

    db = Database(settings.resolved_database_url())
    done = []
    try:
        with db.read() as session:
            missing = session.execute(
                select(Region.id, Region.polygons, Region.figures)
                .outerjoin(MarginGrid, MarginGrid.region_id == Region.id)
                .where(MarginGrid.region_id.is_(None))
            ).all()
        for region_id, polygons, figures in missing:
            if "br" not in polygons or "omega_per_s" not in figures:
                continue
            encoded = margin_grids.encode(margin_grids.build(polygons["br"], figures["omega_per_s"]))
            with db.write() as session:
                if session.get(Region, region_id) is not None and session.get(MarginGrid, region_id) is None:
                    margin_grids.store(session, region_id, encoded)
                    done.append(region_id)
    finally:
        db.dispose()
    if done:
        log.info("margin grids built for regions %s", done)
    return done


def run_backfill(settings: Settings) -> None:
    """Entry point of the spawned back-fill process."""
    import os

    os.nice(settings.job_niceness)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    try:
        backfill_margin_grids(settings)
    except Exception:
        log.exception("margin grid back-fill failed")


def mark_used(settings: Settings) -> None:
    path = Path(settings.data_dir) / USED_MARK
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists():
        path.write_text(f"a balance service keeps its data here; database {settings.resolved_database_url()}\n")


def prepare(settings: Settings, allow_empty_database: bool = False) -> list[str]:
    """Migrate (creating the database on a new data directory) and provide what the service needs; an empty
    database in a used data directory is refused (EmptyDatabaseError) unless `allow_empty_database`."""
    url = settings.resolved_database_url()
    if not allow_empty_database:
        refuse_empty_database(settings)
    migrate.upgrade(url)
    db = Database(url)
    try:
        with db.write() as session:
            names = [c.name for c in register_shipped(session, Path(settings.trained_dir))]
        notes = [
            f"controllers: {', '.join(names)}",
            ensure_reference(db, settings),
            ensure_first_user(db, settings),
            ensure_matched_references(db),
        ]
    finally:
        db.dispose()
    mark_used(settings)
    for note in notes:
        log.info(note)
    return notes
