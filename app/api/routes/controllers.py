"""/api/v1/controllers: the shipped and trained controllers regions can be computed with."""

from __future__ import annotations

from fastapi import APIRouter
from sqlalchemy import select

from app.api.deps import ClinicDep, DbDep, not_found
from app.models import Controller
from app.schemas import ControllerPublic

router = APIRouter(prefix="/controllers", tags=["controllers"])


def controller_public(row: Controller) -> ControllerPublic:
    return ControllerPublic(
        id=row.id,
        name=row.name,
        sha256=row.sha256,
        shipped=row.shipped,
        metadata=row.metadata_json or {},
        created_at=row.created_at,
    )


@router.get("", response_model=list[ControllerPublic])
def list_controllers(clinic: ClinicDep, db: DbDep) -> list[ControllerPublic]:
    with db.read() as session:
        return [controller_public(c) for c in session.scalars(select(Controller).order_by(Controller.name))]


@router.get("/{name}", response_model=ControllerPublic)
def read_controller(name: str, clinic: ClinicDep, db: DbDep) -> ControllerPublic:
    with db.read() as session:
        row = session.scalar(select(Controller).where(Controller.name == name))
        if row is None:
            raise not_found("controller", name)
        return controller_public(row)
