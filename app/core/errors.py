"""What the service's own modules raise about a request; app/api/errors.py answers them (422, 404)."""

from __future__ import annotations


class InputError(ValueError):
    """Input that only the service can judge (a CSV's rows, an unknown controller, a limit set at run time).

    `field` is the dotted name the client sent it under; `allowed`, where there is one, the values it takes.
    """

    def __init__(self, field: str, message: str, allowed: str | None = None):
        super().__init__(f"{field}: {message}")
        self.field, self.message, self.allowed = field, message, allowed


class NotFoundError(LookupError):
    """A row that does not exist, or that belongs to another clinic (the two look the same from outside)."""

    def __init__(self, what: str, key: object):
        super().__init__(f"{what} {key} not found")


class QuotaError(InputError):
    """A request the clinic's quota refuses now (too many unfinished jobs): 429, naming the limit."""
