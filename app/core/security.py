"""API keys: random, shown once, stored as SHA-256. Failed authentications, limited per client address and key
prefix (FailedAuthLimiter), and the request they come from (RequestContext), which the API layer sets."""

from __future__ import annotations

import hashlib
import math
import secrets
import threading
import time
from collections import OrderedDict, deque
from collections.abc import Callable, Hashable
from contextvars import ContextVar
from dataclasses import dataclass
from typing import Any

KEY_PREFIX = "bk_"
PREFIX_SHOWN = 10


def new_api_key() -> str:
    return KEY_PREFIX + secrets.token_urlsafe(32)


def hash_api_key(key: str) -> str:
    return hashlib.sha256(key.encode()).hexdigest()


def shown_prefix(key: str) -> str:
    """The part of a presented key that may be logged: its first PREFIX_SHOWN characters, printable only."""
    return "".join(c if c.isprintable() and c != " " else "?" for c in key[:PREFIX_SHOWN])


class FailedAuthLimiter:
    """At most `max_failures` failed authentications per client address, and per key prefix, within
    `window_s` seconds; beyond them every attempt of that address or prefix is refused until the oldest
    failure leaves the window. Bounded memory: the `size` most recently failing addresses and prefixes."""

    def __init__(
        self, max_failures: int, window_s: float, size: int = 10_000, clock: Callable[[], float] = time.monotonic
    ):
        self.max_failures, self.window_s, self.size, self._clock = max_failures, window_s, size, clock
        self._failures: OrderedDict[Hashable, deque[float]] = OrderedDict()
        self._lock = threading.Lock()

    def _recent(self, key: Hashable, now: float) -> deque[float] | None:
        times = self._failures.get(key)
        if times is None:
            return None
        while times and times[0] <= now - self.window_s:
            times.popleft()
        if not times:
            del self._failures[key]
            return None
        return times

    def retry_after(self, client: str, prefix: str) -> int | None:
        """Seconds until an attempt of this client with a key of this prefix may be tried, or None (now)."""
        now = self._clock()
        waits = []
        with self._lock:
            for key in (("client", client), ("prefix", prefix)):
                times = self._recent(key, now)
                if times is not None and len(times) >= self.max_failures:
                    waits.append(times[-self.max_failures] + self.window_s - now)
        return max(1, math.ceil(max(waits))) if waits else None

    def failed(self, client: str, prefix: str) -> int:
        """Count a failure: the client's failures within the window, this one included."""
        now = self._clock()
        with self._lock:
            counts = []
            for key in (("client", client), ("prefix", prefix)):
                times = self._recent(key, now) or self._failures.setdefault(key, deque())
                times.append(now)
                self._failures.move_to_end(key)
                counts.append(len(times))
            while len(self._failures) > self.size:
                self._failures.popitem(last=False)
        return counts[0]


@dataclass(frozen=True)
class RequestContext:
    """What a service function needs to know of the HTTP request it serves: the client's address, the app's
    limiter of failed authentications, its settings and lookup cache."""

    client: str
    limiter: FailedAuthLimiter
    settings: Any
    lookups: Any


REQUEST: ContextVar[RequestContext | None] = ContextVar("balance_request", default=None)


def request_context() -> RequestContext | None:
    """The request being served (set by the API's dependencies), or None outside one."""
    return REQUEST.get()
