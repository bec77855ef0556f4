"""Clinics, users (with a role) and their API keys: create, find the caller, list, revoke."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime

from sqlalchemy import delete, select
from sqlalchemy.orm import Session

from app.core.security import PREFIX_SHOWN, hash_api_key, new_api_key
from app.models.service import DashboardSession
from app.models.tables import ROLES, ApiKey, Clinic, User, utcnow


@dataclass(frozen=True)
class Caller:
    """Who a request comes from: the clinic, the user and role, the key it used."""

    clinic: Clinic
    user_id: int
    email: str
    role: str
    api_key_id: int

    @property
    def is_admin(self) -> bool:
        return self.role == "admin"


def create_user(session: Session, clinic_name: str, email: str, role: str = "clinician") -> tuple[User, str]:
    """Create the clinic if new, the user, and a key; returns (user, key). The key is not stored.

    An existing user keeps the role it has unless `role` is "admin" (a new key never lowers a role)."""
    if role not in ROLES:
        raise ValueError(f"unknown role {role!r}: one of {', '.join(ROLES)}")
    clinic = session.scalar(select(Clinic).where(Clinic.name == clinic_name))
    if clinic is None:
        clinic = Clinic(name=clinic_name)
        session.add(clinic)
        session.flush()
    user = session.scalar(select(User).where(User.email == email))
    if user is None:
        user = User(clinic_id=clinic.id, email=email, role=role)
        session.add(user)
        session.flush()
    elif user.clinic_id != clinic.id:
        raise ValueError(f"{email} already belongs to another clinic")
    elif role == "admin":
        user.role = role
    key = new_api_key()
    session.add(ApiKey(user_id=user.id, prefix=key[:PREFIX_SHOWN], key_sha256=hash_api_key(key)))
    session.flush()
    return user, key


def caller_for_key(session: Session, key: str) -> Caller | None:
    """The caller of an unrevoked key, or None."""
    row = session.execute(
        select(Clinic, User, ApiKey)
        .join(User, User.clinic_id == Clinic.id)
        .join(ApiKey, ApiKey.user_id == User.id)
        .where(ApiKey.key_sha256 == hash_api_key(key), ApiKey.revoked_at.is_(None))
    ).first()
    if row is None:
        return None
    clinic, user, api_key = row
    return Caller(clinic, user.id, user.email, user.role, api_key.id)


def clinic_for_key(session: Session, key: str) -> Clinic | None:
    caller = caller_for_key(session, key)
    return caller.clinic if caller is not None else None


@dataclass(frozen=True)
class KeyListing:
    id: int
    prefix: str
    clinic: str
    email: str
    role: str
    created_at: datetime
    revoked_at: datetime | None


def list_keys(session: Session, clinic_id: int | None = None, include_revoked: bool = True) -> list[KeyListing]:
    """Every key (of one clinic, if given), oldest first: the prefix identifies it, never the key itself."""
    query = (
        select(ApiKey, User, Clinic)
        .join(User, ApiKey.user_id == User.id)
        .join(Clinic, User.clinic_id == Clinic.id)
        .order_by(ApiKey.id)
    )
    if clinic_id is not None:
        query = query.where(Clinic.id == clinic_id)
    if not include_revoked:
        query = query.where(ApiKey.revoked_at.is_(None))
    return [
        KeyListing(k.id, k.prefix, c.name, u.email, u.role, k.created_at, k.revoked_at)
        for k, u, c in session.execute(query)
    ]


def _revoke_rows(session: Session, rows: list[ApiKey]) -> list[int]:
    now = utcnow()
    revoked = []
    for api_key in rows:
        if api_key.revoked_at is None:
            api_key.revoked_at = now
            revoked.append(api_key.id)
    if revoked:  # the dashboard sessions opened with them end with them
        session.execute(delete(DashboardSession).where(DashboardSession.api_key_id.in_(revoked)))
    session.flush()
    return revoked


def revoke(session: Session, key: str) -> bool:
    """Revoke a key given in full; False when it is unknown."""
    api_key = session.scalar(select(ApiKey).where(ApiKey.key_sha256 == hash_api_key(key)))
    if api_key is None:
        return False
    _revoke_rows(session, [api_key])
    return True


def revoke_key_id(session: Session, key_id: int, clinic_id: int | None = None) -> bool | None:
    """Revoke the key with this id (of this clinic, if given): True if revoked now, False if it already was,
    None if there is no such key."""
    query = select(ApiKey).where(ApiKey.id == key_id)
    if clinic_id is not None:
        query = query.join(User, ApiKey.user_id == User.id).where(User.clinic_id == clinic_id)
    api_key = session.scalar(query)
    if api_key is None:
        return None
    return bool(_revoke_rows(session, [api_key]))


def revoke_user_keys(session: Session, email: str) -> list[int] | None:
    """Revoke every key of the user; the ids revoked now, or None if there is no such user."""
    user = session.scalar(select(User).where(User.email == email))
    if user is None:
        return None
    return _revoke_rows(session, list(session.scalars(select(ApiKey).where(ApiKey.user_id == user.id))))
