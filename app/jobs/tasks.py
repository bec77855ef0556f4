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


def run_region(params: RegionJobParams, progress: Progress) -> dict:
    """compute_region; returns the region payload and its trials as CSV text (no figure: the service draws
    its own from the stored region)."""
    verify_pinned(params)
    from app.services import margin_grids
    from engine.region.run import compute_region, trials_csv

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
    )
    progress(0.96, "writing trials")
    csv_text = trials_csv(result["trials"])
    progress(0.97, "building the margin grid")
    region = result["json"]
    grid = margin_grids.build(region["polygons"]["br"], region["figures"]["omega_per_s"])
    return {"region": region, "trials_csv": csv_text, "margin_grid": margin_grids.encode(grid)}


def run_evaluate(params: EvaluateJobParams, progress: Progress) -> dict:
    verify_pinned(params)
    from engine.trials.evaluate import evaluate

    progress(0.0, f"evaluating {params.trials} trials")
    muscles = params.profile.patient_muscles()

    def trials_ended(done: int, total: int) -> None:
        progress(0.99 * done / total, f"{done}/{total} trials")

    evaluation = evaluate(params.controller_path, params.trials, params.seed, params.sim_workers, muscles, trials_ended)
    return {"evaluation": evaluation}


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
