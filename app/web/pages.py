"""Dashboard pages at /: log in, subjects, a subject's regions with margin queries and live jobs, comparisons.

Jinja2 templates in app/web/templates (escaped by default); the data comes from the functions the API uses.
Plain HTML forms, and a few lines of vanilla JS that poll /api/v1/jobs with the login cookie.
"""

from __future__ import annotations

import json
from itertools import islice
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, Form, Request, UploadFile
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from fastapi.templating import Jinja2Templates
from pydantic import ValidationError
from sqlalchemy.orm import Session

from app.api.deps import (
    SESSION_COOKIE,
    DbDep,
    IdPath,
    IdQuery,
    LoggedInClinicDep,
    LookupsDep,
    SettingsDep,
    caller_of_key,
)
from app.core.config import DEFAULT_CONTROLLER, SUBJECT_CONTROLLER
from app.core.db import Database
from app.core.errors import InputError, NotFoundError
from app.core.pagination import PAGE_LIMIT_MAX, PageRequest
from app.jobs import queue
from app.jobs.listing import clinic_jobs
from app.jobs.schemas import AdaptiveParams, RegionJobCreate, RegionSettings
from app.jobs.submission import job_params
from app.models.schemas import ID_MAX, SubjectPublic, field_bounds
from app.models.tables import ACTIVE_JOB_STATUSES, Clinic
from app.services import profile_text, sessions
from app.services import regions as views
from app.services.controllers import all_controllers, subject_default
from app.services.recordings import margins_input, store
from app.services.subjects import own_subject, subjects_page
from app.web import figures
from engine.pages.document import PLOTLY_ASSET, figure_div, plotly_js

PLOTLY_JS_ROUTE = f"/static/{PLOTLY_ASSET}"
SHOWN_STATES = 200  # rows of a margins answer shown in its table (the plot shows them all)
RECENT_JOBS = 10
OMEGA_WITHOUT_REGIONS = 3.0  # draws the LIP limits of a subject that has no region (and no reference) yet
_TRIALS = RegionSettings.model_fields["trials"]
TRIALS_INPUT = {"default": _TRIALS.default, **dict(zip(("min", "max"), field_bounds(_TRIALS), strict=True))}
"""The region form's trials input: the API's default and range."""
ADAPTIVE_RANGES = {name: field_bounds(f) for name, f in AdaptiveParams.model_fields.items()}
ADAPTIVE_DEFAULTS = {name: str(f.default) for name, f in AdaptiveParams.model_fields.items()}
"""The region form's adaptive search: the API's defaults."""
REGION_RANGES = {"trials": (TRIALS_INPUT["min"], TRIALS_INPUT["max"]), **ADAPTIVE_RANGES}
RECENT_RECORDINGS = 20

router = APIRouter(include_in_schema=False)
templates = Jinja2Templates(directory=Path(__file__).parent / "templates")
templates.env.globals["plotly_js_route"] = PLOTLY_JS_ROUTE
templates.env.filters["number"] = lambda value, digits=4: "" if value is None else f"{value:.{digits}f}"
templates.env.filters["pretty_json"] = lambda data: json.dumps(data, indent=1, default=str)


def render(request: Request, template: str, status_code: int = 200, **context: Any) -> HTMLResponse:
    return templates.TemplateResponse(request, template, context, status_code=status_code)


def not_found_page(request: Request, error: NotFoundError) -> HTMLResponse:
    return render(request, "not_found.html", 404, message=str(error))


def to_login() -> RedirectResponse:
    return RedirectResponse("/", status_code=303)


@router.get(PLOTLY_JS_ROUTE)
def plotly_script() -> Response:
    return Response(plotly_js(), media_type="text/javascript", headers={"Cache-Control": "public, max-age=31536000"})


@router.get("/", response_class=HTMLResponse)
def home(request: Request, db: DbDep, clinic: LoggedInClinicDep) -> HTMLResponse:
    if clinic is None:
        return render(request, "login.html")
    with db.read() as session:
        subjects = subjects_page(session, clinic.id, PageRequest(limit=PAGE_LIMIT_MAX))
        jobs = session.scalars(clinic_jobs(clinic.id).limit(RECENT_JOBS)).all()
    return render(request, "subjects.html", clinic=clinic, subjects=subjects, jobs=jobs)


