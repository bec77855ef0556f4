"""Storing what a finished job produced: a region row for region jobs, a controller for training jobs."""

from __future__ import annotations

from pathlib import Path

from sqlalchemy.orm import Session

from app.jobs import queue
from app.jobs.schemas import RegionJobParams, TrainJobParams, parse_job_params
from app.models.tables import Controller, Job, Region
from app.services import margin_grids
from app.services import regions as views
from app.services.controllers import controller_named, register_trained
from engine.sim.profiles import MuscleProfile

MATCHED_REFERENCE_PRIORITY = 0  # in turn with the clinics' jobs (the shipped reference's import job is -1)


class JobOutcomeError(Exception):
    """What a job produced cannot be stored; `message` says why, for the client."""

    def __init__(self, message: str):
        super().__init__(message)
        self.message = message


def _controller(session: Session, job: Job, params: RegionJobParams) -> Controller:
    controller = session.get(Controller, params.controller_id) if params.controller_id is not None else None
    if controller is None and params.controller_id is None:  # queued before controllers had owners
        controller = controller_named(session, params.controller, job.clinic_id)
    if controller is None:
        raise JobOutcomeError(f"controller {params.controller!r} is no longer registered")
    return controller


def job_provenance(computed: dict, controller: Controller, params: RegionJobParams) -> dict:
    """The engine's provenance with the service's names for what it used: the controller by name (the engine
    gives its server path) and how the job chose it, and the subject's profile version."""
    return computed | {
        "controller": controller.name,
        "controller_choice": params.controller_choice,
        "profile_version": params.profile_version,
    }


def store_region(session: Session, job: Job, params: RegionJobParams, produced: dict) -> dict:
    payload = produced["region"]
    controller = _controller(session, job, params)
    current = session.get(Job, job.id)
    if params.subject_id is not None and (current is None or current.subject_id is None):
        raise JobOutcomeError("its subject was deleted while the job ran: nothing stored")
    region = Region(
        clinic_id=job.clinic_id,
        subject_id=None if params.reference else job.subject_id,
        profile_id=params.profile_id,
        controller_id=controller.id,
        job_id=job.id,
        strategy=payload["strategy"],
        is_reference=params.reference,
        polygons=payload["polygons"],
        figures=payload["figures"],
        provenance=job_provenance(payload["provenance"], controller, params),
        trials_csv=produced.get("trials_csv"),
    )
    session.add(region)
    session.flush()
    if produced.get("margin_grid") is not None:
        margin_grids.store(session, region.id, produced["margin_grid"])
    queue_matched_reference(session, region, params)
    return {"region_id": region.id, "region": f"/api/v1/regions/{region.id}", "figures": payload["figures"]}


def store_trained_controller(session: Session, job: Job, params: TrainJobParams, produced: dict) -> dict:
    """The controller the job wrote into its own directory, under the name it reserved."""
    directory = Path(produced["controller_dir"])
    controller = register_trained(session, job.id, job.clinic_id, params.name, directory)
    return {"controller": controller.name, "sha256": controller.sha256, "metadata": produced["metadata"]}


def store_outcome(session: Session, job: Job, produced: dict) -> dict:
    """The job's result JSON, after writing anything it produced."""
    params = parse_job_params(job.kind, job.params)
    if isinstance(params, RegionJobParams):
        return store_region(session, job, params, produced)
    if isinstance(params, TrainJobParams):
        return store_trained_controller(session, job, params, produced)
    return produced


def queue_matched_reference(session: Session, region: Region, params: RegionJobParams) -> Job | None:
    """Queue the healthy region sampled like this one (same controller, strategy, trials, seed), unless it
    exists or is queued already; its summary is read against it."""
    if region.is_reference or views.matched_reference(session, region) is not None:
        return None
    if views.pending_matched_reference(session, region) is not None:
        return None
    healthy = params.model_copy(
        update={
            "reference": True,
            "subject_id": None,
            "profile": MuscleProfile(),
            "profile_id": None,
            "profile_version": None,
        }
    )
    # A clinic's own controller's reference is the clinic's (its region, its job); a shipped one's everyone's.
    owner = region.controller.clinic_id
    job, _ = queue.submit(session, owner, healthy, priority=MATCHED_REFERENCE_PRIORITY)
    # Set after submit, which would otherwise return an earlier (finished or failed) job of that key.
    job.idempotency_key = views.matched_reference_key(region)
    return job
