"""Dashboard pages at /: log in, subjects, a subject's regions with margin queries and live jobs, comparisons."""

from __future__ import annotations

from functools import lru_cache
from html import escape
from typing import Annotated

import plotly.offline
from fastapi import APIRouter, Cookie, Form, UploadFile
from fastapi.exceptions import RequestValidationError
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from sqlalchemy import select

from app import margins_input
from app import regions as views
from app.accounts import clinic_for_key
from app.api.deps import API_KEY_COOKIE, DbDep, SettingsDep
from app.api.routes.regions import reference_region, visible_region
from app.jobs import queue
from app.jobs.submission import job_params
from app.models import Clinic, Controller, Job, Region
from app.schemas import RegionJobCreate
from app.subjects import get_subject, list_subjects, subject_public
from app.web import figures, pages

router = APIRouter(include_in_schema=False)
DEFAULT_REFERENCE_CONTROLLER = "method1"
SHOWN_STATES = 200


@lru_cache(maxsize=1)
def plotly_js() -> str:
    return plotly.offline.get_plotlyjs()


@router.get(pages.PLOTLY_JS_ROUTE)
def plotly_script() -> Response:
    return Response(plotly_js(), media_type="text/javascript", headers={"Cache-Control": "public, max-age=31536000"})


def _clinic(db, key: str | None) -> Clinic | None:
    if not key:
        return None
    with db.read() as session:
        return clinic_for_key(session, key)


def _login_redirect() -> RedirectResponse:
    return RedirectResponse("/", status_code=303)


CookieKey = Annotated[str | None, Cookie(alias=API_KEY_COOKIE)]


@router.get("/", response_class=HTMLResponse)
def home(db: DbDep, api_key: CookieKey = None) -> HTMLResponse:
    clinic = _clinic(db, api_key)
    if clinic is None:
        return HTMLResponse(pages.login_page())
    with db.read() as session:
        subjects, total = list_subjects(session, clinic.id, 500, 0)
        rows = [
            [
                f'<a href="/subjects/{s.id}">{escape(s.label)}</a>',
                str(s.id),
                f"v{s.current_profile.version}",
                "healthy" if subject_public(s).profile.healthy else "modified",
            ]
            for s in subjects
        ]
        jobs = session.scalars(select(Job).where(Job.clinic_id == clinic.id).order_by(Job.id.desc()).limit(10)).all()
        job_html = "".join(pages.job_progress(j.id, reload_on_success=False) for j in jobs)
    body = f"""<p>Clinic <b>{escape(clinic.name)}</b>: {total} subjects.</p>
{pages.table(["subject", "id", "profile", "profile kind"], rows)}
<h3>Recent jobs</h3>{job_html or "<p>none</p>"}
<p>API: <a href="/docs">/docs</a>, <a href="/openapi.json">/openapi.json</a></p>"""
    return HTMLResponse(pages.layout("Subjects", body))


@router.post("/login")
def login(db: DbDep, api_key: Annotated[str, Form(max_length=200)]) -> Response:
    if _clinic(db, api_key) is None:
        return HTMLResponse(pages.login_page("unknown or revoked API key"), status_code=401)
    response = _login_redirect()
    response.set_cookie(API_KEY_COOKIE, api_key, httponly=True, samesite="strict", max_age=12 * 3600)
    return response


@router.post("/logout")
def logout() -> Response:
    response = _login_redirect()
    response.delete_cookie(API_KEY_COOKIE)
    return response


