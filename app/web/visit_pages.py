"""Dashboard pages of a subject's visits: every profile version with its date, regions and recordings, the
figures over visits as a timeline, two regions to compare, and each visit's report (HTML and PDF)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Form, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import HTMLResponse, Response
from pydantic import ValidationError

from app.api.deps import DbDep, IdPath, LoggedInClinicDep, SettingsDep
from app.core.db import Database
from app.core.errors import InputError, NotFoundError
from app.models.schemas import SubjectPublic, VisitCorrection, Withdrawal
from app.models.tables import Clinic
from app.services import profile_text
from app.services import regions as views
from app.services import report as report_data
from app.services import visits as visit_data
from app.services.audit import Actor
from app.services.report_pdf import report_pdf
from app.services.subjects import own_subject
from app.web import figures, profile_form, subject_form, time_figures
from app.web.pages import actor_of, done, not_found_page, of_withdrawn_visit, region_choices, render, to_login
from engine.pages.document import figure_div
from engine.sim.profiles import MuscleProfile

router = APIRouter(include_in_schema=False)


@router.get("/subjects/{subject_id}/visits", response_class=HTMLResponse)
def visits_page(request: Request, subject_id: int, db: DbDep, clinic: LoggedInClinicDep) -> Response:
    if clinic is None:
        return to_login()
    try:
        with db.read() as session:
            subject = own_subject(session, clinic.id, subject_id)
            visits = visit_data.subject_visits(session, subject)
            points = visit_data.timeline(visits)
            rows = [_visit_row(v, visit_data.change(visit_data.previous_visit(visits, v), v)) for v in visits]
            newest_first = [r for v in reversed(visits) for r in reversed(v.regions)]
            withdrawn = {r.id: r.profile.version for r in newest_first if of_withdrawn_visit(r)}
            kept = [r for r in newest_first if r.id not in withdrawn] or newest_first
            reference = views.reference_region(session, kept[0].controller.name) if kept else None
            reference_id = reference.id if reference is not None else None
            choices = region_choices(newest_first, reference_id)
            public = SubjectPublic.model_validate(subject)
    except NotFoundError as e:
        return not_found_page(request, e)
    plot = time_figures.timeline_figure(points, f"{public.label}: figures over visits") if points else None
    return render(
        request,
        "visits.html",
        subject=public,
        visits=list(reversed(rows)),
        timeline=figure_div(plot, "timeline-plot") if plot else "",
        points=points,
        query_region_ids=choices,
        reference_id=reference_id,
        withdrawn_regions=withdrawn,
    )


def _visit_row(visit: visit_data.Visit, change: dict | None) -> dict:
    return {
        "version": visit.version,
        "date": visit.date.isoformat(),
        "note": visit.profile.note,
        "withdrawn": visit.withdrawn,
        "withdrawn_reason": visit.profile.withdrawn_reason,
        "withdrawn_recordings": [
            {"id": r.id, "label": r.label, "reason": w.reason, "at": w.withdrawn_at}
            for r, w in visit.withdrawn_recordings
        ],
        "profile": profile_text.describe(visit.muscle_profile),
        "regions": [
            {"summary": views.summary(r), "reading": visit.summaries[r.id], "trials": r.figures.get("trials")}
            for r in visit.regions
        ],
        "recordings": [{"id": r.id, "label": r.label, "created_at": r.created_at} for r in visit.recordings],
        "change": change,
    }


@router.get("/subjects/{subject_id}/visits/{version}/report", response_class=HTMLResponse)
def report_page(
    request: Request, subject_id: int, version: int, db: DbDep, settings: SettingsDep, clinic: LoggedInClinicDep
) -> Response:
    if clinic is None:
        return to_login()
    try:
        with db.read() as session:
            subject = own_subject(session, clinic.id, subject_id)
            report = report_data.visit_report(session, subject, version, _filing(request, clinic, settings))
            plot = ""
            if report["region"] is not None:
                region = views.visible_region(session, clinic.id, report["region"].id)
                reference = (
                    views.visible_region(session, clinic.id, report["reference"].id) if report["reference"] else None
                )
                title = f"Visit v{version}: region #{region.id} over the healthy reference"
                norms = report["summary"].norms if report["summary"] is not None else None
                figure = figures.regions_figure([region], reference, views.omega_of(region), title, norms=norms)
                plot = figure_div(figure, "report-plot")
    except NotFoundError as e:
        return not_found_page(request, e)
    rows = report_data.summary_rows(report["summary"]) if report["summary"] and report["summary"].text else []
    return render(request, "report.html", report=report, plot=plot, summary_rows=rows)


@router.get("/subjects/{subject_id}/visits/{version}/report.pdf")
def report_pdf_download(
    request: Request, subject_id: int, version: int, db: DbDep, settings: SettingsDep, clinic: LoggedInClinicDep
) -> Response:
    if clinic is None:
        return to_login()
    try:
        with db.read() as session:
            subject = own_subject(session, clinic.id, subject_id)
            report = report_data.visit_report(session, subject, version, _filing(request, clinic, settings))
    except NotFoundError as e:
        return not_found_page(request, e)
    name = f"balance-report-subject{subject_id}-v{version}-{report['visit']['date']}.pdf"
    return Response(
        report_pdf(report, settings.report_font_dirs),
        media_type="application/pdf",
        headers={"Content-Disposition": f'attachment; filename="{name}"'},
    )


def _filing(request: Request, clinic: Clinic, settings) -> report_data.Filing:
    """The clinic's letterhead and the logged-in clinician."""
    actor = actor_of(request)
    return report_data.Filing.of(clinic.name, settings, actor.email if actor.user_id is not None else None)


