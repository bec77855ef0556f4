"""`balance`: the engine's commands plus the service's (serve, worker, db, users, keys, bench api,
subject-region and soak).

Only `balance db upgrade` (and `balance db restore`) and the first `balance serve` on a new data directory make a
database; every other command needs the one that is there."""

from __future__ import annotations

import argparse
import fcntl
import json
import logging
import os
import signal
import sys
import threading
from pathlib import Path

from app.jobs.schemas import ADAPTIVE_JOB_OPTIONS
from engine import cli as engine_cli
from engine.options import add_flags
from engine.region.config import AdaptiveConfig


def _settings(args: argparse.Namespace):
    from app.core.config import Settings

    overrides = {}
    for name in ("host", "port", "workers", "data_dir", "database_url", "ray_address"):
        value = getattr(args, name, None)
        if value is not None:
            overrides[name] = value
    return Settings(**overrides)


SERVE_LOCK = "serve.lock"
"""Held (shared) in the data directory by every running `balance serve`; `balance db restore` needs it alone."""


def _hold_serve_lock(data_dir: Path):
    """The open lock file, flock'ed shared until this process ends."""
    data_dir.mkdir(parents=True, exist_ok=True)
    handle = (data_dir / SERVE_LOCK).open("a")
    fcntl.flock(handle, fcntl.LOCK_SH)
    return handle


def cmd_serve(args: argparse.Namespace) -> int:
    import multiprocessing as mp

    import uvicorn

    from app.bootstrap import EmptyDatabaseError, prepare, run_backfill
    from app.jobs.supervisor import Supervisor
    from app.main import create_app

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    settings = _settings(args)
    lock = _hold_serve_lock(Path(settings.data_dir))
    try:
        notes = prepare(settings, allow_empty_database=args.allow_empty_database)
    except EmptyDatabaseError as e:
        print(f"balance serve: error: {e}", file=sys.stderr, flush=True)
        lock.close()
        return 2
    for note in notes:
        print(note, flush=True)
    backfill = mp.get_context("spawn").Process(target=run_backfill, args=(settings,), name="balance-grids", daemon=True)
    backfill.start()
    # Joined as soon as it ends, so that the finished builder does not stay a zombie for the server's lifetime.
    threading.Thread(target=backfill.join, name="balance-grids-reaper", daemon=True).start()
    supervisor = Supervisor(settings, settings.workers).start()
    print(
        f"{settings.workers} supervised worker process(es); listening on http://{settings.host}:{settings.port}",
        flush=True,
    )
    # uvicorn shuts down on SIGTERM and then re-raises it with the handler it found; the default one would
    # kill this process before the workers are stopped, so the handler found is one that unwinds instead.
    signal.signal(signal.SIGTERM, _exit_on_signal)
    status = 0
    try:
        uvicorn.run(create_app(settings), host=settings.host, port=settings.port, log_level="info")
    except _Stopped:
        pass  # SIGTERM: a requested shutdown (uvicorn, if it was up, has closed its connections), not a failure
    except SystemExit as e:
        # uvicorn's own exit, after it logged why: 3 when it could not start (the port taken, the app's
        # start-up failed).
        status = _exit_status(e.code)
        if status:
            print(f"balance serve: error: the server stopped with exit status {status}", file=sys.stderr, flush=True)
    finally:
        supervisor.stop()  # SIGTERM: each worker stops its running job (re-queued) and exits
        if backfill.is_alive():
            backfill.terminate()
        lock.close()
    return status


class _Stopped(SystemExit):
    """SIGTERM's unwinding of `balance serve`, told apart from uvicorn's `sys.exit` on a failure."""


def _exit_on_signal(signum: int, _frame) -> None:
    raise _Stopped(128 + signum)


def _exit_status(code: object) -> int:
    """The exit status of `sys.exit(code)`: the number, 0 for None, 1 for a message."""
    if code is None:
        return 0
    return code if isinstance(code, int) else 1


def cmd_worker(args: argparse.Namespace) -> int:
    from app.jobs.worker import run_worker

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    run_worker(_settings(args), max_jobs=args.max_jobs)
    return 0


def cmd_db_upgrade(args: argparse.Namespace) -> int:
    from app.core import migrate

    url = _settings(args).resolved_database_url()
    migrate.upgrade(url, args.revision)
    print(f"upgraded {url} to {args.revision}")
    return 0


def cmd_db_downgrade(args: argparse.Namespace) -> int:
    from app.core import migrate

    url = _settings(args).resolved_database_url()
    migrate.downgrade(url, args.revision)
    print(f"downgraded {url} to {args.revision}")
    return 0


