"""Unit test of visforce_runtime.rtloop: the wall-clock loop's pieces, without rclpy.

The histogram is checked against numpy, the mailbox and the publish handoff with plain
functions and fake publishers, and :class:`DeadlineLoop` mostly with a fake clock whose sleeper
jumps to the deadline asked (plus a scripted lateness), so that every deadline, lateness and
overrun is exact; a few short runs on the real clock check stop() and the real-time factor.
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from visforce_runtime import rtloop
from visforce_runtime.rtloop import (
    ANSWERERS,
    DeadlineLoop,
    LatenessHistogram,
    Mailbox,
    PublishHandoff,
    find_answerer,
    make_sleeper,
    register_answerer,
    set_thread_fifo,
    unregister_answerer,
)

pytestmark = [pytest.mark.unit, pytest.mark.timeout(20)]

US = 1_000
MS = 1_000_000
P = MS  # the loop period of the fake-clock tests [ns]
T0 = 5_000_000_000  # the fake clock's start [ns]
SPAN = 10 * MS  # a small histogram for the property test (10 001 bins)
#: the same examples every run, no example database, no per-example deadline
SETTINGS = settings(max_examples=60, deadline=None, database=None, derandomize=True)


# --- helpers -------------------------------------------------------------------------------


def bin_edge_ms(value_ns: float) -> float:
    """[ms] the upper edge of the 1 us bin ``value_ns`` falls in (as the histogram reports)."""
    return (int(value_ns) // US + 1) * US * 1e-6


def expected_summary(values: list[int]) -> dict[str, float]:
    """The summary of ``values`` (within the span) computed from numpy's percentiles.

    ``inverted_cdf`` is the percentile as the rank ``ceil(q n / 100)``-th smallest value, the
    definition the histogram uses; the histogram reports the upper edge of that value's bin."""
    v = np.maximum(np.asarray(values, np.int64), 0)
    return {
        "steps": len(values),
        "p50_ms": bin_edge_ms(np.percentile(v, 50, method="inverted_cdf")),
        "p99_ms": bin_edge_ms(np.percentile(v, 99, method="inverted_cdf")),
        "max_ms": int(v.max()) * 1e-6,
    }


def assert_summary(got: dict[str, float], want: dict[str, float]) -> None:
    assert got["steps"] == want["steps"]
    for key in ("p50_ms", "p99_ms", "max_ms"):
        assert got[key] == pytest.approx(want[key], abs=1e-9), key


class FakeTime:
    """A fake ``CLOCK_MONOTONIC`` for :class:`DeadlineLoop`.

    ``sleep(deadline)`` records the deadline asked, then jumps the clock to it (never back:
    a past deadline returns at once) plus the scripted lateness of that wake; ``on_sleep``
    (if set) runs in the loop's thread while it 'sleeps'. A step advances the clock with
    :meth:`advance` to take time."""

    def __init__(self, late: dict[int, int] | None = None) -> None:
        self.now = T0
        self.late = late or {}
        self.asked: list[int] = []
        self.on_sleep: Callable[[int], None] | None = None

    def clock(self) -> int:
        return self.now

    def sleep(self, deadline_ns: int) -> None:
        wake = len(self.asked)
        self.asked.append(deadline_ns)
        if self.on_sleep is not None:
            self.on_sleep(wake)
        self.now = max(self.now, deadline_ns) + self.late.get(wake, 0)

    def advance(self, ns: int) -> None:
        self.now += ns


def fake_loop(step: Callable[[int], bool | None], fake: FakeTime, **kwargs: Any) -> DeadlineLoop:
    return DeadlineLoop(P, step, clock=fake.clock, sleeper=fake.sleep, **kwargs)


def run_to_end(loop: DeadlineLoop, timeout_s: float = 5.0) -> DeadlineLoop:
    """Start ``loop`` and wait for it to end by itself (its step returned False or raised)."""
    loop.start()
    end = time.monotonic() + timeout_s
    while loop.alive and time.monotonic() < end:
        time.sleep(0.001)
    assert not loop.alive, "the loop did not end by itself"
    return loop


def steps_until(n: int, durations: dict[int, int] | None = None, fake: FakeTime | None = None):
    """A step that takes ``durations[k]`` [ns] of fake time and ends the loop at step n - 1."""
    durations = durations or {}

    def step(k: int) -> bool:
        if fake is not None:
            fake.advance(durations.get(k, 0))
        return k < n - 1

    return step


