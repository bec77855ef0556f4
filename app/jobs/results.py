"""Storing what a finished job produced: a region row for region jobs, a controller for training jobs."""

from __future__ import annotations

from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.models import Controller, Job, Region


def store_region(session: Session, job: Job, produced: dict) -> dict:
    payload = produced["region"]
    params = job.params
    controller = session.scalar(select(Controller).where(Controller.name == params["controller"]))
    if controller is None:
        raise LookupError(f"controller {params['controller']!r} is no longer registered")
    region = Region(
        clinic_id=job.clinic_id,
        subject_id=job.subject_id if not params.get("reference") else None,
        profile_id=params.get("profile_id"),
        controller_id=controller.id,
        job_id=job.id,
        strategy=payload["strategy"],
        is_reference=bool(params.get("reference")),
        polygons=payload["polygons"],
        figures=payload["figures"],
        provenance=payload["provenance"],
        trials_csv=produced.get("trials_csv"),
    )
    session.add(region)
    session.flush()
    return {"region_id": region.id, "region": f"/api/v1/regions/{region.id}", "figures": payload["figures"]}


def store_trained_controller(session: Session, produced: dict) -> dict:
    from app.controllers import upsert_controller

    controller = upsert_controller(session, Path(produced["controller_dir"]), shipped=False)
    return {"controller": controller.name, "sha256": controller.sha256, "metadata": produced["metadata"]}


def store_outcome(session: Session, job: Job, produced: dict) -> dict:
    """The job's result JSON, after writing anything it produced."""
    if job.kind == "region":
        return store_region(session, job, produced)
    if job.kind == "train":
        return store_trained_controller(session, produced)
    return produced
