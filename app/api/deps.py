"""Request dependencies: settings, sessions, the caller (X-API-Key header, or the dashboard's session cookie on
reads), roles, a page, ids in paths and queries, and the clinic's own subject named in the path.

A missing, replaced or unwritable database is a 503 that says so before any session opens. Failed API keys (the
header, the dashboard's login form) are counted per client address and key prefix, logged, and limited: beyond
auth_max_failures in auth_failure_window_seconds an attempt is a 429 with Retry-After, unchecked."""

from __future__ import annotations

import logging
import threading
from collections.abc import Iterator
from typing import Annotated

from fastapi import Depends, HTTPException, Path, Query, Request, status
from fastapi.concurrency import run_in_threadpool
from fastapi.security import APIKeyCookie, APIKeyHeader
from sqlalchemy.orm import Session

from app.core.config import Settings
from app.core.db import Database, DatabaseFileError
from app.core.lookups import LookupCache
from app.core.pagination import PAGE_LIMIT_MAX, PAGE_OFFSET_MAX, PageRequest
from app.core.security import REQUEST, FailedAuthLimiter, RequestContext, hash_api_key, request_context, shown_prefix
from app.models.schemas import ID_MAX
from app.models.tables import Clinic, Subject
from app.services import sessions
from app.services.accounts import Caller, caller_for_key
from app.services.subjects import own_subject

API_KEY_HEADER = "X-API-Key"
SESSION_COOKIE = sessions.SESSION_COOKIE
SAFE_METHODS = ("GET", "HEAD", "OPTIONS")
DB_FILE_RETRY_S = 30
log = logging.getLogger("balance.auth")
_limiter_lock = threading.Lock()

header_scheme = APIKeyHeader(name=API_KEY_HEADER, auto_error=False)
cookie_scheme = APIKeyCookie(name=SESSION_COOKIE, auto_error=False, description="the dashboard's login (reads only)")

IdPath = Annotated[int, Path(ge=1, le=ID_MAX, description=f"an id, in [1, {ID_MAX}]")]
IdQuery = Annotated[int, Query(ge=1, le=ID_MAX, description=f"an id, in [1, {ID_MAX}]")]


def get_db(request: Request) -> Database:
    return request.app.state.db


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


def _limiter(request: Request) -> FailedAuthLimiter:
    """The app's limiter of failed authentications (one per app, made on first use)."""
    state = request.app.state
    with _limiter_lock:
        if getattr(state, "auth_limiter", None) is None:
            settings = state.settings
            state.auth_limiter = FailedAuthLimiter(settings.auth_max_failures, settings.auth_failure_window_seconds)
    return state.auth_limiter


def get_lookups(request: Request) -> LookupCache:
    return request.app.state.lookups


async def lookups_for_request(request: Request) -> LookupCache:
    """The app's lookup cache (LookupsDep); on the way, the request's context (client address, limiter,
    settings) is set for the key check and the login that follow (async: set in the request's own context)."""
    lookups = get_lookups(request)
    client = request.client.host if request.client is not None else "unknown"
    REQUEST.set(RequestContext(client, _limiter(request), request.app.state.settings, lookups))
    return lookups


DbDep = Annotated[Database, Depends(get_db)]
SettingsDep = Annotated[Settings, Depends(get_settings)]
LookupsDep = Annotated[LookupCache, Depends(lookups_for_request)]


def database_unavailable(problem: str) -> HTTPException:
    return HTTPException(status.HTTP_503_SERVICE_UNAVAILABLE, problem, headers={"Retry-After": str(DB_FILE_RETRY_S)})


def refuse_unusable_database(db: Database, writing: bool) -> None:
    """503 naming the problem when the database file is missing, replaced or (for a write) read-only."""
    problem = db.problem(writing)
    if problem is not None:
        raise database_unavailable(problem)


# scope="function": a write commits (or rolls back) when the endpoint returns, before the response is sent.
def read_session(db: DbDep) -> Iterator[Session]:
    refuse_unusable_database(db, writing=False)
    with db.read() as session:
        yield session


def write_session(db: DbDep) -> Iterator[Session]:
    """BEGIN IMMEDIATE; commits when the endpoint returns, rolls back when it raises."""
    refuse_unusable_database(db, writing=True)
    with db.write() as session:
        yield session


ReadSessionDep = Annotated[Session, Depends(read_session, scope="function")]
WriteSessionDep = Annotated[Session, Depends(write_session, scope="function")]


async def caller_of_key(db: Database, lookups: LookupCache, key: str) -> Caller | None:
    """The caller of an unrevoked key, remembered for lookup_cache_seconds. Within a request, a key not
    remembered is first checked against the limit of failed attempts (429), and a failure is counted."""
    cache_key = ("api-key", hash_api_key(key))
    caller = lookups.get(cache_key)
    if caller is not None:
        return caller
    context = request_context()
    prefix = shown_prefix(key)
    if context is not None:
        refuse_when_limited(context, prefix)
    try:
        caller = await run_in_threadpool(_caller_for_key, db, key)
    except DatabaseFileError as e:
        raise database_unavailable(e.problem) from None
    if caller is not None:
        lookups.put(cache_key, caller)
    elif context is not None:
        count_failure(context, prefix)
    return caller


def refuse_when_limited(context: RequestContext, prefix: str) -> None:
    wait = context.limiter.retry_after(context.client, prefix)
    if wait is not None:
        raise HTTPException(
            status.HTTP_429_TOO_MANY_REQUESTS,
            f"too many failed API keys from this address or with this key prefix: retry in {wait} s",
            headers={"Retry-After": str(wait)},
        )


def count_failure(context: RequestContext, prefix: str) -> None:
    count = context.limiter.failed(context.client, prefix)
    limit = context.limiter.max_failures
    log.warning(
        "failed API key from %s (prefix %r): %d of %d allowed in %g s%s",
        context.client,
        prefix,
        count,
        limit,
        context.limiter.window_s,
        "; further attempts refused (429)" if count >= limit else "",
    )


def _caller_for_key(db: Database, key: str) -> Caller | None:
    with db.read() as session:
        return caller_for_key(session, key)


async def caller_of_session(request: Request, db: Database, lookups: LookupCache, token: str) -> Caller | None:
    """The caller of a live dashboard session (remembered for lookup_cache_seconds; logout forgets it at once);
    the session's row is kept in request.state.dashboard_session for the CSRF check and the form token."""
    try:
        found = await sessions.lookup(db, lookups, token)
    except DatabaseFileError as e:
        raise database_unavailable(e.problem) from None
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
