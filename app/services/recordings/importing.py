"""Importing an uploaded recording (the API's and the dashboard's forms alike): read the file with the form's
numbers, estimate both COM traces, store them with the subject at a visit."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from sqlalchemy.orm import Session
from starlette.datastructures import FormData, UploadFile

from app.core.errors import InputError, NotFoundError
from app.models.tables import Subject
from app.services.recordings import store
from app.services.recordings.form import as_422, form_number, form_text, subject_from_form
from app.services.recordings.plausibility import check_traces
from app.services.recordings.reading import read_upload, reader_options
from app.services.subjects import own_subject
from engine.recordings.platform import PlatformRecording, RecordingError
from engine.recordings.trace import ComTrace, com_traces
from engine.recordings.trace import Subject as PlatformSubject

VISIT_FIELD = "visit"
"""Form field: the visit (profile version) the recording was made at; default the newest."""


@dataclass(frozen=True)
class Prepared:
    label: str
    content: bytes
    options: dict
    subject: PlatformSubject
    recording: PlatformRecording
    traces: dict[str, ComTrace]


def uploaded_file(form: FormData) -> UploadFile:
    upload = form.get("file")
    if upload is None or isinstance(upload, str) or (not upload.filename and not upload.size):
        raise InputError("file", "upload a BDS or C3D file in the form field 'file'")
    return upload


def prepare(form: FormData, filename: str, content: bytes, max_rows: int, settings: Any = None) -> Prepared:
    """The recording (read in a parser process) and its COM traces (InputError naming the field for anything
    wrong); nothing stored. Blocks: call it from a worker thread."""
    subject = subject_from_form(form, required=True)
    label = form_text(form, "label", filename or "recording")[:200]
    options = reader_options(form, filename, content)
    recording = read_upload(content, options, max_rows, subject.mass_kg, settings)
    try:
        traces = com_traces(recording, subject)
    except RecordingError as e:
        raise as_422(e) from None
    check_traces(traces)
    return Prepared(label, content, options, subject, recording, traces)


def visit_profile_id(subject: Subject, form: FormData) -> int:
    """The profile id of the visit named in the form (its version), else of the newest visit."""
    versions = {p.version: p.id for p in subject.profiles}
    newest = subject.profiles[-1].version
    value = form_number(form, VISIT_FIELD, (1, newest), required=False)
    if value is None:
        return versions[newest]
    if value != int(value) or int(value) not in versions:
        raise InputError(VISIT_FIELD, f"{value:g} is not a visit of this subject", f"a version from 1 to {newest}")
    return versions[int(value)]


def check_subject(session: Session, clinic_id: int, subject_id: int, form: FormData | None = None) -> int | None:
    """NotFoundError for another clinic's subject; the visit's profile id when a form is given."""
    subject = own_subject(session, clinic_id, subject_id)
    return visit_profile_id(subject, form) if form is not None else None


def save(session: Session, clinic_id: int, subject_id: int, profile_id: int, prepared: Prepared) -> dict:
    """Store the prepared recording at the visit; its summary body."""
    p = prepared
    try:
        row = store.add_recording(
            session, clinic_id, subject_id, p.label, p.content, p.recording, p.subject, p.options, p.traces, profile_id
        )
    except LookupError as e:
        raise NotFoundError("subject", subject_id) from e
    return store.summary_body(row, None, None)
