"""Database tables (SQLAlchemy 2.0 typed declarative). The jobs table is also the work queue."""

from __future__ import annotations

from datetime import UTC, date, datetime
from typing import Any, ClassVar

from sqlalchemy import (
    JSON,
    Boolean,
    Date,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    MetaData,
    String,
    Text,
    UniqueConstraint,
    func,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

NAMING_CONVENTION = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}

JOB_STATUSES = ("queued", "running", "succeeded", "failed", "cancelled")
ACTIVE_JOB_STATUSES = ("queued", "running")
ROLES = ("admin", "clinician")
"""An admin may also train controllers and manage the clinic's keys; a clinician may not."""
CONTROLLER_STATUSES = ("ready", "training")
"""training: a name reserved by a queued or running train job, not yet usable."""


def utcnow() -> datetime:
    """Naive UTC: SQLite stores no zone, and every timestamp here is UTC."""
    return datetime.now(UTC).replace(tzinfo=None)


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING_CONVENTION)
    type_annotation_map: ClassVar = {dict[str, Any]: JSON}


class Clinic(Base):
    __tablename__ = "clinics"
    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200), unique=True)
    created_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)


class User(Base):
    __tablename__ = "users"
    id: Mapped[int] = mapped_column(primary_key=True)
    clinic_id: Mapped[int] = mapped_column(ForeignKey("clinics.id", ondelete="CASCADE"), index=True)
    email: Mapped[str] = mapped_column(String(320), unique=True)
    role: Mapped[str] = mapped_column(String(16), default="clinician", server_default="clinician")
    created_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)
    clinic: Mapped[Clinic] = relationship()


class ApiKey(Base):
    """Only the SHA-256 of a key is stored; the prefix identifies it in listings."""

    __tablename__ = "api_keys"
    id: Mapped[int] = mapped_column(primary_key=True)
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="CASCADE"), index=True)
    prefix: Mapped[str] = mapped_column(String(16))
    key_sha256: Mapped[str] = mapped_column(String(64), unique=True)
    created_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)
    revoked_at: Mapped[datetime | None] = mapped_column(DateTime)
    user: Mapped[User] = relationship()


class Subject(Base):
    __tablename__ = "subjects"
    id: Mapped[int] = mapped_column(primary_key=True)
    clinic_id: Mapped[int] = mapped_column(ForeignKey("clinics.id", ondelete="CASCADE"), index=True)
    label: Mapped[str] = mapped_column(String(200))
    notes: Mapped[str | None] = mapped_column(Text)
    date_of_birth: Mapped[date | None] = mapped_column(Date)
    age_years: Mapped[int | None] = mapped_column(Integer)
    sex: Mapped[str | None] = mapped_column(String(16))
    height_m: Mapped[float | None] = mapped_column(Float)
    mass_kg: Mapped[float | None] = mapped_column(Float)
    created_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)
    updated_at: Mapped[datetime | None] = mapped_column(DateTime, onupdate=utcnow)
    profiles: Mapped[list[Profile]] = relationship(
        back_populates="subject", cascade="all, delete-orphan", order_by="Profile.version"
    )
    regions: Mapped[list[Region]] = relationship(back_populates="subject", cascade="all, delete-orphan")

    @property
    def current_profile(self) -> Profile:
        """The current visit: the latest by date (then by version) of those not withdrawn."""
        active = [p for p in self.profiles if p.withdrawn_at is None] or self.profiles
        return max(active, key=lambda p: (p.visit_date, p.version))


class Profile(Base):
    """One version of a subject's muscle profile; an update adds a row, regions keep the version they used.

    A version is a visit: the profile measured on visit_date, with the regions computed for it and the
    recordings made at it."""

    __tablename__ = "profiles"
    __table_args__ = (UniqueConstraint("subject_id", "version", name="uq_profiles_subject_version"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    subject_id: Mapped[int] = mapped_column(ForeignKey("subjects.id", ondelete="CASCADE"), index=True)
    version: Mapped[int] = mapped_column(Integer)
    data: Mapped[dict[str, Any]]
    digest: Mapped[str] = mapped_column(String(64))
    visit_date: Mapped[date] = mapped_column(Date, default=lambda: utcnow().date())
    note: Mapped[str | None] = mapped_column(Text)
    created_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)
    withdrawn_at: Mapped[datetime | None] = mapped_column(DateTime)
    """A withdrawn visit (entered in error) stays stored and listed, out of readings, timelines and jobs."""
    withdrawn_reason: Mapped[str | None] = mapped_column(Text)
    subject: Mapped[Subject] = relationship(back_populates="profiles")


class Controller(Base):
    """A shipped controller (clinic_id NULL: every clinic's) or one a clinic trained (only that clinic's).

    A name is unique per owner (shipped names count as every clinic's); a train job reserves its name when it
    is queued (status "training", job_id) and the row becomes "ready" when the job stores the controller."""

    __tablename__ = "controllers"
    id: Mapped[int] = mapped_column(primary_key=True)
    clinic_id: Mapped[int | None] = mapped_column(ForeignKey("clinics.id", ondelete="CASCADE"), index=True)
    name: Mapped[str] = mapped_column(String(200))
    path: Mapped[str] = mapped_column(String(1000))
    sha256: Mapped[str] = mapped_column(String(64))
    metadata_json: Mapped[dict[str, Any]] = mapped_column("metadata", JSON, default=dict)
    shipped: Mapped[bool] = mapped_column(Boolean, default=False)
    status: Mapped[str] = mapped_column(String(16), default="ready", server_default="ready")
    job_id: Mapped[int | None] = mapped_column(ForeignKey("jobs.id", ondelete="SET NULL"))
    created_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)


