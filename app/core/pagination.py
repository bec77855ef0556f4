"""One page of a query: its rows as public bodies, and how many rows the whole query has."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

from sqlalchemy import Select, func, select
from sqlalchemy.orm import Session

from app.models.schemas import Page

T = TypeVar("T")
PAGE_LIMIT_MAX = 500
PAGE_OFFSET_MAX = 10**9


@dataclass(frozen=True)
class PageRequest:
    limit: int = 50
    offset: int = 0


def paginate(session: Session, query: Select, page: PageRequest, public: Callable[[Any], T]) -> Page[T]:
    total = session.scalar(select(func.count()).select_from(query.order_by(None).subquery())) or 0
    rows = session.scalars(query.limit(page.limit).offset(page.offset)).all()
    return Page(items=[public(row) for row in rows], total=total, limit=page.limit, offset=page.offset)