def _subject_page(db, clinic: Clinic, subject_id: int, margins: dict | None = None, error: str | None = None):
    with db.read() as session:
        subject = get_subject(session, clinic.id, subject_id)
        if subject is None:
            return HTMLResponse(pages.layout("Not found", f"<p>subject {subject_id} not found</p>"), status_code=404)
        regions = session.scalars(
            select(Region).where(Region.subject_id == subject.id, Region.clinic_id == clinic.id).order_by(Region.id)
        ).all()
        controller = regions[-1].controller.name if regions else DEFAULT_REFERENCE_CONTROLLER
        reference = reference_region(session, controller)
        shown = list(regions) + ([reference] if reference else [])
        omega = views.omega_of(shown[0]) if shown else 3.0
        fig = figures.regions_figure(list(regions), reference, omega, f"{subject.label}: balance regions", margins)
        plot = figures.figure_html(fig, "region-plot")
        region_rows = []
        for r in regions:
            s = views.summary(r)
            region_rows.append(
                [
                    f"#{r.id}",
                    escape(r.controller.name),
                    r.strategy,
                    f"v{s.profile_version}",
                    f"{s.pbr_area:.4f}" if s.pbr_area is not None else "",
                    f"{s.br_area:.4f}" if s.br_area else "",
                    f'<a href="/compare?a={r.id}&b={reference.id}">vs reference</a>' if reference else "",
                ]
            )
        jobs = session.scalars(
            select(Job).where(
                Job.subject_id == subject.id, Job.clinic_id == clinic.id, Job.status.in_(("queued", "running"))
            )
        ).all()
        controllers = session.scalars(select(Controller.name).order_by(Controller.name)).all()
        profile = subject_public(subject).profile
    options = "".join(f'<option value="{r.id}">#{r.id}</option>' for r in reversed(shown))
    controller_options = "".join(
        f"<option{' selected' if c == DEFAULT_REFERENCE_CONTROLLER else ''}>{escape(c)}</option>" for c in controllers
    )
    result_html = ""
    if margins is not None:
        s = margins["states"]
        rows = [
            [
                f"{s['x_m'][i]:.4f}",
                f"{s['v_m_s'][i]:.4f}",
                "yes" if s["recoverable"][i] else "no",
                "" if s["margin_m"][i] is None else f"{s['margin_m'][i]:.4f}",
                f"{s['xcom_m'][i]:.4f}",
                f"{s['mos_toe_m'][i]:.4f}",
                f"{s['mos_heel_m'][i]:.4f}",
                "yes" if s["inside_lip"][i] else "no",
            ]
            for i in range(min(margins["count"], SHOWN_STATES))
        ]
        summary = pages.json_block(margins["trajectory_summary"]) if margins["trajectory_summary"] else ""
        result_html = f"""<h3 id="margins">Margins against region #{margins["region_id"]} ({
            margins["count"]
        } states)</h3>
{summary}{
            pages.table(
                [
                    "x (m)",
                    "v (m/s)",
                    "recoverable",
                    "margin (m)",
                    "XcoM (m)",
                    "MoS toe (m)",
                    "MoS heel (m)",
                    "inside LIP",
                ],
                rows,
            )
        }"""
    error_html = f'<p class="error">{escape(error)}</p>' if error else ""
    body = f"""{error_html}<p>Profile v{profile.version} ({"healthy" if profile.healthy else "modified"}):
<code>{escape(profile.profile.model_dump_json())}</code></p>
<div id="plot">{plot}</div>
{"".join(pages.job_progress(j.id) for j in jobs)}
<div class="row"><div>
<h3>Regions</h3>{pages.table(["region", "controller", "strategy", "profile", "PBR area", "BR area", ""], region_rows)}
<h3>Compute a region</h3>
<form method="post" action="/subjects/{subject_id}/jobs">
 <select name="controller">{controller_options}</select>
 <select name="strategy"><option>dense</option><option>adaptive</option></select>
 trials <input type="number" name="trials" value="1000" min="10" max="100000">
 <button type="submit">queue</button></form>
</div><div>
<h3>Query states</h3>
<form method="post" action="/subjects/{subject_id}/query#margins" enctype="multipart/form-data">
 region <select name="region_id">{options}</select><br>
 <label>states, one "x, v" per line<textarea name="states" rows="4" id="states"></textarea></label>
 <label>or a trajectory CSV (time, com_x, com_v) <input type="file" name="file" accept=".csv,text/csv"></label>
 <button type="submit" id="query">compute margins</button></form>
</div></div>
{result_html}"""
    return HTMLResponse(pages.layout(f"Subject {subject.label}", body))


@router.get("/subjects/{subject_id}", response_class=HTMLResponse)
def subject_page(subject_id: int, db: DbDep, api_key: CookieKey = None) -> Response:
    clinic = _clinic(db, api_key)
    if clinic is None:
        return _login_redirect()
    return _subject_page(db, clinic, subject_id)