# (owner, name) unique, shipped controllers (NULL owner) included: NULLs are distinct in a plain unique key.
Index("uq_controllers_owner_name", func.coalesce(Controller.clinic_id, 0), Controller.name, unique=True)


class Job(Base):
    __tablename__ = "jobs"
    __table_args__ = (UniqueConstraint("clinic_id", "idempotency_key", name="uq_jobs_clinic_idempotency_key"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    clinic_id: Mapped[int | None] = mapped_column(ForeignKey("clinics.id", ondelete="CASCADE"), index=True)
    subject_id: Mapped[int | None] = mapped_column(ForeignKey("subjects.id", ondelete="SET NULL"), index=True)
    kind: Mapped[str] = mapped_column(String(16))
    params: Mapped[dict[str, Any]]
    status: Mapped[str] = mapped_column(String(16), default="queued", index=True)
    priority: Mapped[int] = mapped_column(Integer, default=0)
    progress: Mapped[float] = mapped_column(Float, default=0.0)
    message: Mapped[str | None] = mapped_column(Text)
    eta_s: Mapped[float | None] = mapped_column(Float)
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    leased_by: Mapped[str | None] = mapped_column(String(200))
    lease_until: Mapped[datetime | None] = mapped_column(DateTime)
    heartbeat_at: Mapped[datetime | None] = mapped_column(DateTime)
    idempotency_key: Mapped[str | None] = mapped_column(String(200))
    result: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    error: Mapped[str | None] = mapped_column(Text)
    cancel_requested: Mapped[bool] = mapped_column(Boolean, default=False)
    created_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column(DateTime)
    finished_at: Mapped[datetime | None] = mapped_column(DateTime)
    updated_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow, onupdate=utcnow)


class Region(Base):
    """A computed balance region. clinic_id and subject_id are NULL for the healthy reference."""

    __tablename__ = "regions"
    id: Mapped[int] = mapped_column(primary_key=True)
    clinic_id: Mapped[int | None] = mapped_column(ForeignKey("clinics.id", ondelete="CASCADE"), index=True)
    subject_id: Mapped[int | None] = mapped_column(ForeignKey("subjects.id", ondelete="CASCADE"), index=True)
    profile_id: Mapped[int | None] = mapped_column(ForeignKey("profiles.id", ondelete="CASCADE"))
    controller_id: Mapped[int] = mapped_column(ForeignKey("controllers.id"))
    job_id: Mapped[int | None] = mapped_column(ForeignKey("jobs.id", ondelete="SET NULL"), unique=True)
    strategy: Mapped[str] = mapped_column(String(16))
    is_reference: Mapped[bool] = mapped_column(Boolean, default=False)
    polygons: Mapped[dict[str, Any]]
    figures: Mapped[dict[str, Any]]
    provenance: Mapped[dict[str, Any]]
    trials_csv: Mapped[str | None] = mapped_column(Text, deferred=True)  # up to MBs: loaded only when read
    created_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)
    subject: Mapped[Subject | None] = relationship(back_populates="regions")
    profile: Mapped[Profile | None] = relationship()
    controller: Mapped[Controller] = relationship()


AUDIT_RECORDS = ("subject", "visit", "recording", "region")
AUDIT_ACTIONS = ("created", "corrected", "withdrawn", "restored", "deleted")


class AuditEntry(Base):
    """One change to a clinical record: who, when, what changed (field -> [before, after]) and why.

    Rows are only ever added. subject_id is kept NULL after the subject is deleted; `changes` of that entry
    holds the label it had, so the trail still says whose record it was."""

    __tablename__ = "audit_entries"
    id: Mapped[int] = mapped_column(primary_key=True)
    clinic_id: Mapped[int] = mapped_column(ForeignKey("clinics.id", ondelete="CASCADE"), index=True)
    subject_id: Mapped[int | None] = mapped_column(ForeignKey("subjects.id", ondelete="SET NULL"), index=True)
    record_type: Mapped[str] = mapped_column(String(16))
    record_id: Mapped[int] = mapped_column(Integer)
    action: Mapped[str] = mapped_column(String(16))
    actor: Mapped[str] = mapped_column(String(320))
    actor_user_id: Mapped[int | None] = mapped_column(ForeignKey("users.id", ondelete="SET NULL"))
    changes: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    reason: Mapped[str | None] = mapped_column(Text)
    at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)


class RecordingWithdrawal(Base):
    """A recording withdrawn (the wrong file, the wrong subject): kept, out of the visit's margins and reports.
    Restoring it deletes this row; the audit trail keeps both."""

    __tablename__ = "recording_withdrawals"
    recording_id: Mapped[int] = mapped_column(ForeignKey("recordings.id", ondelete="CASCADE"), primary_key=True)
    clinic_id: Mapped[int] = mapped_column(ForeignKey("clinics.id", ondelete="CASCADE"), index=True)
    reason: Mapped[str] = mapped_column(Text)
    withdrawn_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)
