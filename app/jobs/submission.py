"""Turning a validated job request into self-contained queue params (profile and controller pinned)."""

from __future__ import annotations

from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.api.errors import validation_error
from app.core.config import Settings
from app.models import Controller
from app.schemas import EvaluateJobCreate, RegionJobCreate, TrainJobCreate
from app.subjects import get_subject


class MissingSubjectError(LookupError):
    pass


def _controller(session: Session, name: str) -> Controller:
    row = session.scalar(select(Controller).where(Controller.name == name))
    if row is None:
        names = ", ".join(session.scalars(select(Controller.name).order_by(Controller.name)))
        raise validation_error("controller", f"controller: unknown controller {name!r}", f"one of: {names}")
    return row


def job_params(
    session: Session, settings: Settings, clinic_id: int, body: RegionJobCreate | EvaluateJobCreate | TrainJobCreate
) -> tuple[dict, int | None]:
    """(params, subject_id); raises MissingSubjectError for a subject outside the clinic, 422 for a bad controller."""
    sim_workers = body.sim_workers or settings.sim_workers
    if isinstance(body, TrainJobCreate):
        if session.scalar(select(Controller).where(Controller.name == body.name)) is not None:
            raise validation_error("name", f"name: a controller named {body.name!r} exists", "an unused name")
        params = body.model_dump(exclude={"idempotency_key", "sim_workers"})
        out = Path(settings.data_dir).resolve() / "controllers" / body.name
        return {**params, "sim_workers": sim_workers, "out_dir": str(out)}, None
    controller = _controller(session, body.controller)
    params = body.model_dump(exclude={"idempotency_key", "sim_workers"})
    params.update(sim_workers=sim_workers, controller_path=controller.path, controller_sha256=controller.sha256)
    subject_id = body.subject_id
    if subject_id is not None:
        subject = get_subject(session, clinic_id, subject_id)
        if subject is None:
            raise MissingSubjectError(subject_id)
        profile = subject.current_profile
        params.update(profile=profile.data, profile_id=profile.id, profile_version=profile.version)
    return params, subject_id