# ---- corrections: a visit corrected, withdrawn or restored, a recording withdrawn or restored ---------------

Reason = Annotated[str, Form(max_length=4000)]


@router.get("/subjects/{subject_id}/visits/{version}/edit", response_class=HTMLResponse)
def visit_edit_page(
    request: Request, subject_id: IdPath, version: IdPath, db: DbDep, clinic: LoggedInClinicDep
) -> Response:
    if clinic is None:
        return to_login()
    return _edit_page(request, db, clinic, subject_id, version)


def _edit_page(
    request: Request,
    db: Database,
    clinic: Clinic,
    subject_id: int,
    version: int,
    values: dict | None = None,
    errors: dict | None = None,
    status_code: int = 200,
) -> Response:
    try:
        with db.read() as session:
            subject = own_subject(session, clinic.id, subject_id)
            visit = visit_data.visit_of(visit_data.subject_visits(session, subject), version)
            if visit is None:
                raise NotFoundError("visit", version)
            row = _visit_row(visit, None)
            public = SubjectPublic.model_validate(subject)
            stored = profile_form.profile_values(visit.muscle_profile)
    except NotFoundError as e:
        return not_found_page(request, e)
    errors = errors or {}
    typed = {"visit_date": row["date"], "visit_note": row["note"] or "", "reason": ""} | stored | (values or {})
    summary = "; ".join(errors.values()) if errors else ""
    # The profile is corrected only while nothing was made with it (app.services.visits.correct_visit).
    correctable = not (row["regions"] or row["recordings"] or row["withdrawn_recordings"])
    return render(
        request,
        "visit_edit.html",
        status_code,
        subject=public,
        v=row,
        values=typed,
        errors=errors,
        error=summary,
        profile_correctable=correctable,
        **profile_form.fields_context(typed, errors),
    )


@router.post("/subjects/{subject_id}/visits/{version}/edit", response_class=HTMLResponse)
async def correct_visit(
    request: Request,
    subject_id: IdPath,
    version: IdPath,
    db: DbDep,
    clinic: LoggedInClinicDep,
    visit_date: Annotated[str, Form(max_length=40)] = "",
    visit_note: Annotated[str, Form(max_length=20_000)] = "",
    reason: Reason = "",
) -> Response:
    """Correct the visit's date, note and (while no region or recording was made with it) profile, with the
    reason (the values replaced stay in the record history)."""
    if clinic is None:
        return to_login()
    values = {"visit_date": visit_date, "visit_note": visit_note, "reason": reason}
    data = {"visit_date": visit_date.strip() or None, "visit_note": visit_note, "reason": reason.strip()}
    form = await request.form()
    if form.get("correct_profile") == "yes":  # the form showed the profile's fields
        typed = subject_form.form_values(form, profile_form.field_names())
        values |= typed
        parsed = profile_form.parse_profile(typed)
        if parsed.profile is None:
            return _edit_page(request, db, clinic, subject_id, version, values, parsed.errors, 422)
        try:
            stored = await run_in_threadpool(_visit_profile, db, clinic, subject_id, version)
        except NotFoundError as e:
            return not_found_page(request, e)
        if not profile_form.equivalent(parsed.profile, stored):  # a respelling of the same profile is no change
            data["profile"] = parsed.profile.model_dump(exclude_none=True)
    try:
        body = VisitCorrection.model_validate(data, strict=False)
        await run_in_threadpool(_change, db, clinic, subject_id, version, "correct", body, actor_of(request))
    except ValidationError as e:
        return _edit_page(request, db, clinic, subject_id, version, values, subject_form.messages(e), 422)
    except InputError as e:
        return _edit_page(request, db, clinic, subject_id, version, values, {e.field: str(e)}, 422)
    except NotFoundError as e:
        return not_found_page(request, e)
    return done(f"/subjects/{subject_id}/visits", "visit-corrected")