def cmd_users_create(args: argparse.Namespace) -> int:
    from app.services.accounts import create_user

    db = _database(args)
    try:
        with db.write() as session:
            user, key = create_user(session, args.clinic, args.email, args.role)
            payload = {"clinic": args.clinic, "email": user.email, "role": user.role, "api_key": key}
    except ValueError as e:
        raise SystemExit(str(e)) from None
    finally:
        db.dispose()
    if args.json:
        print(json.dumps(payload))
    else:
        print(f"API key for {user.email} ({args.clinic}, {user.role}), shown once:\n{key}")
    return 0


def _database(args: argparse.Namespace):
    """The existing database, migrated to head; a missing one stops the command (no new one is made)."""
    from app.bootstrap import database_exists
    from app.core import migrate
    from app.core.db import Database

    url = _settings(args).resolved_database_url()
    if not database_exists(url):
        raise SystemExit(
            f"balance: error: no database at {_shown(url)}: `balance db upgrade` makes a new one, "
            "`balance db restore BACKUP` brings back a backup"
        )
    migrate.upgrade(url)
    return Database(url)


def _shown(url: str) -> str:
    """The URL without its password."""
    from sqlalchemy.engine import make_url

    return make_url(url).render_as_string(hide_password=True)


def _sqlite_file(args: argparse.Namespace, command: str) -> Path:
    """The SQLite file of the settings; another database stops the command with its own tools' route."""
    from app.core.db import sqlite_path

    url = _settings(args).resolved_database_url()
    path = sqlite_path(url)
    if path is None:
        raise SystemExit(
            f"balance db {command}: error: {_shown(url)} is not an SQLite file; back up PostgreSQL with "
            "pg_dump and restore it with pg_restore (docs/operations.md)"
        )
    return path


def cmd_db_backup(args: argparse.Namespace) -> int:
    from app.core.db import backup_sqlite

    source = _sqlite_file(args, "backup")
    if not source.is_file():
        raise SystemExit(f"balance db backup: error: no database at {source}")
    target = Path(args.path)
    if target.exists() and not args.force:
        raise SystemExit(f"balance db backup: error: {target} exists (--force overwrites it)")
    target.parent.mkdir(parents=True, exist_ok=True)
    pages = backup_sqlite(source, target)
    print(f"backed up {source} to {target} ({pages} pages, {target.stat().st_size} bytes)")
    return 0


def _server_running(settings, path: Path) -> str | None:
    """Why the database is in use (a serve holding its lock, a worker heard from lately), or None."""
    lock_path = Path(settings.data_dir) / SERVE_LOCK
    if lock_path.exists():
        with lock_path.open("a") as handle:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                return f"`balance serve` is running on {settings.data_dir}"
            fcntl.flock(handle, fcntl.LOCK_UN)
    if not path.is_file():
        return None
    from app.core.db import Database
    from app.jobs import queue

    db = Database(settings.resolved_database_url())
    try:
        with db.read() as session:
            workers = queue.live_workers(session, settings.lease_seconds)
    except Exception:  # an old or broken database: no workers table to ask
        workers = []
    finally:
        db.dispose()
    if workers:
        return f"worker {workers[0].id} (pid {workers[0].pid}) was heard from in the last {settings.lease_seconds:g} s"
    return None


def cmd_db_restore(args: argparse.Namespace) -> int:
    from app.core.db import restore_sqlite, verify_sqlite

    settings = _settings(args)
    target = _sqlite_file(args, "restore")
    backup = Path(args.path)
    if not backup.is_file():
        raise SystemExit(f"balance db restore: error: no backup at {backup}")
    busy = _server_running(settings, target)
    if busy:
        raise SystemExit(f"balance db restore: error: {busy}; stop it first (the database must not be in use)")
    try:
        verify_sqlite(backup)
    except ValueError as e:
        raise SystemExit(f"balance db restore: error: {e}") from None
    pages = restore_sqlite(backup, target)
    print(f"restored {target} from {backup} ({pages} pages); `balance serve` migrates it if it is older")
    return 0


def cmd_users_revoke(args: argparse.Namespace) -> int:
    from app.services.accounts import revoke_key_id, revoke_user_keys

    db = _database(args)
    try:
        with db.write() as session:
            if args.key_id is not None:
                done = revoke_key_id(session, args.key_id)
                if done is None:
                    raise SystemExit(f"no API key #{args.key_id} (see `balance keys list`)")
                revoked = [args.key_id] if done else []
            else:
                revoked = revoke_user_keys(session, args.email)
                if revoked is None:
                    raise SystemExit(f"no user {args.email}")
    finally:
        db.dispose()
    if args.json:
        print(json.dumps({"revoked": revoked}))
    else:
        print(f"revoked keys {revoked} (and their dashboard sessions)" if revoked else "nothing to revoke")
    return 0


