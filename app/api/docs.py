"""/docs (Swagger UI) and /redoc from files served here (the fastapi-offline package's copies of swagger-ui-dist
5 and ReDoc 2), never from a CDN: the page shares its origin with the dashboard's session cookie."""

from __future__ import annotations

from pathlib import Path

import fastapi_offline
from fastapi import APIRouter, FastAPI, Request
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles

ASSETS_ROUTE = "/static/docs"
ASSETS_DIR = Path(fastapi_offline.__file__).parent / "static"

router = APIRouter(include_in_schema=False)


def _with_nonce(page: HTMLResponse, nonce: str) -> HTMLResponse:
    """FastAPI's page with the response's CSP nonce on its inline script."""
    html = page.body.decode().replace("<script>", f'<script nonce="{nonce}">')
    return HTMLResponse(html)


@router.get("/docs")
def swagger_ui(request: Request) -> HTMLResponse:
    page = get_swagger_ui_html(
        openapi_url=request.app.openapi_url,
        title=f"{request.app.title} - Swagger UI",
        swagger_js_url=f"{ASSETS_ROUTE}/swagger-ui-bundle.js",
        swagger_css_url=f"{ASSETS_ROUTE}/swagger-ui.css",
        swagger_favicon_url=f"{ASSETS_ROUTE}/favicon.png",
    )
    return _with_nonce(page, request.state.csp_nonce)


@router.get("/redoc")
def redoc(request: Request) -> HTMLResponse:
    page = get_redoc_html(
        openapi_url=request.app.openapi_url,
        title=f"{request.app.title} - ReDoc",
        redoc_js_url=f"{ASSETS_ROUTE}/redoc.standalone.js",
        redoc_favicon_url=f"{ASSETS_ROUTE}/favicon.png",
        with_google_fonts=False,
    )
    return _with_nonce(page, request.state.csp_nonce)


def install(app: FastAPI) -> None:
    """The two pages and their assets (create the app with docs_url=None, redoc_url=None)."""
    app.mount(ASSETS_ROUTE, StaticFiles(directory=ASSETS_DIR), name="docs-assets")
    app.include_router(router)
