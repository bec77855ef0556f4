"""Dashboard pages of force-platform recordings: import one for a subject (BDS or C3D), and see its COM traces'
margins over time against one of the subject's regions."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import HTMLResponse, RedirectResponse, Response

from app.api.deps import DbDep, LoggedInClinicDep, SettingsDep
from app.api.errors import rounded_text
from app.core.errors import InputError, NotFoundError
from app.services import regions as views
from app.services.recordings import importing, store
from app.services.recordings.form import SUBJECT_FIELDS
from app.services.subjects import own_subject
from app.web import time_figures
from app.web.pages import not_found_page, render, subject_page, to_login
from engine.pages.document import figure_div
from engine.recordings.trace import METHODS

router = APIRouter(include_in_schema=False)
KEPT_FIELDS = ("label", *SUBJECT_FIELDS, "visit")
"""The import form's fields shown again after an error."""


@router.post("/subjects/{subject_id}/recordings", response_class=HTMLResponse)
async def import_recording(
    request: Request, subject_id: int, db: DbDep, settings: SettingsDep, clinic: LoggedInClinicDep
) -> Response:
    if clinic is None:
        return to_login()
    form = await request.form(max_files=1, max_fields=13)
    kept = {name: value for name in KEPT_FIELDS if isinstance(value := form.get(name), str)}
    try:
        upload = importing.uploaded_file(form)
        content = await upload.read()
        prepared = await run_in_threadpool(
            importing.prepare, form, upload.filename or "", content, settings.max_states_per_request, settings
        )

        def save() -> int:
            with db.write() as session:
                profile_id = importing.check_subject(session, clinic.id, subject_id, form)
                return importing.save(session, clinic.id, subject_id, profile_id, prepared)["id"]

        recording_id = await run_in_threadpool(save)
    except InputError as e:
        message = f"recording not imported: {e.field}: {e.message}" + (f"; allowed {e.allowed}" if e.allowed else "")
        message = rounded_text(message)
        return subject_page(request, db, clinic, subject_id, error=message, recording_input=kept, status_code=422)
    except NotFoundError as e:
        return not_found_page(request, e)
    return RedirectResponse(f"/subjects/{subject_id}/recordings/{recording_id}", status_code=303)


@router.get("/subjects/{subject_id}/recordings/{recording_id}", response_class=HTMLResponse)
def recording_page(
    request: Request,
    subject_id: int,
    recording_id: int,
    db: DbDep,
    clinic: LoggedInClinicDep,
    region_id: Annotated[int | None, Query(ge=1)] = None,
) -> Response:
    """The recording's margins over time against region_id (default: the subject's newest region)."""
    if clinic is None:
        return to_login()
    try:
        with db.read() as session:
            subject = own_subject(session, clinic.id, subject_id)
            row = store.get_recording(session, clinic.id, subject_id, recording_id)
            if row is None:
                raise NotFoundError("recording", recording_id)
            regions = session.scalars(views.clinic_regions(clinic.id, subject_id)).all()  # newest first
            controller = regions[0].controller.name if regions else None
            reference = views.reference_region(session, controller) if controller else None
            choices = [r.id for r in regions] + ([reference.id] if reference else [])
            chosen = region_id or (choices[0] if choices else None)
            region = views.visible_region(session, clinic.id, chosen) if chosen else None
            prepared = views.margin_cache.get(region) if region is not None else None
            detail = store.detail_body(row, chosen, prepared, METHODS)
            visit = next((p.version for p in subject.profiles if p.id == row.profile_id), None)
            label = subject.label
    except NotFoundError as e:
        return not_found_page(request, e)
    against = f" against region #{chosen}" if chosen else ""
    figure = time_figures.margins_over_time_figure(detail, f"{detail['label']}: margins over time{against}")
    return render(
        request,
        "recording.html",
        subject={"id": subject_id, "label": label},
        recording=detail,
        visit=visit,
        plot=figure_div(figure, "margins-plot"),
        region_ids=choices,
        region_id=chosen,
        reference_id=reference.id if reference else None,
        method_labels=time_figures.METHOD_LABELS,
    )
