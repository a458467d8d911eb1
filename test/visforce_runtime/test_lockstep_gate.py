"""visforce_runtime.lockstep.FrameGate: which frames a lockstep step waits for."""

from __future__ import annotations

import pytest

from visforce_runtime.lockstep import FrameGate

pytestmark = pytest.mark.unit
MS = 1_000_000


def test_a_step_waits_for_every_frame_due_and_takes_them_in_order() -> None:
    g = FrameGate(delay_ns=30 * MS)
    for c in (0, 33 * MS, 67 * MS):
        g.announce(c)
    assert g.missing(29 * MS) == []  # nothing due yet
    assert g.missing(30 * MS) == [0]
    g.deliver(33 * MS, "b")  # out of order: the later frame first
    assert g.missing(70 * MS) == [0]
    g.deliver(0, "a")
    assert g.missing(70 * MS) == []
    assert g.take(70 * MS) == [(0, "a"), (33 * MS, "b")]
    assert g.missing(97 * MS) == [67 * MS]  # the third, still pending
    assert g.take(97 * MS) == [(67 * MS, None)]  # given up: None
    assert g.take(200 * MS) == []


def test_a_result_without_announcement_is_still_taken() -> None:
    g = FrameGate(delay_ns=0)
    g.deliver(5 * MS, 1.0)
    assert g.missing(10 * MS) == [] and g.take(10 * MS) == [(5 * MS, 1.0)]
    with pytest.raises(ValueError):
        FrameGate(-1)
