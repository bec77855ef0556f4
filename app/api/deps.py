"""Request dependencies: the database and the calling clinic (from the X-API-Key header or the login cookie)."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, HTTPException, Query, Request, status
from fastapi.concurrency import run_in_threadpool
from fastapi.security import APIKeyCookie, APIKeyHeader

from app.accounts import clinic_for_key
from app.core.config import Settings
from app.core.lookups import LookupCache
from app.db import Database
from app.models import Clinic
from app.security import hash_api_key

API_KEY_HEADER = "X-API-Key"
API_KEY_COOKIE = "balance_api_key"

header_scheme = APIKeyHeader(name=API_KEY_HEADER, auto_error=False)
cookie_scheme = APIKeyCookie(name=API_KEY_COOKIE, auto_error=False)


def get_db(request: Request) -> Database:
    return request.app.state.db


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


def get_lookups(request: Request) -> LookupCache:
    return request.app.state.lookups


async def current_clinic(
    db: Annotated[Database, Depends(get_db)],
    lookups: Annotated[LookupCache, Depends(get_lookups)],
    header_key: Annotated[str | None, Depends(header_scheme)],
    cookie_key: Annotated[str | None, Depends(cookie_scheme)],
) -> Clinic:
    key = header_key or cookie_key
    if not key:
        raise HTTPException(status.HTTP_401_UNAUTHORIZED, f"missing API key: send the {API_KEY_HEADER} header")
    cache_key = ("api-key", hash_api_key(key))
    clinic = lookups.get(cache_key)
    if clinic is None:
        clinic = await run_in_threadpool(_clinic_for_key, db, key)
        if clinic is None:
            raise HTTPException(status.HTTP_401_UNAUTHORIZED, "unknown or revoked API key")
        lookups.put(cache_key, clinic)
    return clinic


def _clinic_for_key(db: Database, key: str) -> Clinic | None:
    with db.read() as session:
        return clinic_for_key(session, key)


PAGE_LIMIT_MAX = 500
PAGE_OFFSET_MAX = 10**9
QUERY_RANGES = {"limit": f"[1, {PAGE_LIMIT_MAX}]", "offset": f"[0, {PAGE_OFFSET_MAX}]"}


class Pagination:
    def __init__(
        self,
        limit: Annotated[int, Query(ge=1, le=PAGE_LIMIT_MAX, description=f"page size, in [1, {PAGE_LIMIT_MAX}]")] = 50,
        offset: Annotated[int, Query(ge=0, le=PAGE_OFFSET_MAX, description="items to skip")] = 0,
    ):
        self.limit, self.offset = limit, offset


DbDep = Annotated[Database, Depends(get_db)]
SettingsDep = Annotated[Settings, Depends(get_settings)]
LookupsDep = Annotated[LookupCache, Depends(get_lookups)]
ClinicDep = Annotated[Clinic, Depends(current_clinic)]
PageDep = Annotated[Pagination, Depends()]


def not_found(what: str, item_id: object) -> HTTPException:
    return HTTPException(status.HTTP_404_NOT_FOUND, f"{what} {item_id} not found")