def cmd_keys_list(args: argparse.Namespace) -> int:
    from sqlalchemy import select

    from app.models.tables import Clinic
    from app.services.accounts import list_keys

    db = _database(args)
    try:
        with db.read() as session:
            clinic_id = None
            if args.clinic is not None:
                clinic_id = session.scalar(select(Clinic.id).where(Clinic.name == args.clinic))
                if clinic_id is None:
                    raise SystemExit(f"no clinic {args.clinic!r}")
            keys = list_keys(session, clinic_id, include_revoked=not args.active)
    finally:
        db.dispose()
    rows = [
        {
            "id": k.id,
            "prefix": k.prefix,
            "clinic": k.clinic,
            "email": k.email,
            "role": k.role,
            "created_at": k.created_at.isoformat() + "Z",
            "revoked_at": k.revoked_at.isoformat() + "Z" if k.revoked_at else None,
        }
        for k in keys
    ]
    if args.json:
        print(json.dumps(rows))
        return 0
    print(f"{'id':>4}  {'prefix':<10}  {'role':<9}  {'revoked':<20}  clinic / email")
    for r in rows:
        revoked = r["revoked_at"] or "-"
        print(f"{r['id']:>4}  {r['prefix']:<10}  {r['role']:<9}  {revoked:<20}  {r['clinic']} / {r['email']}")
    return 0


def cmd_bench_soak(args: argparse.Namespace) -> int:
    from app.benchmarks.soak import bench_soak

    seconds = args.seconds if args.seconds is not None else args.minutes * 60
    result = bench_soak(seconds, workers=args.workers, trained_dir=args.trained_dir, progress=not args.json)
    print(json.dumps(result, indent=2) if args.json else "\n".join(engine_cli.text_lines(result)))
    return 0 if result["verdict"] == "ok" else 1


def cmd_bench_api(args: argparse.Namespace) -> int:
    from app.benchmarks.api import bench_api

    result = bench_api(args.requests, args.connections, args.batch_states, with_job=not args.no_job)
    print(json.dumps(result, indent=2) if args.json else "\n".join(f"{k}: {v}" for k, v in result.items()))
    return 0


def _json_object(text: str) -> dict:
    try:
        value = json.loads(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"not JSON ({e})") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError("""must be a JSON object, such as '{"strength": 0.7}'""")
    return value


def cmd_bench_subject_region(args: argparse.Namespace) -> int:
    from app.benchmarks.subject_region import bench_subject_region

    adaptive = {name: getattr(args, name) for name in ADAPTIVE_JOB_OPTIONS}
    result = bench_subject_region(
        args.profile, adaptive, args.sim_workers, args.controller, args.repeats, args.trained_dir
    )
    print(json.dumps(result, indent=2) if args.json else "\n".join(engine_cli.text_lines(result)))
    return 0


def _service_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--data-dir", help="default ./data (BALANCE_DATA_DIR)")
    p.add_argument("--database-url", help="default sqlite:///DATA_DIR/balance.db (BALANCE_DATABASE_URL)")


def _ray_option(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--ray",
        dest="ray_address",
        metavar="ADDRESS",
        help="jobs run their trials and rollouts on this Ray cluster, HOST:PORT of its head "
        "(default: BALANCE_RAY_ADDRESS, else local processes)",
    )