@router.post("/login")
async def login(
    request: Request,
    db: DbDep,
    lookups: LookupsDep,
    settings: SettingsDep,
    api_key: Annotated[str, Form(max_length=200)],
) -> Response:
    """The key opens a server-side session (the cookie holds an opaque token, never the key); the form's
    CSRF token was checked before this runs (app/web/csrf.py)."""
    caller = await caller_of_key(db, lookups, api_key)
    if caller is None:
        return render(request, "login.html", 401, error="unknown or revoked API key")
    token, _ = await run_in_threadpool(sessions.open_session, db, caller, settings.session_seconds)
    response = to_login()
    secure = request.url.scheme == "https"
    response.set_cookie(
        SESSION_COOKIE, token, httponly=True, samesite="strict", secure=secure, max_age=settings.session_seconds
    )
    return response


@router.post("/logout")
async def logout(request: Request, db: DbDep, lookups: LookupsDep) -> Response:
    """The session row is deleted: the cookie is worth nothing from now on, wherever a copy of it is."""
    token = request.cookies.get(SESSION_COOKIE)
    if token:
        await run_in_threadpool(sessions.close_session, db, lookups, token)
    response = to_login()
    response.delete_cookie(SESSION_COOKIE)
    return response


def subject_page(
    request: Request,
    db: Database,
    clinic: Clinic,
    subject_id: int,
    margins: dict | None = None,
    error: str = "",
    query: dict | None = None,
    recording_input: dict | None = None,
    region_input: dict | None = None,
    status_code: int = 200,
) -> HTMLResponse:
    """query: the margin form's input (region_id, states) to show again after a submit or an error;
    recording_input and region_input: the import form's and the region form's."""
    try:
        with db.read() as session:
            context = _subject_context(session, clinic, subject_id, margins)
    except NotFoundError as e:
        return not_found_page(request, e)
    newest = context["query_region_ids"][0] if context["query_region_ids"] else None
    context["query"] = {"region_id": newest, "states": ""} | (query or {})
    subject = context["subject"]
    context["recording_input"] = {
        "mass_kg": _number_text(subject.mass_kg),
        "height_m": _number_text(subject.height_m),
        "ankle_ap_m": "",
        "label": "",
        "visit": str(subject.profile.version),
    } | (recording_input or {})
    context["region_input"] = (
        {"strategy": "dense", "trials": str(TRIALS_INPUT["default"])} | ADAPTIVE_DEFAULTS | (region_input or {})
    )
    return render(request, "subject.html", status_code, error=error, margins=margins, **context)


def _number_text(value: float | None) -> str:
    return "" if value is None else f"{value:g}"


def _subject_context(session: Session, clinic: Clinic, subject_id: int, margins: dict | None) -> dict[str, Any]:
    subject = own_subject(session, clinic.id, subject_id)
    regions = list(reversed(session.scalars(views.clinic_regions(clinic.id, subject.id)).all()))  # oldest first
    reference = views.reference_region(session, regions[-1].controller.name if regions else DEFAULT_CONTROLLER)
    shown = regions + ([reference] if reference else [])
    omega = views.omega_of(shown[0]) if shown else OMEGA_WITHOUT_REGIONS
    figure = figures.regions_figure(regions, reference, omega, f"{subject.label}: balance regions", margins)
    public = SubjectPublic.model_validate(subject)
    return {
        "subject": public,
        "profile_description": profile_text.describe(public.profile.profile),
        "profile_rows": profile_text.profile_rows_of(public.profile.profile),
        "visit_count": len(subject.profiles),
        "recordings": store.list_recordings(session, clinic.id, subject.id, RECENT_RECORDINGS, 0, False)[0],
        "adaptive_ranges": ADAPTIVE_RANGES,
        "plot": figure_div(figure, "region-plot"),
        "regions": [views.summary(r) for r in regions],
        "summaries": {r.id: views.region_summary(session, r) for r in regions},
        "reference_id": reference.id if reference else None,
        # The newest region first: the margin form's default.
        "query_region_ids": [r.id for r in reversed(regions)] + ([reference.id] if reference else []),
        "jobs": session.scalars(clinic_jobs(clinic.id, ACTIVE_JOB_STATUSES, subject.id)).all(),
        "controllers": list(dict.fromkeys(c.name for c in all_controllers(session, clinic.id))),
        "default_controller": subject_default(session),  # preselected in the region form
        "subject_controller": SUBJECT_CONTROLLER,
        "trials": TRIALS_INPUT,
        "states": _state_rows(margins) if margins else [],
    }


def _state_rows(margins: dict) -> list[dict]:
    """The first SHOWN_STATES states of a margins answer, one dict per state."""
    columns = margins["states"]
    rows = islice(zip(*columns.values(), strict=True), SHOWN_STATES)
    return [dict(zip(columns, values, strict=True)) for values in rows]