@router.post("/subjects/{subject_id}/visits/{version}/{action}", response_class=HTMLResponse)
async def withdraw_or_restore_visit(
    request: Request,
    subject_id: IdPath,
    version: IdPath,
    action: str,
    db: DbDep,
    clinic: LoggedInClinicDep,
    reason: Reason = "",
) -> Response:
    """action: withdraw or restore the visit, with the reason."""
    return await _withdrawal(request, db, clinic, subject_id, version, f"{action}-visit", reason, version)


@router.post("/subjects/{subject_id}/recordings/{recording_id}/{action}", response_class=HTMLResponse)
async def withdraw_or_restore_recording(
    request: Request,
    subject_id: IdPath,
    recording_id: IdPath,
    action: str,
    db: DbDep,
    clinic: LoggedInClinicDep,
    reason: Reason = "",
    visit: Annotated[int, Form(ge=1, le=1_000_000)] = 1,
) -> Response:
    """action: withdraw or restore the recording, with the reason; errors are shown on its visit's page."""
    return await _withdrawal(request, db, clinic, subject_id, recording_id, f"{action}-recording", reason, visit)


async def _withdrawal(
    request: Request, db: Database, clinic: Clinic | None, subject_id: int, key: int, what: str, reason: str, visit: int
) -> Response:
    if clinic is None:
        return to_login()
    if what not in WITHDRAWALS:
        return not_found_page(request, NotFoundError("page", request.url.path))
    try:
        body = Withdrawal.model_validate({"reason": reason.strip()}, strict=False)
        await run_in_threadpool(_change, db, clinic, subject_id, key, what, body, actor_of(request))
    except ValidationError:
        errors = {"reason": "reason: required, 1 to 2000 characters: say why (it is kept in the record history)"}
        return _edit_page(request, db, clinic, subject_id, visit, {"reason": reason}, errors, 422)
    except InputError as e:
        return _edit_page(request, db, clinic, subject_id, visit, {"reason": reason}, {e.field: str(e)}, 422)
    except NotFoundError as e:
        return not_found_page(request, e)
    return done(f"/subjects/{subject_id}/visits", WITHDRAWALS[what][1])


WITHDRAWALS = {
    "withdraw-visit": (visit_data.withdraw_visit, "visit-withdrawn"),
    "restore-visit": (visit_data.restore_visit, "visit-restored"),
    "withdraw-recording": (visit_data.withdraw_recording, "recording-withdrawn"),
    "restore-recording": (visit_data.restore_recording, "recording-restored"),
}
"""form action -> (the service's change, the confirmation shown after it)."""


def _visit_profile(db: Database, clinic: Clinic, subject_id: int, version: int) -> MuscleProfile:
    with db.read() as session:
        profile = visit_data.own_profile(own_subject(session, clinic.id, subject_id), version)
        return MuscleProfile.model_validate(profile.data)


def _change(db: Database, clinic: Clinic, subject_id: int, key: int, what: str, body, actor: Actor) -> None:
    with db.write() as session:
        subject = own_subject(session, clinic.id, subject_id)
        if what == "correct":
            visit_data.correct_visit(session, subject, key, body, actor)
        else:
            WITHDRAWALS[what][0](session, subject, key, body.reason, actor)
