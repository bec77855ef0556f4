"""Subjects and their versioned muscle profiles, always scoped to one clinic."""

from __future__ import annotations

from sqlalchemy import Select, select
from sqlalchemy.orm import Session, selectinload

from app.core.errors import NotFoundError
from app.core.pagination import PageRequest, paginate
from app.models.schemas import Page, SubjectCreate, SubjectPublic, SubjectUpdate, VisitFields, today
from app.models.tables import Profile, Subject
from app.services import audit
from app.services.audit import Actor
from engine.sim.profiles import MuscleProfile


def clinic_subjects(clinic_id: int) -> Select:
    """The clinic's subjects with their profile versions, oldest first."""
    return (
        select(Subject)
        .where(Subject.clinic_id == clinic_id)
        .order_by(Subject.id)
        .options(selectinload(Subject.profiles))
    )


def own_subject(session: Session, clinic_id: int, subject_id: int) -> Subject:
    """The clinic's subject; NotFoundError for an absent one or another clinic's."""
    subject = session.scalar(clinic_subjects(clinic_id).where(Subject.id == subject_id))
    if subject is None:
        raise NotFoundError("subject", subject_id)
    return subject


def subjects_page(session: Session, clinic_id: int, page: PageRequest) -> Page[SubjectPublic]:
    return paginate(session, clinic_subjects(clinic_id), page, SubjectPublic.model_validate)


def subjects_labelled(session: Session, clinic_id: int, label: str) -> list[int]:
    """The ids of the clinic's subjects with this label (spaces and case aside)."""
    wanted = " ".join(label.split()).casefold()
    rows = session.execute(select(Subject.id, Subject.label).where(Subject.clinic_id == clinic_id))
    return [i for i, text in rows if " ".join(text.split()).casefold() == wanted]


def add_profile_version(
    session: Session,
    subject: Subject,
    profile: MuscleProfile,
    visit: VisitFields | None = None,
    actor: Actor | None = None,
) -> Profile:
    """A new version of the subject's profile: the profile measured at a visit (today unless dated)."""
    visit = visit or VisitFields()
    version = max((p.version for p in subject.profiles), default=0) + 1
    row = Profile(
        subject_id=subject.id,
        version=version,
        data=profile.model_dump(),
        digest=profile.digest(),
        visit_date=visit.visit_date or today(),
        note=visit.visit_note,
    )
    subject.profiles.append(row)
    session.flush()
    changes = {"visit_date": [None, row.visit_date.isoformat()], "profile": [None, profile.digest()[:12]]}
    audit.record(session, subject.clinic_id, subject.id, ("visit", version), "created", actor, changes)
    return row


DETAILS = ("label", "notes", "date_of_birth", "age_years", "sex", "height_m", "mass_kg")


def create_subject(session: Session, clinic_id: int, body: SubjectCreate, actor: Actor | None = None) -> Subject:
    details = body.model_dump(include=set(DETAILS))
    subject = Subject(clinic_id=clinic_id, **details)
    session.add(subject)
    session.flush()
    created = audit.diff({}, {k: v for k, v in details.items() if v is not None})
    audit.record(session, clinic_id, subject.id, ("subject", subject.id), "created", actor, created)
    add_profile_version(session, subject, body.profile, body, actor)
    return subject


def update_subject(
    session: Session,
    subject: Subject,
    body: SubjectUpdate,
    fields: set[str] | None = None,
    actor: Actor | None = None,
    reason: str | None = None,
) -> None:
    """Set the fields sent (all of `fields` when given, so that a form can clear one); a date of birth
    replaces an age and an age a date of birth. The change is kept in the audit trail."""
    values = body.model_dump(include=fields if fields is not None else body.model_fields_set, exclude={"reason"})
    reason = reason or body.reason
    if values.get("date_of_birth") is not None:
        values["age_years"] = None
    if values.get("age_years") is not None:
        values["date_of_birth"] = None
    changes = audit.diff({k: getattr(subject, k) for k in values}, values)
    for field, value in values.items():
        setattr(subject, field, value)
    session.flush()
    if changes:
        record = ("subject", subject.id)
        audit.record(session, subject.clinic_id, subject.id, record, "corrected", actor, changes, reason)


def record_deletion(session: Session, subject: Subject, actor: Actor | None) -> None:
    """The deleted subject's entry: it outlives the subject (its subject_id goes NULL), with the label."""
    changes = {"label": [subject.label, None], "visits": [len(subject.profiles), 0]}
    audit.record(session, subject.clinic_id, subject.id, ("subject", subject.id), "deleted", actor, changes)
