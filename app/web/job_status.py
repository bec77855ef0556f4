"""A job's state in one line for the dashboard ("queued", "running 40%, about 12 s left (batch 2)"), the same
when the page is drawn and each time it polls /jobs/{id}/status."""

from __future__ import annotations

from typing import Any


def job_line(status: str, progress: float, eta_s: float | None, message: str | None, error: str | None) -> str:
    """The status said once: a percentage and the time left only while running, and the job's message only
    where it adds to the status (a queued job's message is "queued"; a cancelled one's may be "cancelled
    (lease lost)", which is then the line). A failure is said with the first line of its error, which is more
    than its message ("failed", or "failed: " and the error's start)."""
    first_error = (error or "").strip().split("\n", 1)[0]
    if status == "failed" and first_error:
        return f"failed: {first_error}"
    said = (message or "").strip()
    repeats = said.lower().startswith(status.lower())
    if status == "running":
        line = f"running {round(100 * progress)}%"
        if eta_s is not None:
            line += f", about {round(eta_s)} s left"
    else:
        line = said if repeats else status
    if said and not repeats:
        line += f" ({said})"
    return line


def job_view(job: Any) -> dict[str, Any]:
    """What the page shows of a job row (app.models.tables.Job): its id, status, progress and line."""
    line = job_line(job.status, job.progress, job.eta_s, job.message, job.error)
    return {"id": job.id, "status": job.status, "progress": job.progress, "line": line}
