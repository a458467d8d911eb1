"""Counting and logging rejected inputs, the same way in every node.

A node keeps ``self.rejected = Rejections()`` and calls
``self.rejected.reject(self.get_logger(), "<topic>.<field>", why)`` where it refuses an input:
the count of that key goes up (tests and diagnostics read ``node.rejected[key]``, a
``collections.Counter``) and the reason is logged as a warning at most once per
``period_s`` per key. rclpy's ``throttle_duration_sec`` throttles per call site, so one key
logging from a shared helper would hide every other.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from typing import Any


class Rejections(Counter):
    """Rejected inputs by "<topic>.<field>" (see the module doc)."""

    def __init__(self, period_s: float = 1.0) -> None:
        super().__init__()
        self.period_s = period_s
        self.total = 0  # every rejection so far (read at 1 kHz: no sum over the keys)
        self._logged: dict[str, float] = {}

    def copy(self) -> Counter:
        """The counts as a plain Counter (a snapshot: ``before = node.rejected.copy()``)."""
        return Counter(self)

    def reject(self, logger: Any, key: str, why: str) -> None:
        """Count one rejected input under ``key`` and log ``why`` (throttled per key)."""
        self[key] += 1
        self.total += 1
        now = time.monotonic()
        if now - self._logged.get(key, -math.inf) >= self.period_s:
            self._logged[key] = now
            logger.warning(f"{key} rejected ({self[key]} so far): {why}")
