"""A small thread-safe cache with expiry for the per-request lookups (API key -> clinic, region rows).

Every API request needs the caller's clinic and most need a region row; both change rarely (a revoked key,
a deleted region) and a read of them costs about as much as the rest of a margin request. Entries live
`ttl` seconds, so a change made elsewhere (the CLI, another process) takes effect within that time.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from collections.abc import Hashable
from typing import Any


class LookupCache:
    def __init__(self, ttl: float, size: int = 4096, clock=time.monotonic):
        self.ttl, self.size, self._clock = ttl, size, clock
        self._items: OrderedDict[Hashable, tuple[float, Any]] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: Hashable) -> Any | None:
        """The stored value, or None when absent or expired."""
        with self._lock:
            item = self._items.get(key)
            if item is None:
                return None
            if item[0] <= self._clock():
                del self._items[key]
                return None
            self._items.move_to_end(key)
            return item[1]

    def put(self, key: Hashable, value: Any) -> None:
        if self.ttl <= 0:
            return
        with self._lock:
            self._items[key] = (self._clock() + self.ttl, value)
            self._items.move_to_end(key)
            while len(self._items) > self.size:
                self._items.popitem(last=False)

    def discard(self, key: Hashable) -> None:
        with self._lock:
            self._items.pop(key, None)

    def clear(self) -> None:
        with self._lock:
            self._items.clear()
