"""SQLAlchemy engine and sessions for SQLite: WAL, busy timeout and foreign keys on every connection.

Python's sqlite3 module does not BEGIN before a SELECT in its legacy transaction mode, so autocommit is
switched on at the driver and SQLAlchemy's `begin` event emits BEGIN itself: deferred by default, or
`BEGIN IMMEDIATE` on connections whose execution options carry `begin_mode="IMMEDIATE"` (used for every
write, so that a transaction never fails to upgrade its read lock). Create engines inside each process.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session, sessionmaker

BUSY_TIMEOUT_MS = 30_000
POOL_SIZE = 16


def finite_json(value: Any) -> str:
    """JSON with NaN and infinities as null, as the API writes them: PostgreSQL's JSON refuses them (a dense
    region with no trial inside its PBR has a NaN internal success rate)."""
    return json.dumps(_finite(value))


def _finite(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value


def make_engine(url: str) -> Engine:
    parsed = make_url(url)
    if parsed.get_backend_name() != "sqlite":
        return create_engine(url, pool_pre_ping=True, json_serializer=finite_json)
    if parsed.database and parsed.database != ":memory:":
        Path(parsed.database).parent.mkdir(parents=True, exist_ok=True)
    # Each request thread holds a connection while it waits on the database's lock (up to BUSY_TIMEOUT_MS):
    # the pool must not run out before that (a 5 + 10 pool once made 50 concurrent writers 500s). Connections to
    # a file are cheap, and the threads using them are bounded by the server's thread pool.
    on_file = bool(parsed.database) and parsed.database != ":memory:"
    pool = {"pool_size": POOL_SIZE, "max_overflow": -1} if on_file else {}
    engine = create_engine(url, connect_args={"check_same_thread": False, "timeout": BUSY_TIMEOUT_MS / 1000}, **pool)

    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_connection, _record) -> None:
        dbapi_connection.isolation_level = None
        cursor = dbapi_connection.cursor()
        cursor.execute("PRAGMA journal_mode=WAL")
        cursor.execute(f"PRAGMA busy_timeout={BUSY_TIMEOUT_MS}")
        cursor.execute("PRAGMA foreign_keys=ON")
        cursor.execute("PRAGMA synchronous=NORMAL")
        cursor.close()

    @event.listens_for(engine, "begin")
    def _on_begin(connection) -> None:
        mode = connection.get_execution_options().get("begin_mode", "")
        connection.exec_driver_sql(f"BEGIN {mode}".strip())

    return engine


class Database:
    """One engine per process, with a deferred (read) and an immediate (write) session factory."""

    def __init__(self, url: str):
        self.url = url
        self.engine = make_engine(url)
        self._read = sessionmaker(self.engine, expire_on_commit=False)
        self._write = sessionmaker(self.engine.execution_options(begin_mode="IMMEDIATE"), expire_on_commit=False)

    @contextmanager
    def read(self) -> Iterator[Session]:
        with self._read() as session:
            yield session

    @contextmanager
    def write(self) -> Iterator[Session]:
        """A session in BEGIN IMMEDIATE that commits on success and rolls back on any error."""
        with self._write() as session, session.begin():
            yield session

    def dispose(self) -> None:
        self.engine.dispose()