class FakePub:
    """A publisher: ``topic_name`` and a ``publish`` that logs (topic, msg), or raises."""

    def __init__(self, topic: str, log: list[Any], fail: bool = False) -> None:
        self.topic_name = topic
        self.log = log
        self.fail = fail

    def publish(self, msg: Any) -> None:
        if self.fail:
            raise RuntimeError(f"publish on {self.topic_name} failed")
        self.log.append((self.topic_name, msg))


def wait_for(predicate: Callable[[], bool], timeout_s: float = 5.0) -> bool:
    end = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > end:
            return False
        time.sleep(0.0005)
    return True


# --- LatenessHistogram -----------------------------------------------------------------------

late_values = st.lists(
    st.one_of(
        st.integers(0, SPAN - 1),
        st.integers(0, 20).map(lambda b: b * US),  # a bin's lower edge
        st.integers(1, 20).map(lambda b: b * US - 1),  # the last ns of a bin
    ),
    min_size=1,
    max_size=400,
)


@SETTINGS
@given(values=late_values)
def test_percentiles_match_numpy_to_the_bin_upper_edge(values: list[int]) -> None:
    """p50/p99 are numpy's percentiles (rank ceil(q n / 100)) to the 1 us bin's upper edge,
    and the max is exact, for any data within the span (bin edges and ties included)."""
    hist = LatenessHistogram(span_ns=SPAN)
    for v in values:
        hist.add(v)
    assert_summary(hist.summary(), expected_summary(values))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_percentiles_match_numpy_on_a_long_random_run(seed: int) -> None:
    """The same against numpy on 20 000 exponential wakes (fixed seeds), default span."""
    rng = np.random.default_rng(seed)
    values = [int(x) for x in rng.exponential(30 * US, 20_000)]
    hist = LatenessHistogram()
    for v in values:
        hist.add(v)
    assert_summary(hist.summary(), expected_summary(values))


def test_max_is_exact_not_binned() -> None:
    """The maximum is the exact lateness in ns, not a bin edge, in summary and in a window."""
    hist = LatenessHistogram()
    for v in (999, 1_234_567, 12):
        hist.add(v)
    assert hist.max_ns == 1_234_567
    assert hist.summary()["max_ms"] == pytest.approx(1.234567, abs=1e-12)
    assert LatenessHistogram.window_summary(hist.take_window())["max_ms"] == pytest.approx(
        1.234567, abs=1e-12
    )


def test_negative_lateness_counts_as_zero() -> None:
    """An early wake (negative lateness) lands in the first bin and never lowers the max."""
    hist = LatenessHistogram(span_ns=SPAN)
    hist.add(-5_000)
    hist.add(-1)
    assert hist.count == 2
    assert hist.total[0] == 2 and hist.total.sum() == 2
    assert hist.max_ns == 0
    assert hist.summary() == {"steps": 2, "p50_ms": 0.001, "p99_ms": 0.001, "max_ms": 0.0}


def test_values_beyond_the_span_land_in_the_overflow_bin() -> None:
    """A wake later than the span goes to the last (overflow) bin without an error; the max
    stays exact; a percentile in that bin reports the overflow bin's upper edge."""
    hist = LatenessHistogram(span_ns=MS)  # bins 0..1000, 1000 the overflow bin
    assert hist.n_bins == 1001
    hist.add(5 * MS)
    hist.add(10**12)
    hist.add(500)
    assert hist.total[-1] == 2 and hist.total[0] == 1
    assert hist.max_ns == 10**12
    summary = hist.summary()
    assert summary["p99_ms"] == pytest.approx(1.001, abs=1e-9)
    assert summary["max_ms"] == pytest.approx(1e6, abs=1e-6)
    assert hist.count_over(2 * MS) == 2  # beyond the span: counts the overflow bin


def test_count_over_counts_wakes_from_the_bin_of_late_ns_on() -> None:
    """count_over(x) counts the wakes in the bins from x's bin on (x is rounded to its bin)."""
    hist = LatenessHistogram(span_ns=SPAN)
    for v in (0, 999, 1_000, 2_500, 2_999, 3_000, 7_000):
        hist.add(v)
    assert hist.count_over(0) == 7
    assert hist.count_over(1_000) == 5
    assert hist.count_over(2_000) == 4
    assert hist.count_over(3_000) == 2
    assert hist.count_over(3_999) == 2  # to the bin: 3 000 is in the bin of 3 999
    assert hist.count_over(4_000) == 1
    assert hist.count_over(8_000) == 0


