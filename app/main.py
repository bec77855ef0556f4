"""The FastAPI application: /api/v1 (JSON, X-API-Key) and the dashboard at /."""

from __future__ import annotations

from contextlib import asynccontextmanager

from fastapi import APIRouter, FastAPI
from fastapi.exceptions import RequestValidationError

from app.api.errors import BodySizeLimit, input_error_handler, not_found_handler, validation_exception_handler
from app.api.routes import controllers, exports, jobs, margins, recordings, regions, subjects
from app.core.config import Settings, get_settings
from app.core.errors import InputError, NotFoundError
from app.core.lookups import LookupCache
from app.db import Database
from app.web import pages, recording_pages, subject_pages, visit_pages

API_PREFIX = "/api/v1"


def api_router() -> APIRouter:
    router = APIRouter(prefix=API_PREFIX)
    for module in (subjects, controllers, jobs, margins, regions, recordings, exports):
        router.include_router(module.router)

    @router.get("/health", tags=["health"])
    def health() -> dict:
        return {"status": "ok"}

    return router


def create_app(settings: Settings | None = None) -> FastAPI:
    """The app over an already-migrated database (`balance db upgrade` or `balance serve` migrate it)."""
    settings = settings or get_settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        yield
        app.state.db.dispose()

    app = FastAPI(
        title="Balance regions service",
        version="0.1.0",
        description="Balance regions (PBR, BR) of subjects under learned controllers, margins of COM states, jobs.",
        lifespan=lifespan,
    )
    app.state.settings = settings
    app.state.db = Database(settings.resolved_database_url())
    app.state.lookups = LookupCache(settings.lookup_cache_seconds)
    app.add_exception_handler(RequestValidationError, validation_exception_handler)
    app.add_exception_handler(InputError, input_error_handler)
    app.add_exception_handler(NotFoundError, not_found_handler)
    app.include_router(api_router())
    for web in (subject_pages, pages, visit_pages, recording_pages):  # /subjects/new before /subjects/{id}
        app.include_router(web.router)
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes)
    return app


def app_from_environment() -> FastAPI:
    """uvicorn factory: `uvicorn --factory app.main:app_from_environment`."""
    return create_app()
