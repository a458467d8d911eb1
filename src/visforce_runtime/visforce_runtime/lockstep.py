"""Lockstep bookkeeping of a 1 kHz node that also consumes camera-rate results (no ROS).

In lockstep a state stamped k may be answered only when every per-step input stamped k has
arrived and every camera frame captured at or before k - ``delay_ns`` has its result (the
tracker's features, the servo's twist...): then the run is the same whatever the message
timing. Frames are announced by their capture stamp (the simulator publishes camera_info with
every image), results arrive later, keyed by the same stamp.

    gate = FrameGate(delay_ns=30_000_000)
    gate.announce(capture_ns)            # camera_info
    gate.deliver(capture_ns, value)      # the frame's result
    missing = gate.missing(k)            # frames due at step k without a result
    for capture_ns, value in gate.take(k):   # after answering step k: due frames, in order
        ...                              # value is None for a frame whose result never came
"""

from __future__ import annotations

import bisect
from typing import Any


class FrameGate:
    """Which camera frames a lockstep step must wait for (see the module doc)."""

    def __init__(self, delay_ns: int) -> None:
        if delay_ns < 0:
            raise ValueError(f"delay_ns must be >= 0, got {delay_ns}")
        self.delay_ns = int(delay_ns)
        self._expected: list[int] = []
        self._results: dict[int, Any] = {}

    def announce(self, capture_ns: int) -> None:
        """A frame was captured at ``capture_ns`` (its result will follow)."""
        if capture_ns not in self._expected:
            bisect.insort(self._expected, int(capture_ns))

    def deliver(self, capture_ns: int, value: Any) -> None:
        """The result of the frame captured at ``capture_ns``."""
        self._results[int(capture_ns)] = value

    def missing(self, step_ns: int) -> list[int]:
        """Capture stamps due at ``step_ns`` (captured at or before step_ns - delay) whose
        result has not arrived."""
        horizon = step_ns - self.delay_ns
        return [s for s in self._expected if s <= horizon and s not in self._results]

    def take(self, step_ns: int) -> list[tuple[int, Any]]:
        """Remove and return the frames due at ``step_ns``, in capture order, each with its
        result or None; results of frames never announced are returned too (in order)."""
        horizon = step_ns - self.delay_ns
        due = sorted({s for s in self._expected if s <= horizon} | {
            s for s in self._results if s <= horizon
        })  # fmt: skip
        self._expected = [s for s in self._expected if s > horizon]
        return [(s, self._results.pop(s, None)) for s in due]

    def clear(self) -> None:
        self._expected.clear()
        self._results.clear()
