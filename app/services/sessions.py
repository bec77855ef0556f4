"""Dashboard login sessions, kept server-side: the cookie holds an opaque random token, the database its SHA-256,
the user, the key the login used, a form (CSRF) token and the expiry. Logout deletes the row; revoking the key
deletes its sessions (app.services.accounts); a login ends the user's older sessions (end_older_sessions)."""

from __future__ import annotations

import hashlib
import secrets
from dataclasses import dataclass
from datetime import datetime, timedelta

from fastapi.concurrency import run_in_threadpool
from sqlalchemy import delete, select

from app.core.db import Database
from app.core.lookups import LookupCache
from app.core.security import request_context
from app.models.service import DashboardSession
from app.models.tables import ApiKey, Clinic, User, utcnow
from app.services.accounts import Caller

SESSION_COOKIE = "balance_session"


def _digest(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


@dataclass(frozen=True)
class FoundSession:
    id: int
    csrf_token: str
    expires_at: datetime
    caller: Caller


def _ends_older_sessions(end_older: bool | None) -> bool:
    """As asked, else as the served request's settings say (end_older_sessions), else yes."""
    if end_older is not None:
        return end_older
    context = request_context()
    return context is None or bool(context.settings.end_older_sessions)


def open_session(db: Database, caller: Caller, seconds: int, end_older: bool | None = None) -> tuple[str, FoundSession]:
    """A new session for the caller (and expired ones swept away; the user's older ones too, unless
    `end_older` is false or end_older_sessions is): (the cookie's token, the session)."""
    token = secrets.token_urlsafe(32)
    now = utcnow()
    ended: list[str] = []
    with db.write() as session:
        session.execute(delete(DashboardSession).where(DashboardSession.expires_at <= now))
        if _ends_older_sessions(end_older):
            older = DashboardSession.user_id == caller.user_id
            ended = list(session.scalars(select(DashboardSession.token_sha256).where(older)))
            session.execute(delete(DashboardSession).where(older))
        row = DashboardSession(
            token_sha256=_digest(token),
            csrf_token=secrets.token_urlsafe(32),
            user_id=caller.user_id,
            api_key_id=caller.api_key_id,
            expires_at=now + timedelta(seconds=seconds),
        )
        session.add(row)
        session.flush()
        found = FoundSession(row.id, row.csrf_token, row.expires_at, caller)
    context = request_context()
    if context is not None:  # this process forgets them at once; others within lookup_cache_seconds
        for digest in ended:
            context.lookups.discard(("session", digest))
    return token, found


def _find(db: Database, token: str) -> FoundSession | None:
    with db.read() as session:
        row = session.execute(
            select(DashboardSession, User, ApiKey, Clinic)
            .join(User, DashboardSession.user_id == User.id)
            .join(ApiKey, DashboardSession.api_key_id == ApiKey.id)
            .join(Clinic, User.clinic_id == Clinic.id)
            .where(
                DashboardSession.token_sha256 == _digest(token),
                DashboardSession.expires_at > utcnow(),
                ApiKey.revoked_at.is_(None),
            )
        ).first()
    if row is None:
        return None
    found, user, api_key, clinic = row
    return FoundSession(
        found.id, found.csrf_token, found.expires_at, Caller(clinic, user.id, user.email, user.role, api_key.id)
    )


async def lookup(db: Database, lookups: LookupCache, token: str) -> FoundSession | None:
    """The live session of a cookie's token, remembered for lookup_cache_seconds (logout forgets it here)."""
    cache_key = ("session", _digest(token))
    found = lookups.get(cache_key)
    if found is None:
        found = await run_in_threadpool(_find, db, token)
        if found is not None:
            lookups.put(cache_key, found)
    if found is not None and found.expires_at <= utcnow():
        lookups.discard(cache_key)
        return None
    return found


def close_session(db: Database, lookups: LookupCache, token: str) -> None:
    """Logout: the row goes, and with it the cookie's worth, at once in this process."""
    lookups.discard(("session", _digest(token)))
    with db.write() as session:
        session.execute(delete(DashboardSession).where(DashboardSession.token_sha256 == _digest(token)))
