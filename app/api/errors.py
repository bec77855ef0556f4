"""422 bodies that name the field and its allowed range, 404 for rows a clinic cannot see, 429 for a full
quota, 503 while the database is locked; the request-size limit. What is echoed of the input is made valid
Unicode first (a lone surrogate in a JSON string must not crash the answer)."""

from __future__ import annotations

import json
import logging
import math
from typing import Any, get_args

from fastapi import Request
from fastapi.encoders import jsonable_encoder
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from pydantic import BaseModel
from sqlalchemy.exc import OperationalError
from sqlalchemy.exc import TimeoutError as PoolTimeout
from starlette.exceptions import HTTPException as StarletteHTTPException

from app.api.deps import QUERY_RANGES
from app.core.errors import InputError, NotFoundError, QuotaError
from app.jobs import schemas as job_schemas
from app.models import schemas
from engine.sim.profiles import MuscleProfile


def _is_model(value: object) -> bool:
    return isinstance(value, type) and issubclass(value, BaseModel)


def _ranges_of(models: list[type[BaseModel]]) -> dict[str, str]:
    """field name -> "[lo, hi]" for every range-constrained field of these models, and "kind.name" for the
    fields of a job kind (where kinds differ: an evaluate job's trials start at 1, a region job's at 10)."""
    ranges: dict[str, str] = {}
    for model in models:
        kind = model.model_fields.get("kind")
        tags = get_args(kind.annotation) if kind is not None else ()
        for name, field in model.model_fields.items():
            lo, hi = schemas.field_bounds(field)
            if lo is not None or hi is not None:
                allowed = f"[{lo if lo is not None else '-inf'}, {hi if hi is not None else 'inf'}]"
                for key in (name, *(f"{tag}.{name}" for tag in tags)):
                    ranges.setdefault(key, allowed)
    return ranges


FIELD_RANGES = (
    _ranges_of(
        [m for module in (schemas, job_schemas) for m in vars(module).values() if _is_model(m)] + [MuscleProfile]
    )
    | QUERY_RANGES
)


log = logging.getLogger("balance.api")
DB_BUSY_RETRY_S = 5