def test_take_window_swaps_out_the_values_since_the_previous_take() -> None:
    """take_window returns the window's own bins and max (what was added since the last
    take); its summary matches numpy on exactly those values, and a later add does not change
    a window already taken."""
    rng = np.random.default_rng(7)
    first = [int(x) for x in rng.integers(0, 3 * MS, 500)]
    second = [int(x) for x in rng.integers(0, 200 * US, 300)]
    hist = LatenessHistogram()
    for v in first:
        hist.add(v)
    w1 = hist.take_window()
    assert hist.current.sum() == 0 and hist.window_max_ns == 0  # a fresh window
    for v in second:
        hist.add(v)
    assert_summary(LatenessHistogram.window_summary(w1), expected_summary(first))
    w2 = hist.take_window()
    assert_summary(LatenessHistogram.window_summary(w2), expected_summary(second))
    empty = LatenessHistogram.window_summary(hist.take_window())
    assert empty["steps"] == 0 and empty["max_ms"] == 0.0
    assert math.isnan(empty["p50_ms"]) and math.isnan(empty["p99_ms"])


def test_summary_stays_cumulative_across_windows() -> None:
    """summary() counts every value ever added, whatever windows were taken meanwhile."""
    rng = np.random.default_rng(11)
    first = [int(x) for x in rng.integers(0, 2 * MS, 400)]
    second = [int(x) for x in rng.integers(MS, 4 * MS, 400)]
    hist = LatenessHistogram()
    for v in first:
        hist.add(v)
    hist.take_window()
    for v in second:
        hist.add(v)
    hist.take_window()
    assert hist.count == 800
    assert_summary(hist.summary(), expected_summary(first + second))


def test_empty_histogram_gives_nan_percentiles() -> None:
    """No wake yet: nan percentiles (not 0, not an error), zero steps and max."""
    summary = LatenessHistogram().summary()
    assert summary["steps"] == 0 and summary["max_ms"] == 0.0
    assert math.isnan(summary["p50_ms"]) and math.isnan(summary["p99_ms"])


# --- Mailbox ---------------------------------------------------------------------------------


def test_mailbox_post_while_not_running_runs_at_once() -> None:
    """With no loop running, post runs the function in the caller's thread at once."""
    mb = Mailbox()
    ran: list[int] = []
    mb.post(lambda: ran.append(threading.get_ident()))
    assert ran == [threading.get_ident()]
    assert len(mb) == 0


def test_mailbox_post_while_running_runs_only_at_drain_in_order() -> None:
    """While the loop runs, posted functions wait for drain, which runs them in post order
    and returns how many ran."""
    mb = Mailbox()
    mb.running = True
    ran: list[int] = []
    for i in range(5):
        mb.post(lambda i=i: ran.append(i))
    assert ran == [] and len(mb) == 5
    assert mb.drain() == 5
    assert ran == [0, 1, 2, 3, 4]
    assert len(mb) == 0 and mb.drain() == 0


def test_mailbox_raising_function_is_counted_reported_and_the_rest_run() -> None:
    """A function that raises is counted in errors and handed to on_error; the functions
    after it still run (at drain, and when posted with no loop running)."""
    seen: list[BaseException] = []
    mb = Mailbox(on_error=seen.append)
    mb.running = True
    ran: list[str] = []
    boom = ValueError("bad request")

    def bad() -> None:
        raise boom

    mb.post(lambda: ran.append("before"))
    mb.post(bad)
    mb.post(lambda: ran.append("after"))
    assert mb.drain() == 3
    assert ran == ["before", "after"]
    assert mb.errors == 1 and seen == [boom]
    mb.running = False
    mb.post(bad)
    assert mb.errors == 2 and seen == [boom, boom]


def drain_when_posted(mb: Mailbox, n: int = 1) -> threading.Thread:
    """A thread that waits until ``n`` functions are posted, then drains them."""

    def run() -> None:
        assert wait_for(lambda: len(mb) >= n)
        time.sleep(0.01)  # the caller is left waiting meanwhile
        mb.drain()

    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


