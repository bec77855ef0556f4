"""What each job kind does, as plain functions of (params, progress). They run in a spawned child process.

`progress(fraction, message)` raises `Cancelled` once a cancel was requested, so a task that reports
progress stops at its next report; one that does not is terminated by the worker after a grace period.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from app.jobs.schemas import EvaluateJobParams, PinnedSimulation, RegionJobParams, TrainJobParams, parse_job_params

Progress = Callable[[float, str], None]


class Cancelled(Exception):  # noqa: N818 (a state, not an error)
    pass


class ControllerChanged(Exception):  # noqa: N818 (reads as the reason a job failed)
    """The controller's file is not the one whose hash was pinned when the job was queued."""


def verify_pinned(params: PinnedSimulation) -> None:
    """The job runs the controller it was queued with, or not at all."""
    from engine.provenance import controller_hash

    try:
        found = controller_hash(params.controller_path)
    except OSError:
        raise ControllerChanged(f"controller {params.controller!r} is missing since the job was queued") from None
    if found != params.controller_sha256:
        raise ControllerChanged(
            f"controller {params.controller!r} changed since the job was queued "
            f"(sha256 {found[:12]}..., queued with {params.controller_sha256[:12]}...)"
        )


def job_body(params: PinnedSimulation) -> tuple[Any, dict]:
    """The body a region or evaluate job runs (a Body, or None: the controller's own) and what its provenance
    says of it: a controller of the human model takes the subject's recorded height, mass and sex, the
    missing ones (and a sex the norms do not have) from its own body; one of the paper model ignores them."""
    from engine.control.controller import load_controller
    from engine.sim.config import driven_model
    from engine.sim.human.subject import subject_body

    config = load_controller(params.controller_path).env_config
    recorded = params.subject_body.model_dump() if params.subject_body is not None else None
    if driven_model(config) == "paper":
        note = "not used: the controller drives the paper model" if recorded else "the paper model's"
        return None, {"body_source": note, "subject_body": recorded}
    if recorded is None:
        return None, {"body_source": "the controller's own (no subject)", "subject_body": None}
    sex = recorded["sex"] if recorded["sex"] in ("female", "male") else None
    body, missing = subject_body(recorded["height_m"], recorded["mass_kg"], sex, config.body)
    return body, {"body_source": "the subject's", "subject_body": recorded, "body_defaults": missing}


def run_region(params: RegionJobParams, progress: Progress) -> dict:
    """compute_region; returns the region payload and its trials as CSV text (no figure: the service draws
    its own from the stored region)."""
    verify_pinned(params)
    from app.services import margin_grids
    from engine.region.run import compute_region, trials_csv

    body, body_provenance = job_body(params)
    progress(0.0, f"simulating ({params.strategy})")
    result = compute_region(
        params.controller_path,
        params.trials,
        params.seed,
        params.profile,
        params.strategy,
        workers=params.sim_workers,
        adaptive=params.adaptive_config(),
        progress=lambda fraction, message: progress(0.95 * fraction, message),
        body=body,
    )
    progress(0.96, "writing trials")
    csv_text = trials_csv(result["trials"])
    progress(0.97, "building the margin grid")
    region = result["json"]
    region["provenance"] |= body_provenance
    grid = margin_grids.build(region["polygons"]["br"], region["figures"]["omega_per_s"])
    return {"region": region, "trials_csv": csv_text, "margin_grid": margin_grids.encode(grid)}


def run_evaluate(params: EvaluateJobParams, progress: Progress) -> dict:
    verify_pinned(params)
    from engine.trials.evaluate import evaluate

    body, body_provenance = job_body(params)
    progress(0.0, f"evaluating {params.trials} trials")

    def trials_ended(done: int, total: int) -> None:
        progress(0.99 * done / total, f"{done}/{total} trials")

    evaluation = evaluate(
        params.controller_path,
        params.trials,
        params.seed,
        params.sim_workers,
        progress=trials_ended,
        profile=params.profile,
        body=body,
    )
    return {"evaluation": evaluation | body_provenance}


def run_train(params: TrainJobParams, progress: Progress) -> dict:
    from engine.learn.train import train

    out = Path(params.out_dir)
    lines = 0

    def log(message: object) -> None:
        nonlocal lines
        lines += 1
        progress(min(0.99, lines / max(params.iterations, 1)), str(message)[:500])

    progress(0.0, "training")
    metadata = train(out, params.config(), resume=(out / "checkpoint.pt").exists(), log=log)
    return {"controller_dir": str(out), "metadata": metadata}


TASKS: dict[str, Callable[[Any, Progress], dict]] = {
    "region": run_region,
    "evaluate": run_evaluate,
    "train": run_train,
}


def run_task(kind: str, stored_params: dict, progress: Progress) -> dict:
    """Run a job of this kind on its stored parameters (read here, so that bad ones fail the job)."""
    return TASKS[kind](parse_job_params(kind, stored_params), progress)
