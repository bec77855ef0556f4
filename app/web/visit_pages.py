"""Dashboard pages of a subject's visits: every profile version with its date, regions and recordings, the
figures over visits as a timeline, two regions to compare, and each visit's report (HTML and PDF)."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse, Response

from app.api.deps import DbDep, LoggedInClinicDep
from app.core.errors import NotFoundError
from app.models.schemas import SubjectPublic
from app.services import profile_text
from app.services import regions as views
from app.services import report as report_data
from app.services import visits as visit_data
from app.services.subjects import own_subject
from app.web import figures, time_figures
from app.web.pages import not_found_page, render, to_login
from app.web.report_pdf import report_pdf
from engine.pages.document import figure_div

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
            region_ids = [r.id for r in newest_first]
            reference = views.reference_region(session, newest_first[0].controller.name) if newest_first else None
            public = SubjectPublic.model_validate(subject)
    except NotFoundError as e:
        return not_found_page(request, e)
    plot = time_figures.timeline_figure(points, f"{public.label}: figures over visits") if points else None
    reference_id = reference.id if reference is not None else None
    return render(
        request,
        "visits.html",
        subject=public,
        visits=list(reversed(rows)),
        timeline=figure_div(plot, "timeline-plot") if plot else "",
        points=points,
        query_region_ids=region_ids + ([reference_id] if reference_id else []),
        reference_id=reference_id,
    )


def _visit_row(visit: visit_data.Visit, change: dict | None) -> dict:
    return {
        "version": visit.version,
        "date": visit.date.isoformat(),
        "note": visit.profile.note,
        "profile": profile_text.describe(visit.muscle_profile),
        "regions": [
            {"summary": views.summary(r), "reading": visit.summaries[r.id], "trials": r.figures.get("trials")}
            for r in visit.regions
        ],
        "recordings": [{"id": r.id, "label": r.label, "created_at": r.created_at} for r in visit.recordings],
        "change": change,
    }


@router.get("/subjects/{subject_id}/visits/{version}/report", response_class=HTMLResponse)
def report_page(request: Request, subject_id: int, version: int, db: DbDep, clinic: LoggedInClinicDep) -> Response:
    if clinic is None:
        return to_login()
    try:
        with db.read() as session:
            subject = own_subject(session, clinic.id, subject_id)
            report = report_data.visit_report(session, subject, version)
            plot = ""
            if report["region"] is not None:
                region = views.visible_region(session, clinic.id, report["region"].id)
                reference = (
                    views.visible_region(session, clinic.id, report["reference"].id) if report["reference"] else None
                )
                title = f"Visit v{version}: region #{region.id} over the healthy reference"
                figure = figures.regions_figure([region], reference, views.omega_of(region), title)
                plot = figure_div(figure, "report-plot")
    except NotFoundError as e:
        return not_found_page(request, e)
    rows = report_data.summary_rows(report["summary"]) if report["summary"] and report["summary"].text else []
    return render(request, "report.html", report=report, plot=plot, summary_rows=rows)


@router.get("/subjects/{subject_id}/visits/{version}/report.pdf")
def report_pdf_download(
    request: Request, subject_id: int, version: int, db: DbDep, clinic: LoggedInClinicDep
) -> Response:
    if clinic is None:
        return to_login()
    try:
        with db.read() as session:
            subject = own_subject(session, clinic.id, subject_id)
            report = report_data.visit_report(session, subject, version)
    except NotFoundError as e:
        return not_found_page(request, e)
    name = f"balance-report-subject{subject_id}-v{version}-{report['visit']['date']}.pdf"
    return Response(
        report_pdf(report),
        media_type="application/pdf",
        headers={"Content-Disposition": f'attachment; filename="{name}"'},
    )