def test_mailbox_call_while_running_blocks_until_drained_and_returns_the_value() -> None:
    """call() while the loop runs queues the function, waits until another thread drains it,
    and returns its value: the function ran in the draining thread, not the caller's."""
    mb = Mailbox()
    mb.running = True
    drainer = drain_when_posted(mb)
    t0 = time.monotonic()
    where, value = mb.call(lambda: (threading.get_ident(), 42), timeout_s=5.0)
    assert value == 42
    assert where == drainer.ident != threading.get_ident()
    assert time.monotonic() - t0 >= 0.009  # it waited for the drain
    drainer.join(5)


def test_mailbox_call_reraises_the_functions_exception_in_the_caller() -> None:
    """An exception of the called function is raised in the caller (the same object); it is
    the caller's, not a loop error."""
    seen: list[BaseException] = []
    mb = Mailbox(on_error=seen.append)
    mb.running = True
    boom = KeyError("no such parameter")

    def bad() -> None:
        raise boom

    drainer = drain_when_posted(mb)
    with pytest.raises(KeyError) as info:
        mb.call(bad, timeout_s=5.0)
    assert info.value is boom
    assert mb.errors == 0 and seen == []
    drainer.join(5)


def test_mailbox_call_times_out_when_nobody_drains() -> None:
    """call() while running with nobody draining raises TimeoutError after timeout_s, and the
    function has not run."""
    mb = Mailbox()
    mb.running = True
    ran: list[int] = []
    t0 = time.monotonic()
    with pytest.raises(TimeoutError):
        mb.call(lambda: ran.append(1), timeout_s=0.05)
    assert time.monotonic() - t0 >= 0.045
    assert ran == []


def test_mailbox_call_while_not_running_runs_directly() -> None:
    """call() with no loop running runs the function in the caller's thread and returns its
    value (an exception propagates as is)."""
    mb = Mailbox()
    assert mb.call(lambda: (threading.get_ident(), "ok")) == (threading.get_ident(), "ok")
    with pytest.raises(ZeroDivisionError):
        mb.call(lambda: 1 / 0)
    assert len(mb) == 0


# --- PublishHandoff --------------------------------------------------------------------------


def test_handoff_publish_queues_and_drain_publishes_in_order() -> None:
    """publish only queues; drain makes the publish calls in the order handed over, to each
    message's own publisher, and returns how many it took."""
    log: list[Any] = []
    a, b = FakePub("/a", log), FakePub("/b", log)
    h = PublishHandoff()
    for pub, msg in ((a, 1), (b, 2), (a, 3), (b, 4)):
        assert h.publish(pub, msg) is True
    assert log == [] and h.pending == 4
    assert h.drain() == 4
    assert log == [("/a", 1), ("/b", 2), ("/a", 3), ("/b", 4)]
    assert h.pending == 0


def test_handoff_full_queue_refuses_and_counts_dropped() -> None:
    """At capacity, publish (and defer) return False and count in dropped; the refused
    messages never go out; handed still counts what the loop handed over."""
    log: list[Any] = []
    a = FakePub("/a", log)
    h = PublishHandoff(capacity=2)
    assert h.publish(a, 1) is True
    assert h.publish(a, 2) is True
    assert h.publish(a, 3) is False
    assert h.defer(lambda: log.append("deferred")) is False
    assert h.dropped == 2 and h.pending == 2
    h.drain()
    assert log == [("/a", 1), ("/a", 2)]
    assert h.handed == {"/a": 3} and h.published == {"/a": 2}
    assert h.publish(a, 4) is True  # room again after the drain


def test_handoff_counts_handed_and_published_per_topic() -> None:
    """handed counts per topic at publish, published per topic once it went out."""
    log: list[Any] = []
    a, b = FakePub("/a", log), FakePub("/b", log)
    h = PublishHandoff()
    for _ in range(3):
        h.publish(a, "x")
    h.publish(b, "y")
    assert h.handed == {"/a": 3, "/b": 1} and h.published == {}
    h.drain(limit=2)
    assert h.published == {"/a": 2}
    h.drain()
    assert h.published == {"/a": 3, "/b": 1}


def test_handoff_defer_runs_callables_in_order_with_the_messages() -> None:
    """A deferred callable runs at drain (not at defer), in its place among the messages, and
    is not counted as a topic's message."""
    log: list[Any] = []
    a, b = FakePub("/a", log), FakePub("/b", log)
    h = PublishHandoff()
    h.publish(a, 1)
    assert h.defer(lambda: log.append("f1")) is True
    h.publish(b, 2)
    h.defer(lambda: log.append("f2"))
    assert log == []
    assert h.drain() == 4
    assert log == [("/a", 1), "f1", ("/b", 2), "f2"]
    assert h.handed == {"/a": 1, "/b": 1} and h.published == {"/a": 1, "/b": 1}