def parser() -> argparse.ArgumentParser:
    cli = engine_cli.command_line()
    p, sub = cli.parser, cli.commands

    serve = sub.add_parser("serve", help="the API and dashboard, with N job workers")
    serve.add_argument("--host", help="default 127.0.0.1 (BALANCE_HOST)")
    serve.add_argument("--port", type=engine_cli.int_range(1, 65535, "--port"))
    serve.add_argument("--workers", type=engine_cli.int_range(0, 64, "--workers"), help="default 1 (BALANCE_WORKERS)")
    serve.add_argument(
        "--allow-empty-database",
        action="store_true",
        help="start even though the database is missing or empty in a data directory that has been used",
    )
    _service_options(serve)
    _ray_option(serve)
    serve.set_defaults(fn=cmd_serve)

    worker = sub.add_parser("worker", help="one job worker in the foreground")
    worker.add_argument("--max-jobs", type=engine_cli.int_range(1, 10**9, "--max-jobs"), help="exit after N jobs")
    _service_options(worker)
    _ray_option(worker)
    worker.set_defaults(fn=cmd_worker)

    db = sub.add_parser("db", help="the service database").add_subparsers(dest="db_command", required=True)
    up = db.add_parser("upgrade", help="apply the Alembic migrations")
    up.add_argument("--revision", default="head")
    _service_options(up)
    up.set_defaults(fn=cmd_db_upgrade)
    down = db.add_parser("downgrade", help="revert migrations")
    down.add_argument("--revision", default="base")
    _service_options(down)
    down.set_defaults(fn=cmd_db_downgrade)
    backup = db.add_parser("backup", help="copy the SQLite database to PATH with the online backup API (live)")
    backup.add_argument("path", metavar="PATH")
    backup.add_argument("--force", action="store_true", help="overwrite PATH")
    _service_options(backup)
    backup.set_defaults(fn=cmd_db_backup)
    restore = db.add_parser("restore", help="replace the SQLite database with a backup (no server may be running)")
    restore.add_argument("path", metavar="PATH")
    _service_options(restore)
    restore.set_defaults(fn=cmd_db_restore)

    users = sub.add_parser("users", help="clinic users").add_subparsers(dest="users_command", required=True)
    create = users.add_parser("create", help="add a user (and the clinic if new); prints a new API key once")
    create.add_argument("--clinic", required=True)
    create.add_argument("--email", required=True)
    create.add_argument(
        "--role", choices=("admin", "clinician"), default="clinician", help="admin: may also train and manage keys"
    )
    create.add_argument("--json", action="store_true")
    _service_options(create)
    create.set_defaults(fn=cmd_users_create)
    revoke = users.add_parser("revoke", help="revoke a user's keys (or one key); their dashboard sessions end")
    which = revoke.add_mutually_exclusive_group(required=True)
    which.add_argument("--email", help="every key of this user")
    which.add_argument("--key-id", type=engine_cli.int_range(1, 2**63 - 1, "--key-id"), help="one key (keys list)")
    revoke.add_argument("--json", action="store_true")
    _service_options(revoke)
    revoke.set_defaults(fn=cmd_users_revoke)

    keys = sub.add_parser("keys", help="API keys").add_subparsers(dest="keys_command", required=True)
    listing = keys.add_parser("list", help="every key: id, prefix, clinic, user, role, created, revoked")
    listing.add_argument("--clinic", help="this clinic's keys only")
    listing.add_argument("--active", action="store_true", help="unrevoked keys only")
    listing.add_argument("--json", action="store_true")
    _service_options(listing)
    listing.set_defaults(fn=cmd_keys_list)

    ba = cli.bench.add_parser("api", help="margin requests per second and latency, and one large batch, over HTTP")
    ba.add_argument("--requests", type=engine_cli.int_range(10, 10**6, "--requests"), default=2000)
    ba.add_argument("--connections", type=engine_cli.int_range(1, 64, "--connections"), default=8)
    ba.add_argument("--batch-states", type=engine_cli.int_range(1, 10**6, "--batch-states"), default=100_000)
    ba.add_argument("--no-job", action="store_true", help="do not run a region job during the measurement")
    ba.add_argument("--json", action="store_true")
    ba.set_defaults(fn=cmd_bench_api)

    bsr = cli.bench.add_parser(
        "subject-region", help="time from a new subject to its adaptive region, through a real service and worker"
    )
    bsr.add_argument(
        "--profile",
        type=_json_object,
        default='{"side_strength": {"l": 0.5}}',  # the left side at 50%: argparse parses it like a given one
        help="the subject's muscle profile, a JSON object",
    )
    bsr.add_argument("--controller", help="default: the service's choice for a subject (the conditioned controller)")
    add_flags(bsr, AdaptiveConfig, only=ADAPTIVE_JOB_OPTIONS)
    bsr.add_argument(
        "--sim-workers", type=engine_cli.int_range(1, 16, "--sim-workers"), default=2, help="simulation processes"
    )
    bsr.add_argument("--repeats", type=engine_cli.int_range(1, 100, "--repeats"), default=1, help="subjects timed")
    bsr.add_argument("--trained-dir", type=Path, help="shipped controllers (default ./trained, BALANCE_TRAINED_DIR)")
    bsr.add_argument("--json", action="store_true")
    bsr.set_defaults(fn=cmd_bench_subject_region)

    soak = cli.bench.add_parser(
        "soak", help="mixed traffic, jobs, kills and a held lock against `balance serve`; 5xx, lost jobs, memory"
    )
    length = soak.add_mutually_exclusive_group()
    length.add_argument("--minutes", type=float, default=30.0, help="how long the traffic lasts (default 30)")
    length.add_argument("--seconds", type=float, help="the same in seconds (short runs)")
    soak.add_argument("--workers", type=engine_cli.int_range(1, 8, "--workers"), default=2)
    soak.add_argument("--trained-dir", type=Path, help="shipped controllers (default ./trained, BALANCE_TRAINED_DIR)")
    soak.add_argument("--json", action="store_true")
    soak.set_defaults(fn=cmd_bench_soak)
    return p


def main(argv: list[str] | None = None) -> int:
    return engine_cli.run_command(parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
