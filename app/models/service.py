"""Tables of the service's own machinery (a module of their own: app/models.py is shared; migrations/env.py
imports this one too): dashboard login sessions, live workers, and the margin grids stored with regions."""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import DateTime, Float, ForeignKey, Integer, LargeBinary, String
from sqlalchemy.orm import Mapped, mapped_column

from app.models.tables import Base, utcnow


class DashboardSession(Base):
    """A dashboard login: the cookie holds a random token, the row its SHA-256 and the form token (CSRF).

    It ends at expires_at, on logout (the row is deleted), or when the API key it was opened with is revoked."""

    __tablename__ = "dashboard_sessions"
    id: Mapped[int] = mapped_column(primary_key=True)
    token_sha256: Mapped[str] = mapped_column(String(64), unique=True)
    csrf_token: Mapped[str] = mapped_column(String(64))
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id", ondelete="CASCADE"), index=True)
    api_key_id: Mapped[int] = mapped_column(ForeignKey("api_keys.id", ondelete="CASCADE"), index=True)
    created_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)
    expires_at: Mapped[datetime] = mapped_column(DateTime)


class WorkerRecord(Base):
    """A worker process that said it is alive at seen_at (every heartbeat); job_id: what it runs, if anything."""

    __tablename__ = "workers"
    id: Mapped[str] = mapped_column(String(200), primary_key=True)
    host: Mapped[str] = mapped_column(String(200))
    pid: Mapped[int] = mapped_column(Integer)
    job_id: Mapped[int | None] = mapped_column(Integer)
    started_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)
    seen_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)


class MarginGrid(Base):
    """A region's signed-distance grid (engine.region.margins.RegionMargin), built when the region is stored,
    so that its first margin request is as fast as the rest. grid: float64, C order, shape (nx, ny)."""

    __tablename__ = "margin_grids"
    region_id: Mapped[int] = mapped_column(ForeignKey("regions.id", ondelete="CASCADE"), primary_key=True)
    omega: Mapped[float] = mapped_column(Float)
    origin_x: Mapped[float] = mapped_column(Float)
    origin_y: Mapped[float] = mapped_column(Float)
    cell: Mapped[float] = mapped_column(Float)
    nx: Mapped[int] = mapped_column(Integer)
    ny: Mapped[int] = mapped_column(Integer)
    grid: Mapped[bytes] = mapped_column(LargeBinary)
    created_at: Mapped[datetime] = mapped_column(DateTime, default=utcnow)