def test_handoff_raising_publisher_is_counted_reported_and_the_rest_go_out() -> None:
    """A publish (or deferred callable) that raises loses that entry only: counted in failed,
    given to on_error, not counted as published; the entries after it still go out."""
    log: list[Any] = []
    errors: list[BaseException] = []
    good, bad = FakePub("/good", log), FakePub("/bad", log, fail=True)
    h = PublishHandoff(on_error=errors.append)
    h.publish(good, 1)
    h.publish(bad, 2)
    h.defer(lambda: 1 / 0)
    h.publish(good, 3)
    assert h.drain() == 4
    assert log == [("/good", 1), ("/good", 3)]
    assert h.failed == 2
    assert [type(e) for e in errors] == [RuntimeError, ZeroDivisionError]
    assert h.published == {"/good": 2}
    assert h.handed == {"/good": 2, "/bad": 1}


def test_handoff_drain_limit_takes_at_most_limit_entries() -> None:
    """drain(limit) takes at most limit entries, oldest first, and leaves the rest queued."""
    log: list[Any] = []
    a = FakePub("/a", log)
    h = PublishHandoff()
    for i in range(5):
        h.publish(a, i)
    assert h.drain(limit=0) == 0 and h.pending == 5
    assert h.drain(limit=2) == 2
    assert log == [("/a", 0), ("/a", 1)] and h.pending == 3
    assert h.drain(limit=10) == 3
    assert [m for _, m in log] == [0, 1, 2, 3, 4]
    assert h.drain() == 0


@pytest.mark.parametrize("capacity", [0, -3])
def test_handoff_capacity_below_one_raises(capacity: int) -> None:
    """A capacity below 1 is refused (ValueError); 1 is accepted."""
    with pytest.raises(ValueError, match="capacity"):
        PublishHandoff(capacity=capacity)
    assert PublishHandoff(capacity=1).capacity == 1


# --- DeadlineLoop (fake clock) ---------------------------------------------------------------


