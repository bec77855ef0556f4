"""The database is watched (issue 35, items 4 and 8): a deleted, replaced or read-only SQLite file makes health
a 503 naming it and every request that needs it a 503 that says why, never a write into an unlinked file; no
command but `balance db upgrade` and a first `balance serve` makes a database, and serve refuses an empty one in
a data directory that has been used."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap

import pytest
from fastapi.testclient import TestClient
from service_fixtures import ROOT, migrated_database, new_key, settings_for
from sqlalchemy.exc import OperationalError

from app.bootstrap import EmptyDatabaseError, prepare
from app.cli import main
from app.core.db import Database, DatabaseFileError
from app.jobs.worker import transient
from app.main import create_app


def db_path(settings):
    return settings.data_dir / "balance.db"


@pytest.fixture
def served(tmp_path):
    settings = settings_for(tmp_path, lookup_cache_seconds=0)
    db = migrated_database(settings)
    key = new_key(db, "Watch clinic", "w@example.org")
    with TestClient(create_app(settings)) as client:
        client.headers["X-API-Key"] = key
        assert client.post("/api/v1/subjects", json={"label": "before"}).status_code == 201
        yield settings, client
    db.dispose()


def assert_refused(client, word: str) -> None:
    wrote = client.post("/api/v1/subjects", json={"label": "after"})
    assert wrote.status_code == 503 and word in wrote.json()["detail"] and "balance.db" in wrote.json()["detail"]
    assert wrote.headers["Retry-After"]
    assert client.get("/api/v1/subjects").status_code == 503
    health = client.get("/api/v1/health")
    assert health.status_code == 503
    assert [p for p in health.json()["problems"] if "balance.db" in p and word in p], health.json()


def test_a_deleted_database_is_a_503_and_no_write_goes_to_the_unlinked_file(served):
    settings, client = served
    db_path(settings).unlink()
    assert_refused(client, "missing")
    assert not db_path(settings).exists()  # nothing made a new empty one in its place


def test_a_replaced_database_is_a_503(served):
    settings, client = served
    copy = settings.data_dir / "copy.db"
    shutil.copy(db_path(settings), copy)
    os.replace(copy, db_path(settings))
    assert_refused(client, "replaced")


def test_a_read_only_data_directory_makes_health_a_503(tmp_path):
    """A read-only bind mount of the data directory, in a mount namespace of its own (root can write through a
    chmod)."""
    settings = settings_for(tmp_path)
    migrated_database(settings).dispose()
    script = textwrap.dedent(
        f"""
        import sys
        sys.path.insert(0, {str(ROOT / "tests")!r})
        from fastapi.testclient import TestClient
        from service_fixtures import settings_for
        from app.main import create_app
        from pathlib import Path
        with TestClient(create_app(settings_for(Path({str(tmp_path)!r})))) as client:
            health = client.get("/api/v1/health")
            wrote = client.post("/api/v1/subjects", json={{"label": "x"}}, headers={{"X-API-Key": "bk_x"}})
        print(health.status_code, health.json()["problems"], wrote.status_code)
        """
    )
    data = str(settings.data_dir)
    mount = f"mount --bind {data} {data} && mount -o remount,bind,ro {data}"
    probe = subprocess.run(["unshare", "-m", "sh", "-c", mount], capture_output=True)
    if probe.returncode != 0:
        pytest.skip(f"no private read-only mount here: {probe.stderr.decode().strip()}")
    done = subprocess.run(
        ["unshare", "-m", "sh", "-c", f'{mount} && exec "$0" -c "$1"', sys.executable, script],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    status, problems, write_status = done.stdout.strip().split(" ", 1)[0], done.stdout, done.stdout.split()[-1]
    assert status == "503" and "cannot be written" in problems and "balance.db" in problems, done.stdout
    assert write_status in ("401", "503"), done.stdout  # no key may be checked either: nothing can be written


def test_a_missing_database_is_a_transient_error_for_workers(tmp_path):
    db = Database(f"sqlite:///{tmp_path / 'absent.db'}")
    with pytest.raises(DatabaseFileError) as raised, db.write():
        pass
    assert isinstance(raised.value, OperationalError) and transient(raised.value)
    assert "missing" in str(raised.value) and not (tmp_path / "absent.db").exists()
    db.dispose()


@pytest.mark.parametrize(
    "command",
    [
        ["keys", "list"],
        ["users", "create", "--clinic", "C", "--email", "c@example.org"],
        ["users", "revoke", "--email", "c@x"],
    ],
    ids=["keys-list", "users-create", "users-revoke"],
)
def test_commands_need_an_existing_database_and_make_none(tmp_path, capsys, command):
    data_dir = tmp_path / "data"
    with pytest.raises(SystemExit) as exited:
        main([*command, "--data-dir", str(data_dir)])
    assert exited.value.code != 0 and "no database at" in str(exited.value.code)
    assert "balance db upgrade" in str(exited.value.code)
    assert not (data_dir / "balance.db").exists()


def test_serve_refuses_an_empty_database_in_a_used_data_directory(tmp_path, capsys):
    settings = settings_for(tmp_path)
    prepare(settings)  # the first serve: a new database, the first admin's key
    first_key = (settings.data_dir / "first-api-key.txt").read_text()
    for leftover in settings.data_dir.glob("balance.db*"):
        leftover.unlink()
    assert main(["serve", "--data-dir", str(settings.data_dir), "--workers", "0"]) == 2
    err = capsys.readouterr().err
    assert "has been used" in err and "--allow-empty-database" in err and "first-api-key.txt" in err
    assert not db_path(settings).exists()
    # `balance db upgrade` may make a new one, but it is empty: serve still refuses it ...
    assert main(["db", "upgrade", "--data-dir", str(settings.data_dir)]) == 0
    with pytest.raises(EmptyDatabaseError):
        prepare(settings)
    assert (settings.data_dir / "first-api-key.txt").read_text() == first_key  # not rewritten
    # ... unless told to start on it.
    prepare(settings, allow_empty_database=True)
    assert (settings.data_dir / "first-api-key.txt").read_text() != first_key


def test_a_first_serve_on_a_new_data_directory_makes_its_database(tmp_path):
    settings = settings_for(tmp_path)
    prepare(settings)
    assert db_path(settings).is_file() and (settings.data_dir / "first-api-key.txt").is_file()
    prepare(settings)  # a restart on its own data: fine