def valid_text(value: Any) -> Any:
    """value with every string (and dict key) made encodable: lone surrogates become U+FFFD."""
    if isinstance(value, str):
        try:
            value.encode("utf-8")
        except UnicodeEncodeError:
            return value.encode("utf-8", "surrogatepass").decode("utf-8", "replace")
        return value
    if isinstance(value, dict):
        return {valid_text(k): valid_text(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [valid_text(v) for v in value]
    return value


def _ctx_range(error: dict) -> str | None:
    """ "[lo, hi]" from a pydantic error's context (ge, gt, le, lt), for fields FIELD_RANGES does not list."""
    ctx = error.get("ctx") or {}
    lo = ctx.get("ge", ctx.get("gt"))
    hi = ctx.get("le", ctx.get("lt"))
    if lo is None and hi is None:
        return None
    return f"[{lo if lo is not None else '-inf'}, {hi if hi is not None else 'inf'}]"


def field_path(loc: tuple | list) -> str:
    parts = [str(p) for p in loc if p not in ("body", "query", "path", "header")]
    out = ""
    for p in parts:
        out += f"[{p}]" if p.isdigit() else (f".{p}" if out else p)
    return out or "body"


def describe(error: dict) -> dict:
    loc = list(error.get("loc", ()))
    names = [p for p in loc if isinstance(p, str) and p not in ("body", "query", "path", "header")]
    field = field_path(loc)
    allowed = (FIELD_RANGES.get(".".join(names[-2:])) or FIELD_RANGES.get(names[-1])) if names else None
    if allowed is None:
        allowed = _ctx_range(error)
    if allowed is None and error.get("type") == "finite_number":
        allowed = "finite numbers"
    message = f"{field}: {error.get('msg', 'invalid')}"
    if allowed:
        message += f" (allowed: {allowed})"
    out: dict[str, Any] = {"loc": loc, "field": field, "msg": message, "type": error.get("type")}
    if allowed:
        out["allowed"] = allowed
    value = error.get("input")
    if isinstance(value, float) and not math.isfinite(value):
        out["input"] = str(value)
    elif isinstance(value, int | float | bool) or (isinstance(value, str) and len(value) <= 200):
        out["input"] = value
    return out


async def validation_exception_handler(request: Request, exc: RequestValidationError) -> JSONResponse:
    detail = [describe(valid_text(e)) for e in exc.errors()]
    return JSONResponse(status_code=422, content=valid_text(jsonable_encoder({"detail": detail})))


def _input_detail(exc: InputError) -> dict:
    loc = ["body", *exc.field.split(".")]
    detail = {"loc": loc, "field": exc.field, "msg": str(exc), "type": "value_error"}
    if exc.allowed:
        detail["allowed"] = exc.allowed
    return valid_text(detail)


async def input_error_handler(request: Request, exc: InputError) -> JSONResponse:
    return JSONResponse(status_code=422, content={"detail": [_input_detail(exc)]})


async def quota_error_handler(request: Request, exc: QuotaError) -> JSONResponse:
    return JSONResponse(status_code=429, content={"detail": [_input_detail(exc)]}, headers={"Retry-After": "60"})


async def database_busy_handler(request: Request, exc: Exception) -> JSONResponse:
    """A database locked longer than its busy timeout, or unreachable: 503 with Retry-After, not a 500 (the
    error itself, with its SQL, goes to the log only)."""
    if isinstance(exc, OperationalError | PoolTimeout):
        log.warning("%s %s: database unavailable: %s", request.method, request.url.path, exc)
        return JSONResponse(
            status_code=503,
            content={"detail": "the database is busy or unavailable: retry shortly"},
            headers={"Retry-After": str(DB_BUSY_RETRY_S)},
        )
    raise exc


async def overflow_handler(request: Request, exc: OverflowError) -> JSONResponse:
    """A number the database cannot hold that no field's range caught: still a 422, never a 500."""
    log.warning("%s %s: %s", request.method, request.url.path, exc)
    detail = {"loc": ["body"], "field": "body", "msg": "a number is out of range", "type": "overflow"}
    return JSONResponse(
        status_code=422, content={"detail": [{**detail, "allowed": f"[-{schemas.ID_MAX}, {schemas.ID_MAX}]"}]}
    )


async def unreadable_body_handler(request: Request, exc: StarletteHTTPException) -> Response:
    """A body that cannot be parsed at all (JSON nested too deeply, a broken multipart form) is bad input like
    any other: a 422 naming the body, not the framework's 400. Other HTTP errors pass unchanged."""
    if exc.status_code == 400:
        detail = {"loc": ["body"], "field": "body", "msg": f"body: {exc.detail}", "type": "unreadable_body"}
        return JSONResponse(status_code=422, content={"detail": [valid_text(detail)]})
    return await http_exception_handler(request, exc)


async def not_found_handler(request: Request, exc: NotFoundError) -> JSONResponse:
    return JSONResponse(status_code=404, content={"detail": str(exc)})


class BodySizeLimit:
    """ASGI middleware: bodies over max_bytes get 422 before any endpoint runs."""

    def __init__(self, app, max_bytes: int):
        self.app, self.max_bytes = app, max_bytes

    def _response(self, size: int | str) -> tuple[dict, dict]:
        body = json.dumps(
            {
                "detail": [
                    {
                        "loc": ["body"],
                        "field": "body",
                        "msg": f"request body of {size} bytes exceeds max_body_bytes={self.max_bytes}",
                        "type": "body_too_large",
                        "allowed": f"[0, {self.max_bytes}] bytes",
                    }
                ]
            }
        ).encode()
        start = {
            "type": "http.response.start",
            "status": 422,
            "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())],
        }
        return start, {"type": "http.response.body", "body": body}

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        length = dict(scope.get("headers") or []).get(b"content-length")
        if length is not None and length.isdigit() and int(length) > self.max_bytes:
            start, body = self._response(int(length))
            await send(start)
            await send(body)
            return None
        received = 0
        started = False

        async def counting_receive():
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > self.max_bytes:
                    raise _TooLarge()
            return message

        async def tracking_send(message):
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, counting_receive, tracking_send)
        except _TooLarge:
            if not started:
                start, body = self._response(f"more than {self.max_bytes}")
                await send(start)
                await send(body)


class _TooLarge(Exception):  # noqa: N818
    pass