@router.post("/subjects/{subject_id}/query", response_class=HTMLResponse)
async def subject_query(
    subject_id: int,
    db: DbDep,
    settings: SettingsDep,
    region_id: Annotated[int, Form(ge=1)],
    states: Annotated[str, Form(max_length=5_000_000)] = "",
    file: UploadFile | None = None,
    api_key: CookieKey = None,
) -> Response:
    clinic = _clinic(db, api_key)
    if clinic is None:
        return _login_redirect()
    try:
        if file is not None and file.filename:
            text = (await file.read()).decode("utf-8-sig", errors="replace")
            parsed, time = margins_input.from_csv(text, settings.max_states_per_request)
        else:
            parsed, time = _parse_state_lines(states, settings.max_states_per_request), None
        with db.read() as session:
            region = visible_region(session, clinic.id, region_id)
            margins = views.margins_body(region, parsed, time)
    except RequestValidationError as e:
        return _subject_page(db, clinic, subject_id, error="; ".join(err["msg"] for err in e.errors()))
    except Exception as e:  # a 404 for a region of another clinic, shown on the page
        return _subject_page(db, clinic, subject_id, error=str(getattr(e, "detail", e)))
    return _subject_page(db, clinic, subject_id, margins=margins)


def _parse_state_lines(text: str, max_states: int):
    import numpy as np

    from app.api.errors import validation_error

    rows = []
    for n, line in enumerate(text.strip().splitlines(), start=1):
        if not line.strip():
            continue
        parts = line.replace(";", ",").replace("\t", ",").split(",")
        try:
            x, v = (float(p) for p in parts if p.strip())
        except ValueError:
            raise validation_error("states", f"states: line {n}: expected 'x, v'") from None
        if not (np.isfinite(x) and np.isfinite(v)):
            raise validation_error("states", f"states: line {n}: non-finite number")
        rows.append((x, v))
    if not rows:
        raise validation_error("states", "states: enter at least one 'x, v' line or upload a CSV")
    margins_input.check_count(len(rows), max_states, "states")
    return np.asarray(rows, dtype=float)


@router.post("/subjects/{subject_id}/jobs")
def subject_submit_job(
    subject_id: int,
    db: DbDep,
    settings: SettingsDep,
    controller: Annotated[str, Form(max_length=100)],
    strategy: Annotated[str, Form(pattern="^(dense|adaptive)$")],
    trials: Annotated[int, Form(ge=10, le=100_000)] = 1000,
    api_key: CookieKey = None,
) -> Response:
    clinic = _clinic(db, api_key)
    if clinic is None:
        return _login_redirect()
    body = RegionJobCreate(
        kind="region", subject_id=subject_id, controller=controller, strategy=strategy, trials=trials
    )
    try:
        with db.write() as session:
            if get_subject(session, clinic.id, subject_id) is None:
                return _subject_page(db, clinic, subject_id)
            params, _ = job_params(session, settings, clinic.id, body)
            queue.submit(session, clinic.id, "region", params, subject_id)
    except RequestValidationError as e:
        return _subject_page(db, clinic, subject_id, error="; ".join(err["msg"] for err in e.errors()))
    return RedirectResponse(f"/subjects/{subject_id}", status_code=303)


@router.get("/compare", response_class=HTMLResponse)
def compare_page(db: DbDep, a: int, b: int, api_key: CookieKey = None) -> Response:
    clinic = _clinic(db, api_key)
    if clinic is None:
        return _login_redirect()
    with db.read() as session:
        try:
            ra, rb = visible_region(session, clinic.id, a), visible_region(session, clinic.id, b)
        except Exception:
            return HTMLResponse(pages.layout("Not found", "<p>region not found</p>"), status_code=404)
        comparison = views.compare(ra, rb)
        plots = []
        for region in (ra, rb):
            label = "healthy reference" if region.is_reference else f"region #{region.id}"
            fig = figures.regions_figure([region], None, views.omega_of(region), label)
            plots.append(
                f"<div>{figures.figure_html(fig, f'region-{region.id}')}"
                f"<h4>figures</h4>{pages.json_block(region.figures)}</div>"
            )
    rows = [
        [
            c.polygon,
            f"{c.area_a:.4f}",
            f"{c.area_b:.4f}",
            f"{c.intersection_area:.4f}",
            "" if c.iou is None else f"{c.iou:.3f}",
            f"{c.a_exceeds_b_area:.4f}",
            f"{c.b_exceeds_a_area:.4f}",
        ]
        for c in comparison.comparisons
    ]
    body = f"""{
        pages.table(["polygon", f"area #{a}", f"area #{b}", "overlap area", "IoU", f"only #{a}", f"only #{b}"], rows)
    }
<p>Areas in {comparison.area_units}.</p><div class="row">{"".join(plots)}</div>"""
    return HTMLResponse(pages.layout(f"Region #{a} vs #{b}", body))
