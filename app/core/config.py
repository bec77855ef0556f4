"""Service settings, read from the environment (prefix BALANCE_) or a .env file."""

from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from engine.cluster import ClusterError, RayCluster

DEFAULT_CONTROLLER = "method1"
"""The shipped controller that jobs and pages use unless told otherwise; its healthy region is the reference."""
SUBJECT_CONTROLLER = "human_lqr"
"""The controller a subject's region and evaluate jobs run unless they name another (DEFAULT_CONTROLLER where
it is not installed): the human model's classical controller (the LQR with a state predictor for the latency),
which drives the subject's own body with gains rebuilt for it. The learned profile-conditioned controller of
the human model, trained/clinic, is held to it and available by name; it is not the default because its region
falls short of this one's for bodies it was not trained on (0.69 of it for a 1.62 m, 64 kg woman:
docs/clinic-controller.md). The paper model's conditioned controller is trained/adaptive."""


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="BALANCE_", env_file=".env", extra="ignore")

    data_dir: Path = Field(Path("./data"), description="database, imported references and trained controllers")
    database_url: str | None = Field(None, description="SQLAlchemy URL; default sqlite:///<data_dir>/balance.db")
    trained_dir: Path = Field(Path("./trained"), description="shipped controllers: <trained_dir>/<name>/controller.pt")
    workers: int = Field(1, ge=0, le=64, description="worker processes started by `balance serve`")
    sim_workers: int = Field(1, ge=1, le=64, description="simulation processes per job (default for job params)")
    max_states_per_request: int = Field(100_000, ge=1, le=10_000_000)
    max_body_bytes: int = Field(16 * 1024 * 1024, ge=1024, description="larger request bodies are rejected (422)")
    max_json_body_bytes: int = Field(
        256 * 1024,
        ge=1024,
        description="larger request bodies are rejected (422) on every route but the uploads (recordings, margins), "
        "which take up to max_body_bytes",
    )
    parser_processes: int = Field(2, ge=1, le=64, description="child processes that read uploaded files")
    parser_memory_mb: int = Field(
        1024, ge=64, le=1 << 20, description="memory a file reader may take beyond its imports (MiB); more: 422"
    )
    parser_cpu_seconds: int = Field(15, ge=1, le=3600, description="CPU time reading one file may take; more: 422")
    parser_timeout_seconds: float = Field(
        20.0, gt=0, le=3600, description="wall-clock time reading one file may take; more: 422"
    )
    lease_seconds: float = Field(30.0, gt=0, description="a running job whose worker is silent this long is reaped")
    heartbeat_seconds: float = Field(1.0, gt=0, description="how often a worker writes progress and renews its lease")
    poll_seconds: float = Field(0.5, gt=0, description="how often an idle worker looks for queued jobs")
    cancel_grace_seconds: float = Field(5.0, ge=0, description="after a cancel, wait this long before terminating")
    max_attempts: int = Field(
        3, ge=1, le=100, description="runs of a job (the first, and re-runs after its worker or its process died)"
    )
    supervise_seconds: float = Field(
        1.0, gt=0, le=60, description="how often `balance serve` checks its workers (a dead one is replaced)"
    )
    db_retry_max_seconds: float = Field(
        30.0, gt=0, le=600, description="longest pause of a worker between retries while the database fails"
    )
    session_seconds: int = Field(12 * 3600, ge=60, le=30 * 86400, description="a dashboard login lasts this long")
    end_older_sessions: bool = Field(
        True, description="a dashboard login ends the user's older sessions (false: each lasts its own time)"
    )
    auth_max_failures: int = Field(
        10,
        ge=1,
        le=100_000,
        description="failed authentications (API keys, logins) per client address, and per key prefix, within "
        "auth_failure_window_seconds; beyond them, 429 with Retry-After",
    )
    auth_failure_window_seconds: float = Field(60.0, gt=0, le=86_400, description="the window of auth_max_failures (s)")
    job_stall_seconds: float = Field(
        900.0,
        ge=0,
        le=7 * 86_400,
        description="a running job that reports no progress this long is killed and re-queued (an attempt); 0: never",
    )
    worker_stall_seconds: float = Field(
        120.0,
        ge=0,
        le=86_400,
        description="a worker of `balance serve` silent this long while the database takes writes is killed and "
        "replaced (its job re-queued); 0: never. Keep it above db_retry_max_seconds",
    )
    # Per-clinic quotas: a job beyond them is a 422 naming the field and the allowed range (the queue one: 429).
    max_active_jobs: int = Field(
        20, ge=1, le=100_000, description="queued and running jobs a clinic may have at once (more: 429)"
    )
    max_trials: int = Field(20_000, ge=10, le=100_000, description="trials of one region or evaluate job")
    max_sim_workers: int = Field(
        default_factory=lambda: os.cpu_count() or 1,
        ge=1,
        le=64,
        description="simulation processes one job may ask for (default: the machine's CPU count)",
    )
    max_train_iterations: int = Field(5000, ge=1, le=10**6, description="PPO iterations of one train job")
    max_train_envs: int = Field(
        64, ge=1, le=65_536, description="environments of one train job (envs_per_worker x sim_workers)"
    )
    max_train_pretrain_transitions: int = Field(
        100_000, ge=1, le=10**7, description="MCN pre-training transitions of one train job"
    )
    lookup_cache_seconds: float = Field(
        5.0,
        ge=0,
        le=300,
        description="API keys and region rows are remembered this long (0: never); a revoked key "
        "or a deleted region stops answering within it",
    )
    job_niceness: int = Field(
        10, ge=0, le=19, description="nice value of job processes, so that API requests go before simulation"
    )
    host: str = "127.0.0.1"
    port: int = Field(8000, ge=1, le=65535)
    report_clinic_name: str | None = Field(
        None, max_length=200, description="the clinic's name at the head of its reports (default: its account's name)"
    )
    report_clinic_address: str | None = Field(
        None, max_length=1000, description="the clinic's address on its reports; lines separated by ';' or newlines"
    )
    report_font_dirs: str | None = Field(
        None,
        description="extra folders (separated by ':') searched first for the reports' Unicode fonts (DejaVu Sans, "
        "WenQuanYi Micro Hei or Noto Sans CJK)",
    )
    ray_address: str | None = Field(
        None,
        description="run the trials of region and evaluate jobs, and the rollouts of train jobs, on this Ray "
        "cluster (HOST:PORT of the head, 'auto' or ray://HOST:PORT); unset: in local processes",
    )
    ray_workers: int | None = Field(
        None, ge=1, le=100_000, description="Ray tasks per run of trials (default: the cluster's CPUs)"
    )

    @field_validator("ray_address")
    @classmethod
    def _ray_address(cls, value: str | None) -> str | None:
        if value:
            try:
                RayCluster(value, source="BALANCE_RAY_ADDRESS (--ray)")
            except ClusterError as e:
                raise ValueError(str(e)) from None
        return value or None

    def ray_cluster(self) -> RayCluster | None:
        """The cluster jobs run on, or None (local processes)."""
        if not self.ray_address:
            return None
        return RayCluster(self.ray_address, self.ray_workers, source="BALANCE_RAY_ADDRESS (--ray)")

    def resolved_database_url(self) -> str:
        if self.database_url:
            return self.database_url
        return f"sqlite:///{(self.data_dir / 'balance.db').resolve()}"


@lru_cache
def get_settings() -> Settings:
    return Settings()