def test_loop_deadlines_are_absolute_and_a_slow_step_does_not_shift_them() -> None:
    """The k-th sleep is to t0 + (k + 1) period (deadline_ns during step k says the same),
    whatever the steps took: a slow step (0.8 period) and an overrunning one (2.5 periods)
    shift no later deadline; the lost time is caught up (no resync below resync_after)."""
    fake = FakeTime()
    seen: list[int] = []
    durations = {2: 8 * P // 10, 4: 5 * P // 2}

    def step(k: int) -> bool:
        seen.append(loop.deadline_ns)
        fake.advance(durations.get(k, 0))
        return k < 7

    loop = fake_loop(step, fake)
    run_to_end(loop)
    want = [T0 + (k + 1) * P for k in range(8)]
    assert fake.asked == want
    assert seen == want
    assert loop.resynchronisations == 0 and loop.error is None


def test_loop_records_the_lateness_of_each_wake() -> None:
    """Each wake's lateness (wake - deadline) goes into the lateness histogram, one per wake,
    with the exact max; wakes after an overrunning step are late by what remains of it."""
    fake = FakeTime(late={0: 3 * US, 2: 250 * US, 3: 17 * US})
    loop = fake_loop(steps_until(8, {5: 5 * P // 2}, fake), fake)
    run_to_end(loop)
    # wakes 6 and 7 follow the step of 2.5 periods at wake 5: 1.5 and 0.5 periods late
    want = [3 * US, 0, 250 * US, 17 * US, 0, 0, 3 * P // 2, P // 2]
    expected = LatenessHistogram()
    for v in want:
        expected.add(v)
    assert loop.lateness.count == 8
    assert loop.lateness.max_ns == 3 * P // 2
    np.testing.assert_array_equal(loop.lateness.total, expected.total)


def test_loop_wake_beyond_resync_after_resynchronises_once_on_now() -> None:
    """A wake later than resync_after_ns counts one resynchronisation and the deadlines
    restart from that wake (now + period, ...) instead of being caught up one by one."""
    fake = FakeTime(late={2: 20 * P})
    loop = fake_loop(steps_until(6), fake, resync_after_ns=5 * P)
    run_to_end(loop)
    woke = T0 + 3 * P + 20 * P
    assert fake.asked == [T0 + P, T0 + 2 * P, T0 + 3 * P, woke + P, woke + 2 * P, woke + 3 * P]
    assert loop.resynchronisations == 1
    assert loop.lateness.max_ns == 20 * P  # the late wake itself is recorded as it was


def test_loop_wake_late_by_exactly_resync_after_does_not_resynchronise() -> None:
    """Only a wake later than resync_after_ns re-bases; one late by exactly that keeps the
    absolute deadlines."""
    fake = FakeTime(late={1: 3 * P})
    loop = fake_loop(steps_until(5), fake, resync_after_ns=3 * P)
    run_to_end(loop)
    assert loop.resynchronisations == 0
    assert fake.asked == [T0 + (k + 1) * P for k in range(5)]


def test_loop_counts_overruns_when_a_step_ends_after_the_next_deadline() -> None:
    """An overrun is a step ending after the next deadline: 1.5 periods and period + 1 ns are;
    0.9 and exactly one period are not, nor a late wake whose step ends in time."""
    fake = FakeTime()
    durations = {1: 3 * P // 2, 3: 9 * P // 10, 4: P, 5: P + 1}
    loop = fake_loop(steps_until(8, durations, fake), fake)
    run_to_end(loop)
    assert loop.overruns == 2
    assert loop.busy.max_ns == 3 * P // 2  # each step's wall time, wake to end


def test_loop_drains_the_mailbox_before_each_step() -> None:
    """A function posted while the loop sleeps runs before the next step: step k sees the
    functions posted during sleeps 0..k (and the mailbox queues while the loop runs)."""
    fake = FakeTime()
    posted: list[int] = []
    views: list[list[int]] = []

    def step(k: int) -> bool:
        assert loop.mailbox.running
        views.append(list(posted))
        return k < 4

    loop = fake_loop(step, fake)
    fake.on_sleep = lambda wake: loop.mailbox.post(lambda: posted.append(wake))
    run_to_end(loop)
    assert views == [list(range(k + 1)) for k in range(5)]
    assert loop.error is None


def test_loop_ends_when_step_returns_false_and_counts_steps() -> None:
    """step returning False ends the loop after that step (None goes on); steps counts every
    step run, the last one included."""
    fake = FakeTime()
    calls: list[int] = []

    def step(k: int) -> bool | None:
        calls.append(k)
        return False if k == 4 else None

    loop = fake_loop(step, fake)
    run_to_end(loop)
    assert calls == [0, 1, 2, 3, 4]
    assert loop.steps == 5
    assert loop.error is None and not loop.mailbox.running


def test_loop_exception_in_step_ends_it_keeps_the_error_and_stops_the_mailbox() -> None:
    """An exception in step ends the loop; it is kept in .error, steps counts the steps that
    completed and the mailbox no longer queues (a post runs at once)."""
    fake = FakeTime()
    boom = RuntimeError("physics blew up")

    def step(k: int) -> None:
        if k == 3:
            raise boom

    loop = fake_loop(step, fake)
    run_to_end(loop)
    assert loop.error is boom
    assert loop.steps == 3
    assert loop.mailbox.running is False
    ran: list[int] = []
    loop.mailbox.post(lambda: ran.append(1))
    assert ran == [1]


def test_loop_stop_runs_what_was_posted_after_the_last_step() -> None:
    """stop() of a loop that ended runs (drains) what was still queued in its mailbox."""
    fake = FakeTime()
    ran: list[str] = []

    def step(k: int) -> bool:
        if k == 1:
            loop.mailbox.post(lambda: ran.append("late request"))
            return False
        return True

    loop = fake_loop(step, fake)
    run_to_end(loop)
    assert ran == [] and len(loop.mailbox) == 1
    assert loop.stop() is True
    assert ran == ["late request"]


def test_loop_worst_wakes_lists_the_latest_wakes_latest_first() -> None:
    """worst_wakes() gives the ten latest wakes as (step, lateness [ms]), latest first."""
    lates_us = [5, 40, 1, 12, 33, 7, 25, 2, 18, 9, 50, 3]
    fake = FakeTime(late={k: v * US for k, v in enumerate(lates_us)})
    loop = fake_loop(steps_until(len(lates_us)), fake)
    run_to_end(loop)
    want = sorted(enumerate(lates_us), key=lambda kv: -kv[1])[:10]
    got = loop.worst_wakes()
    assert [k for k, _ in got] == [k for k, _ in want]
    assert [ms for _, ms in got] == pytest.approx([v * 1e-3 for _, v in want], abs=1e-12)


def test_loop_worst_wakes_with_few_wakes_lists_only_those() -> None:
    """With fewer than ten late wakes, worst_wakes() lists only those (no filler entries)."""
    fake = FakeTime(late={0: 4 * US, 2: 9 * US})
    loop = fake_loop(steps_until(3), fake)
    run_to_end(loop)
    got = loop.worst_wakes()
    assert [k for k, _ in got] == [2, 0]
    assert [ms for _, ms in got] == pytest.approx([0.009, 0.004], abs=1e-12)


def test_loop_real_time_factor_is_nan_before_two_steps() -> None:
    """real_time_factor() is nan for a loop not started and for one that ran a single step."""
    assert math.isnan(DeadlineLoop(P, lambda k: None).real_time_factor())
    fake = FakeTime()
    loop = fake_loop(lambda k: False, fake)
    run_to_end(loop)
    assert loop.steps == 1
    assert math.isnan(loop.real_time_factor())


def test_loop_real_time_factor_is_one_when_step_ends_the_loop() -> None:
    """On a fake clock that keeps every deadline exactly, the real-time factor is exactly 1,
    also for a loop its step ended (returning False)."""
    fake = FakeTime()
    loop = fake_loop(steps_until(10), fake)
    run_to_end(loop)
    assert loop.steps == 10
    assert loop.real_time_factor() == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("period_ns", [0, -1])
def test_loop_period_not_positive_raises(period_ns: int) -> None:
    """A period of 0 or less is refused (ValueError)."""
    with pytest.raises(ValueError, match="period_ns"):
        DeadlineLoop(period_ns, lambda k: None)


def test_loop_priority_problem_is_kept_and_the_loop_still_runs(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A SCHED_FIFO priority the thread may not take is reported in priority_problem and the
    loop runs on under the normal policy."""

    def refuse(*args: Any) -> None:
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse, raising=False)
    fake = FakeTime()
    loop = fake_loop(steps_until(3), fake, priority=10)
    run_to_end(loop)
    assert loop.steps == 3
    assert loop.priority_problem is not None and "priority 10" in loop.priority_problem


# --- DeadlineLoop (real clock) ---------------------------------------------------------------


def test_loop_stop_ends_a_running_loop() -> None:
    """stop() on a running 1 ms loop (real clock) ends it after its current step and returns
    True; no step runs after it and the mailbox runs calls at once again."""
    loop = DeadlineLoop(MS, lambda k: None)
    loop.start()
    assert wait_for(lambda: loop.steps >= 3, timeout_s=5.0)
    assert loop.alive and loop.mailbox.running
    assert loop.stop() is True
    assert not loop.alive and not loop.mailbox.running
    steps = loop.steps
    time.sleep(0.005)
    assert loop.steps == steps > 0
    assert loop.error is None
    assert loop.mailbox.call(lambda: "direct") == "direct"


def test_loop_answers_a_call_from_another_thread_at_a_step() -> None:
    """Mailbox.call from this thread is run by a running real 1 ms loop, in the loop's
    thread at its defined point (between two steps), and its value comes back."""
    state = {"k": -1}

    def step(k: int) -> None:
        state["k"] = k

    loop = DeadlineLoop(MS, step, name="rt-test")
    loop.start()
    try:
        name, k = loop.mailbox.call(
            lambda: (threading.current_thread().name, state["k"]), timeout_s=5.0
        )
    finally:
        assert loop.stop() is True
    assert name == "rt-test"
    assert -1 <= k < loop.steps  # between two steps (-1: at the drain before step 0)


def test_loop_real_time_factor_is_about_one_for_a_real_1ms_loop() -> None:
    """A real 1 ms loop run for about 0.2 s keeps real time: factor within 0.9 .. 1.1."""
    loop = DeadlineLoop(MS, lambda k: None)
    loop.start()
    time.sleep(0.2)
    assert loop.stop() is True
    assert loop.steps > 100
    assert 0.9 <= loop.real_time_factor() <= 1.1


# --- make_sleeper, set_thread_fifo -----------------------------------------------------------

SLEEPERS = pytest.mark.parametrize(
    "sleeper",
    [make_sleeper(), rtloop._sleep_relative],
    ids=["make_sleeper", "time_sleep_fallback"],
)


@SLEEPERS
def test_sleeper_returns_at_or_after_a_deadline_2ms_ahead(sleeper: Callable[[int], None]) -> None:
    """Sleeping to a deadline 2 ms ahead returns at or after it, and within 50 ms of it."""
    for _ in range(5):
        deadline = time.monotonic_ns() + 2 * MS
        sleeper(deadline)
        woke = time.monotonic_ns()
        assert deadline <= woke <= deadline + 50 * MS


@SLEEPERS
def test_sleeper_returns_at_once_for_a_past_deadline(sleeper: Callable[[int], None]) -> None:
    """A deadline already past (1 s ago, or 0) returns at once."""
    for past in (time.monotonic_ns() - 1_000 * MS, 0):
        t0 = time.monotonic_ns()
        sleeper(past)
        assert time.monotonic_ns() - t0 < 5 * MS


def test_fifo_priority_zero_or_less_changes_nothing(monkeypatch: pytest.MonkeyPatch) -> None:
    """set_thread_fifo(0) (or below) returns None without touching the scheduler."""
    calls: list[tuple[Any, ...]] = []
    monkeypatch.setattr(os, "sched_setscheduler", lambda *a: calls.append(a), raising=False)
    assert set_thread_fifo(0) is None
    assert set_thread_fifo(-1) is None
    assert calls == []


def test_fifo_success_returns_none_after_asking_for_fifo(monkeypatch: pytest.MonkeyPatch) -> None:
    """A priority the scheduler grants: SCHED_FIFO at that priority for this thread, None."""
    calls: list[tuple[Any, ...]] = []
    monkeypatch.setattr(os, "sched_setscheduler", lambda *a: calls.append(a), raising=False)
    assert set_thread_fifo(5) is None
    assert len(calls) == 1
    pid, policy, param = calls[0]
    assert (pid, policy, param.sched_priority) == (0, os.SCHED_FIFO, 5)


@pytest.mark.parametrize(
    "exc", [PermissionError(1, "Operation not permitted"), OSError(22, "Invalid argument")]
)
def test_fifo_failure_returns_the_reason(
    monkeypatch: pytest.MonkeyPatch, exc: BaseException
) -> None:
    """A refused SCHED_FIFO returns a string naming the priority and the cause (no raise)."""

    def refuse(*args: Any) -> None:
        raise exc

    monkeypatch.setattr(os, "sched_setscheduler", refuse, raising=False)
    problem = set_thread_fifo(5)
    assert isinstance(problem, str)
    assert "SCHED_FIFO priority 5" in problem and exc.strerror in problem


def test_fifo_unsupported_platform_returns_the_reason(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without os.sched_setscheduler the reason says the platform does not support it."""
    monkeypatch.delattr(os, "sched_setscheduler", raising=False)
    problem = set_thread_fifo(5)
    assert isinstance(problem, str) and "not supported" in problem


# --- answerers -------------------------------------------------------------------------------


@pytest.fixture
def answerers() -> Iterator[dict[str, Any]]:
    """ANSWERERS empty for the test, restored as it was afterwards."""
    saved = dict(ANSWERERS)
    ANSWERERS.clear()
    try:
        yield ANSWERERS
    finally:
        ANSWERERS.clear()
        ANSWERERS.update(saved)


def test_answerer_first_registration_wins(answerers: dict[str, Any]) -> None:
    """A second answerer for a topic replaces none: the first stays; other topics are apart."""
    first, second, other = object(), object(), object()
    assert find_answerer("/station/state") is None
    register_answerer("/station/state", first)
    register_answerer("/station/state", second)
    register_answerer("/other/state", other)
    assert find_answerer("/station/state") is first
    assert find_answerer("/other/state") is other


def test_answerer_unregister_by_another_object_does_nothing(answerers: dict[str, Any]) -> None:
    """Unregistering with an object that is not the topic's answerer leaves it in place."""
    owner, stranger = object(), object()
    register_answerer("/station/state", owner)
    unregister_answerer("/station/state", stranger)
    unregister_answerer("/unknown/state", stranger)
    assert find_answerer("/station/state") is owner


def test_answerer_unregister_by_the_owner_removes_it(answerers: dict[str, Any]) -> None:
    """The owner's unregister removes the entry; the topic is then free for another."""
    owner, later = object(), object()
    register_answerer("/station/state", owner)
    unregister_answerer("/station/state", owner)
    assert find_answerer("/station/state") is None
    assert "/station/state" not in answerers
    register_answerer("/station/state", later)
    assert find_answerer("/station/state") is later
