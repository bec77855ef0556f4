"""`balance db backup` while the database is written, and `balance db restore` (refused while it is in use)."""

from __future__ import annotations

import fcntl
import sqlite3
import threading
import time

import pytest
from service_fixtures import migrated_database, settings_for

from app.cli import SERVE_LOCK, main
from app.jobs import queue
from app.models.tables import Clinic


def clinic_names(path) -> list[str]:
    connection = sqlite3.connect(path)
    try:
        return [row[0] for row in connection.execute("SELECT name FROM clinics WHERE name LIKE 'row %' ORDER BY id")]
    finally:
        connection.close()


class Writer(threading.Thread):
    """Commits one clinic row per transaction until stopped; `committed` lists the rows whose commit returned."""

    def __init__(self, db):
        super().__init__(daemon=True)
        self.db, self.committed, self.stop = db, [], threading.Event()

    def run(self) -> None:
        while not self.stop.is_set():
            name = f"row {len(self.committed):06d}"
            with self.db.write() as session:
                session.add(Clinic(name=name))
            self.committed.append(name)

    def wait_for(self, rows: int) -> None:
        deadline = time.monotonic() + 30
        while len(self.committed) < rows and time.monotonic() < deadline:
            time.sleep(0.01)


def test_a_backup_taken_during_writes_restores_every_row_committed_before_it(tmp_path, capsys):
    settings = settings_for(tmp_path)
    db = migrated_database(settings)
    data = ["--data-dir", str(settings.data_dir)]
    backup = tmp_path / "backups" / "balance-backup.db"
    writer = Writer(db)
    writer.start()
    try:
        writer.wait_for(200)
        before = list(writer.committed)
        assert main(["db", "backup", str(backup), *data]) == 0
        during = len(writer.committed)
        writer.wait_for(during + 200)  # the writes go on after it
    finally:
        writer.stop.set()
        writer.join(10)
    assert "backed up" in capsys.readouterr().out
    saved = clinic_names(backup)
    assert saved[: len(before)] == before  # every row committed before the backup began
    assert saved == writer.committed[: len(saved)]  # one moment of the database: a prefix, no gap, nothing torn
    assert len(writer.committed) > len(saved)
    with pytest.raises(SystemExit, match="exists"):
        main(["db", "backup", str(backup), *data])

    # Into a new data directory: the backup's rows exactly.
    elsewhere = tmp_path / "restored"
    assert main(["db", "restore", str(backup), "--data-dir", str(elsewhere)]) == 0
    assert clinic_names(elsewhere / "balance.db") == saved

    # Over the live one: refused while a worker is heard from, or while a serve holds the data directory.
    queue.register_worker(db, "w-backup", "here", 1)
    with pytest.raises(SystemExit, match="worker w-backup"):
        main(["db", "restore", str(backup), *data])
    queue.unregister_worker(db, "w-backup")
    with (settings.data_dir / SERVE_LOCK).open("a") as lock:
        fcntl.flock(lock, fcntl.LOCK_SH)
        with pytest.raises(SystemExit, match="balance serve` is running"):
            main(["db", "restore", str(backup), *data])
    db.dispose()
    assert main(["db", "restore", str(backup), *data]) == 0
    assert clinic_names(settings.data_dir / "balance.db") == saved  # the later rows are gone, the earlier all back


def test_restore_refuses_what_is_not_a_service_database(tmp_path):
    settings = settings_for(tmp_path)
    migrated_database(settings).dispose()
    junk = tmp_path / "junk.db"
    junk.write_bytes(b"not a database" * 100)
    with pytest.raises(SystemExit, match="not a service database"):
        main(["db", "restore", str(junk), "--data-dir", str(settings.data_dir)])


def test_postgresql_is_sent_to_its_own_tools(tmp_path):
    url = "postgresql+psycopg://u:secret@localhost/balance"
    with pytest.raises(SystemExit, match="pg_dump") as exited:
        main(["db", "backup", str(tmp_path / "x.db"), "--database-url", url])
    assert "secret" not in str(exited.value)
