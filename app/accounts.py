"""Clinics, users and their API keys."""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.models import ApiKey, Clinic, User, utcnow
from app.security import PREFIX_SHOWN, hash_api_key, new_api_key


def create_user(session: Session, clinic_name: str, email: str) -> tuple[User, str]:
    """Create the clinic if new, the user, and a key; returns (user, key). The key is not stored."""
    clinic = session.scalar(select(Clinic).where(Clinic.name == clinic_name))
    if clinic is None:
        clinic = Clinic(name=clinic_name)
        session.add(clinic)
        session.flush()
    user = session.scalar(select(User).where(User.email == email))
    if user is None:
        user = User(clinic_id=clinic.id, email=email)
        session.add(user)
        session.flush()
    elif user.clinic_id != clinic.id:
        raise ValueError(f"{email} already belongs to another clinic")
    key = new_api_key()
    session.add(ApiKey(user_id=user.id, prefix=key[:PREFIX_SHOWN], key_sha256=hash_api_key(key)))
    session.flush()
    return user, key


def clinic_for_key(session: Session, key: str) -> Clinic | None:
    row = session.execute(
        select(Clinic)
        .join(User, User.clinic_id == Clinic.id)
        .join(ApiKey, ApiKey.user_id == User.id)
        .where(ApiKey.key_sha256 == hash_api_key(key), ApiKey.revoked_at.is_(None))
    ).first()
    return row[0] if row else None


def revoke(session: Session, key: str) -> bool:
    api_key = session.scalar(select(ApiKey).where(ApiKey.key_sha256 == hash_api_key(key)))
    if api_key is None:
        return False
    api_key.revoked_at = utcnow()
    return True
