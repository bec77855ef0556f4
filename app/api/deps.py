"""Request dependencies: settings, sessions, the caller (X-API-Key header, or the dashboard's session cookie on
reads), roles, a page, ids in paths and queries, and the clinic's own subject named in the path."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Annotated

from fastapi import Depends, HTTPException, Path, Query, Request, status
from fastapi.concurrency import run_in_threadpool
from fastapi.security import APIKeyCookie, APIKeyHeader
from sqlalchemy.orm import Session

from app.core.config import Settings
from app.core.db import Database
from app.core.lookups import LookupCache
from app.core.pagination import PAGE_LIMIT_MAX, PAGE_OFFSET_MAX, PageRequest
from app.core.security import hash_api_key
from app.models.schemas import ID_MAX
from app.models.tables import Clinic, Subject
from app.services import sessions
from app.services.accounts import Caller, caller_for_key
from app.services.subjects import own_subject

API_KEY_HEADER = "X-API-Key"
SESSION_COOKIE = sessions.SESSION_COOKIE
SAFE_METHODS = ("GET", "HEAD", "OPTIONS")

header_scheme = APIKeyHeader(name=API_KEY_HEADER, auto_error=False)
cookie_scheme = APIKeyCookie(name=SESSION_COOKIE, auto_error=False, description="the dashboard's login (reads only)")

IdPath = Annotated[int, Path(ge=1, le=ID_MAX, description=f"an id, in [1, {ID_MAX}]")]
IdQuery = Annotated[int, Query(ge=1, le=ID_MAX, description=f"an id, in [1, {ID_MAX}]")]


def get_db(request: Request) -> Database:
    return request.app.state.db


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


def get_lookups(request: Request) -> LookupCache:
    return request.app.state.lookups


DbDep = Annotated[Database, Depends(get_db)]
SettingsDep = Annotated[Settings, Depends(get_settings)]
LookupsDep = Annotated[LookupCache, Depends(get_lookups)]


# scope="function": a write commits (or rolls back) when the endpoint returns, before the response is sent.
def read_session(db: DbDep) -> Iterator[Session]:
    with db.read() as session:
        yield session


def write_session(db: DbDep) -> Iterator[Session]:
    """BEGIN IMMEDIATE; commits when the endpoint returns, rolls back when it raises."""
    with db.write() as session:
        yield session


ReadSessionDep = Annotated[Session, Depends(read_session, scope="function")]
WriteSessionDep = Annotated[Session, Depends(write_session, scope="function")]


async def caller_of_key(db: Database, lookups: LookupCache, key: str) -> Caller | None:
    """The caller of an unrevoked key, remembered for lookup_cache_seconds."""
    cache_key = ("api-key", hash_api_key(key))
    caller = lookups.get(cache_key)
    if caller is None:
        caller = await run_in_threadpool(_caller_for_key, db, key)
        if caller is not None:
            lookups.put(cache_key, caller)
    return caller


def _caller_for_key(db: Database, key: str) -> Caller | None:
    with db.read() as session:
        return caller_for_key(session, key)


async def caller_of_session(request: Request, db: Database, lookups: LookupCache, token: str) -> Caller | None:
    """The caller of a live dashboard session (remembered for lookup_cache_seconds; logout forgets it at once);
    the session's row is kept in request.state.dashboard_session for the CSRF check and the form token."""
    found = await sessions.lookup(db, lookups, token)
    if found is None:
        return None
    request.state.dashboard_session = found
    return found.caller


async def current_caller(
    request: Request,
    db: DbDep,
    lookups: LookupsDep,
    header_key: Annotated[str | None, Depends(header_scheme)],
    session_token: Annotated[str | None, Depends(cookie_scheme)],
) -> Caller:
    """X-API-Key, or the dashboard's session cookie for reads (GET): a write with the cookie alone could come
    from another site's form, so it needs the header."""
    if header_key:
        caller = await caller_of_key(db, lookups, header_key)
        if caller is None:
            raise HTTPException(status.HTTP_401_UNAUTHORIZED, "unknown or revoked API key")
        return caller
    if session_token and request.method in SAFE_METHODS:
        caller = await caller_of_session(request, db, lookups, session_token)
        if caller is not None:
            return caller
        raise HTTPException(status.HTTP_401_UNAUTHORIZED, "dashboard session expired or logged out")
    raise HTTPException(status.HTTP_401_UNAUTHORIZED, f"missing API key: send the {API_KEY_HEADER} header")


CallerDep = Annotated[Caller, Depends(current_caller)]


def current_clinic(caller: CallerDep) -> Clinic:
    return caller.clinic


def admin_caller(caller: CallerDep) -> Caller:
    if not caller.is_admin:
        raise HTTPException(status.HTTP_403_FORBIDDEN, "this needs an admin's key (your role: clinician)")
    return caller


async def logged_in_clinic(
    request: Request, db: DbDep, lookups: LookupsDep, session_token: Annotated[str | None, Depends(cookie_scheme)]
) -> Clinic | None:
    """The dashboard's caller, from the session cookie; None sends the page to the login form."""
    if not session_token:
        return None
    caller = await caller_of_session(request, db, lookups, session_token)
    return caller.clinic if caller is not None else None


ClinicDep = Annotated[Clinic, Depends(current_clinic)]
AdminDep = Annotated[Caller, Depends(admin_caller)]
LoggedInClinicDep = Annotated[Clinic | None, Depends(logged_in_clinic)]

ID_PARAMETERS = ("subject_id", "job_id", "region_id", "recording_id", "key_id", "a", "b")
QUERY_RANGES = {
    "limit": f"[1, {PAGE_LIMIT_MAX}]",
    "offset": f"[0, {PAGE_OFFSET_MAX}]",
    **{name: f"[1, {ID_MAX}]" for name in ID_PARAMETERS},
}
"""The allowed ranges of path and query parameters, named in their 422s."""


def page_request(
    limit: Annotated[int, Query(ge=1, le=PAGE_LIMIT_MAX, description=f"page size, in [1, {PAGE_LIMIT_MAX}]")] = 50,
    offset: Annotated[int, Query(ge=0, le=PAGE_OFFSET_MAX, description="items to skip")] = 0,
) -> PageRequest:
    return PageRequest(limit, offset)


PageDep = Annotated[PageRequest, Depends(page_request)]


def subject_read(subject_id: IdPath, clinic: ClinicDep, session: ReadSessionDep) -> Subject:
    return own_subject(session, clinic.id, subject_id)


def subject_write(subject_id: IdPath, clinic: ClinicDep, session: WriteSessionDep) -> Subject:
    return own_subject(session, clinic.id, subject_id)


SubjectDep = Annotated[Subject, Depends(subject_read)]
"""The clinic's subject `subject_id` in the request's read session; 404 for any other."""
SubjectForUpdateDep = Annotated[Subject, Depends(subject_write)]
"""The same in the request's write session."""
