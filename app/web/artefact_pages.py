"""Pages of the shipped artefacts (trained/: regions, training curves, condition and report pages), drawn
from their data files on request by engine.pages, inside the dashboard's layout and its one plotly.js."""

from __future__ import annotations

import json
from pathlib import Path

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse, Response

from app.api.deps import LoggedInClinicDep
from app.web.pages import render, to_login
from engine.pages.draw import page_body, page_data_files

router = APIRouter(include_in_schema=False)


def _trained_dir(request: Request) -> Path:
    return Path(request.app.state.settings.trained_dir).resolve()


@router.get("/trained", response_class=HTMLResponse)
def artefacts(request: Request, clinic: LoggedInClinicDep) -> Response:
    if clinic is None:
        return to_login()
    root = _trained_dir(request)
    paths = [p.relative_to(root).as_posix() for p in page_data_files(root)] if root.is_dir() else []
    return render(request, "artefacts.html", paths=paths)


@router.get("/trained/{path:path}", response_class=HTMLResponse)
def artefact(path: str, request: Request, clinic: LoggedInClinicDep) -> Response:
    """A sync route: drawing takes a second or two, in the thread pool, away from the event loop."""
    if clinic is None:
        return to_login()
    root = _trained_dir(request)
    target = (root / path).resolve()
    if not target.is_relative_to(root):
        return render(request, "not_found.html", 404, title="Not found", message=f"no artefact {path!r}")
    try:
        title, body = page_body(target)
    except (ValueError, KeyError, json.JSONDecodeError, OSError) as e:
        message = f"no page for {path!r}: {e}" if isinstance(e, ValueError) else f"{path!r} is unreadable"
        return render(request, "not_found.html", 404, title="Not found", message=message)
    return render(request, "artefact.html", title=title, body=body, source=target.relative_to(root).as_posix())