@router.get("/subjects/{subject_id}", response_class=HTMLResponse)
def read_subject_page(request: Request, subject_id: IdPath, db: DbDep, clinic: LoggedInClinicDep) -> Response:
    if clinic is None:
        return to_login()
    return subject_page(request, db, clinic, subject_id)


@router.post("/subjects/{subject_id}/query", response_class=HTMLResponse)
def query_states(
    request: Request,
    subject_id: IdPath,
    db: DbDep,
    settings: SettingsDep,
    clinic: LoggedInClinicDep,
    region_id: Annotated[int, Form(ge=1, le=ID_MAX)],
    states: Annotated[str, Form(max_length=5_000_000)] = "",
    file: UploadFile | None = None,
) -> Response:
    if clinic is None:
        return to_login()
    query = {"region_id": region_id, "states": states}
    limit = settings.max_states_per_request
    try:
        if file is not None and file.filename:
            parsed, time = margins_input.from_csv(file.file.read().decode("utf-8-sig", errors="replace"), limit)
        else:
            parsed, time = margins_input.from_state_lines(states, limit), None
        with db.read() as session:
            margins = views.margins_body(views.visible_region(session, clinic.id, region_id), parsed, time)
    except (InputError, NotFoundError) as e:  # a region of another clinic is not found: said on the page
        return subject_page(request, db, clinic, subject_id, error=str(e), query=query)
    return subject_page(request, db, clinic, subject_id, margins=margins, query=query)


@router.post("/subjects/{subject_id}/jobs")
def submit_region_job(
    request: Request,
    subject_id: IdPath,
    db: DbDep,
    settings: SettingsDep,
    clinic: LoggedInClinicDep,
    controller: Annotated[str, Form(max_length=100)],
    strategy: Annotated[str, Form(max_length=20)],
    trials: Annotated[str, Form(max_length=20)] = "",
    rays: Annotated[str, Form(max_length=20)] = "",
    rounds: Annotated[str, Form(max_length=20)] = "",
    extra_rays: Annotated[str, Form(max_length=20)] = "",
) -> Response:
    """Queue a region job: dense with `trials`, or adaptive with its rays, rounds and extra rays."""
    if clinic is None:
        return to_login()
    typed = {"strategy": strategy, "trials": trials, "rays": rays, "rounds": rounds, "extra_rays": extra_rays}
    try:
        choice: dict[str, Any] = {"kind": "region", "subject_id": subject_id, "controller": controller}
        choice["strategy"] = strategy
        if strategy == "adaptive":
            search = {k: v.strip() for k, v in (("rays", rays), ("rounds", rounds), ("extra_rays", extra_rays))}
            choice["adaptive"] = {k: v for k, v in search.items() if v} or None
        elif trials.strip():
            choice["trials"] = trials.strip()
        body = RegionJobCreate.model_validate(choice, strict=False)  # form text: "100" is 100
        with db.write() as session:
            queue.submit(session, clinic.id, job_params(session, settings, clinic.id, body))
    except ValidationError as e:
        message = "; ".join(_field_error(err) for err in e.errors())
        return subject_page(request, db, clinic, subject_id, error=message, region_input=typed, status_code=422)
    except (InputError, NotFoundError) as e:
        return subject_page(request, db, clinic, subject_id, error=str(e), region_input=typed, status_code=422)
    return RedirectResponse(f"/subjects/{subject_id}", status_code=303)


def _field_error(err: dict) -> str:
    """A region form error naming the field and, for a number, its range."""
    field = str(err["loc"][-1]) if err["loc"] else "form"
    allowed = REGION_RANGES.get(field)
    return f"{field}: {err['msg']}" + (f" (allowed {allowed[0]} to {allowed[1]})" if allowed else "")


@router.get("/compare", response_class=HTMLResponse)
def compare_page(request: Request, db: DbDep, clinic: LoggedInClinicDep, a: IdQuery, b: IdQuery) -> Response:
    if clinic is None:
        return to_login()
    try:
        with db.read() as session:
            pair = [views.visible_region(session, clinic.id, a), views.visible_region(session, clinic.id, b)]
            comparison = views.compare(*pair)
            figure = figures.regions_figure(pair, None, views.omega_of(pair[0]), f"Region #{a} and #{b}")
            plot = figure_div(figure, "compare-plot")
            details = [{"id": region.id, "figures": region.figures} for region in pair]
    except NotFoundError as e:
        return not_found_page(request, e)
    return render(request, "compare.html", a=a, b=b, comparison=comparison, plot=plot, details=details)
