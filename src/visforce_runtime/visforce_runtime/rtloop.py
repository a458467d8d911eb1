"""The wall-clock 1 kHz loop of a station (``clock_mode: realtime``), without rclpy.

Four pieces, each usable alone and each tested without ROS:

- :func:`make_sleeper`: sleep to an absolute ``CLOCK_MONOTONIC`` deadline
  (``clock_nanosleep(TIMER_ABSTIME)``; ``time.sleep`` on the remaining time where libc has
  no such call). An absolute deadline does not drift with the time the step took.
- :class:`DeadlineLoop`: a dedicated thread that sleeps to each deadline ``t0 + k period``,
  runs one step, and counts what a real-time engineer asks about: the lateness of each wake
  (:class:`LatenessHistogram`), overruns (a step that ended after the next deadline) and
  resynchronisations (a wake so late, beyond ``resync_after_ns``, that the deadlines are
  re-based on the present instead of being caught up one by one). It never spins.
- :class:`Mailbox`: how other threads (the executor's callbacks: features, parameter sets,
  services) reach the loop's state. They post a function; the loop runs every posted
  function at one defined point, the start of each step, before the physics and the
  controller run, so the state the step sees never changes under it.
  :meth:`Mailbox.call` posts and waits for the result (a service's answer).
- :class:`PublishHandoff`: the loop's non-blocking publisher, after
  ``realtime_tools::RealtimePublisher``. The loop appends ``(publisher, message)`` to a bounded
  queue (no lock: a deque append is atomic); the publishing thread, the executor's, drains it
  from a periodic timer and makes the DDS calls. (rclpy's EventsExecutor has no guard
  conditions, and resetting one of its timers from the loop's thread once left the executor
  spinning: nothing but a message or its own timers wakes it safely.) A full queue refuses
  the message and counts it (``dropped``); the loop is never stalled by DDS.

:data:`ANSWERERS` is the process's table of direct answers (a controller in the same process
as the sim answers each state by a function call, not a message round trip): see
:func:`register_answerer`.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import heapq
import os
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

CLOCK_MONOTONIC = 1  # <time.h>; time.monotonic_ns() reads this clock on Linux
TIMER_ABSTIME = 1
EINTR = 4


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


def _libc_nanosleep() -> Callable[[int], None] | None:
    """``clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`` through ctypes (which releases the
    GIL during the call), or None where libc lacks it."""
    name = ctypes.util.find_library("c")
    if name is None:
        return None
    try:
        fn = ctypes.CDLL(name, use_errno=True).clock_nanosleep
    except (OSError, AttributeError):
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.POINTER(_Timespec), ctypes.c_void_p]
    fn.restype = ctypes.c_int
    ts = _Timespec()
    ref = ctypes.byref(ts)

    def sleep_abs(deadline_ns: int) -> None:
        ts.tv_sec, ts.tv_nsec = divmod(deadline_ns, 1_000_000_000)
        while fn(CLOCK_MONOTONIC, TIMER_ABSTIME, ref, None) == EINTR:
            pass  # a signal: sleep on to the same absolute deadline

    return sleep_abs


def _sleep_relative(deadline_ns: int) -> None:
    left = deadline_ns - time.monotonic_ns()
    if left > 0:
        time.sleep(left * 1e-9)


def make_sleeper() -> Callable[[int], None]:
    """A function sleeping to an absolute ``time.monotonic_ns()`` deadline, for one thread
    (each has its own timespec): ``clock_nanosleep`` with ``TIMER_ABSTIME`` where libc has
    it, else ``time.sleep`` on the remaining time. It returns at once for a past deadline."""
    return (_libc_nanosleep() if os.name == "posix" else None) or _sleep_relative


def pin_thread(cpu: int) -> str | None:
    """Run the calling thread on ``cpu`` only (-1: leave it alone). Returns None, or why not."""
    if cpu < 0:
        return None
    if not hasattr(os, "sched_setaffinity"):
        return "CPU affinity: not supported on this platform"
    try:
        os.sched_setaffinity(0, {cpu})
    except (OSError, ValueError) as exc:
        return f"CPU {cpu}: {exc}; the thread runs on any CPU"
    return None


def set_thread_fifo(priority: int) -> str | None:
    """Put the calling thread under SCHED_FIFO at ``priority`` (0: leave it alone). Returns
    None, or why it failed (then the thread runs on under its policy)."""
    if priority <= 0:
        return None
    if not hasattr(os, "sched_setscheduler"):
        return "SCHED_FIFO: not supported on this platform"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError) as exc:
        return (
            f"SCHED_FIFO priority {priority}: {exc} (needs root, CAP_SYS_NICE or an rtprio "
            "limit); the loop runs under the normal policy"
        )
    return None


class LatenessHistogram:
    """Lateness of each wake, in 1 us bins up to ``span_ns`` (one overflow bin beyond), plus
    the exact maximum: percentiles to the microsecond from a fixed 0.4 MB, however long the
    run (a soak's RSS does not grow with it). A second histogram counts the current window
    (:meth:`window`, e.g. a minute of a soak)."""

    BIN_NS = 1_000

    def __init__(self, span_ns: int = 50_000_000) -> None:
        self.n_bins = span_ns // self.BIN_NS + 1
        self.total = np.zeros(self.n_bins, np.int64)
        self.current = np.zeros(self.n_bins, np.int64)
        self.count = 0
        self.max_ns = 0
        self.window_max_ns = 0

    def add(self, late_ns: int) -> None:
        late_ns = late_ns if late_ns > 0 else 0
        i = late_ns // self.BIN_NS
        if i >= self.n_bins:
            i = self.n_bins - 1
        self.total[i] += 1
        self.current[i] += 1
        self.count += 1
        if late_ns > self.max_ns:
            self.max_ns = late_ns
        if late_ns > self.window_max_ns:
            self.window_max_ns = late_ns

    @staticmethod
    def _percentile(hist: np.ndarray, q: float) -> float:
        """The q-th percentile [ms] (the upper edge of the bin it falls in)."""
        n = int(hist.sum())
        if n == 0:
            return float("nan")
        rank = max(1, int(np.ceil(q / 100.0 * n)))
        i = int(np.searchsorted(np.cumsum(hist), rank))
        return (i + 1) * LatenessHistogram.BIN_NS * 1e-6

    def count_over(self, late_ns: int) -> int:
        """Wakes later than ``late_ns`` (to the bin: those in bins from ``late_ns`` on)."""
        return int(self.total[min(late_ns // self.BIN_NS, self.n_bins - 1) :].sum())

    def summary(self) -> dict[str, float]:
        """p50, p99 [ms] (to the bin's upper edge, 1 us) and the exact max [ms], over all."""
        return {
            "steps": self.count,
            "p50_ms": self._percentile(self.total, 50.0),
            "p99_ms": self._percentile(self.total, 99.0),
            "max_ms": self.max_ns * 1e-6,
        }

    def take_window(self) -> tuple[np.ndarray, int]:
        """End the current window (a cheap swap, from the thread that adds): its bins and
        its maximum [ns], for :meth:`window_summary` in another thread."""
        bins, peak = self.current, self.window_max_ns
        self.current = np.zeros(self.n_bins, np.int64)
        self.window_max_ns = 0
        return bins, peak

    @classmethod
    def window_summary(cls, window: tuple[np.ndarray, int]) -> dict[str, float]:
        """p50, p99 and max [ms] of a window from :meth:`take_window`."""
        bins, peak = window
        return {
            "steps": int(bins.sum()),
            "p50_ms": cls._percentile(bins, 50.0),
            "p99_ms": cls._percentile(bins, 99.0),
            "max_ms": peak * 1e-6,
        }


class Mailbox:
    """Functions other threads post for the loop to run at the start of a step.

    ``post`` never blocks (a deque append). ``drain`` runs from the loop's thread. While no
    loop runs (:attr:`running` false: before it starts, after it stops, a lockstep node),
    :meth:`call` runs the function in the caller's thread at once; nothing else touches the
    state then."""

    def __init__(self, on_error: Callable[[BaseException], None] | None = None) -> None:
        self._q: deque[Callable[[], Any]] = deque()
        self.running = False
        self.on_error = on_error
        self.errors = 0

    def post(self, fn: Callable[[], Any]) -> None:
        """Run ``fn`` at the loop's next defined point (or now, if no loop runs)."""
        if self.running:
            self._q.append(fn)
        else:
            self._run(fn)

    def call(self, fn: Callable[[], Any], timeout_s: float = 1.0) -> Any:
        """Run ``fn`` at the loop's next defined point and return its result (its exception
        is raised here). TimeoutError if the loop did not reach that point in ``timeout_s``."""
        if not self.running:
            return fn()
        done = threading.Event()
        box: list[Any] = [None, None]

        def wrapper() -> None:
            try:
                box[0] = fn()
            except BaseException as exc:  # handed to the caller, not the loop
                box[1] = exc
            finally:
                done.set()

        self._q.append(wrapper)
        if not done.wait(timeout_s):
            raise TimeoutError(f"the realtime loop did not run the request within {timeout_s} s")
        if box[1] is not None:
            raise box[1]
        return box[0]

    def drain(self) -> int:
        """Run what was posted, in order (from the loop's thread). Returns how many ran. A
        function that raises is counted and reported (``on_error``); the loop goes on."""
        n = 0
        q = self._q
        while q:
            self._run(q.popleft())
            n += 1
        return n

    def _run(self, fn: Callable[[], Any]) -> None:
        try:
            fn()
        except Exception as exc:  # a bad request never ends the loop
            self.errors += 1
            if self.on_error is not None:
                self.on_error(exc)

    def __len__(self) -> int:
        return len(self._q)


class _Publisher(Protocol):
    topic_name: str

    def publish(self, msg: Any) -> None: ...


class _Build:
    """A message to be built by the publishing thread (:meth:`PublishHandoff.publish_built`)."""

    __slots__ = ("build",)

    def __init__(self, build: Callable[[], Any]) -> None:
        self.build = build


class PublishHandoff:
    """A non-blocking publisher for a real-time loop, shared by the publishers of a process.

    The loop calls :meth:`publish` (or :meth:`defer`, for work that belongs off the loop, such
    as building a camera image): an append to a queue of at most ``capacity`` entries, which
    never blocks and never takes a lock; a full queue refuses the entry and counts it in
    ``dropped``. The publishing thread, the node's executor thread (from a timer), calls
    :meth:`drain`, which makes the DDS calls in order. So a slow subscriber, a DDS history
    that is full or an executor busy with a bag write delays messages, never the loop.

    ``handed`` and ``published`` count per topic what the loop handed over and what went out,
    so that a soak can compare them with the bag. A publish that raises loses that message
    only: it is counted in ``failed`` and given to ``on_error``."""

    def __init__(
        self,
        capacity: int = 8192,
        on_error: Callable[[BaseException], None] | None = None,
    ) -> None:
        if capacity < 1:
            raise ValueError(f"capacity: {capacity} (must be >= 1)")
        self.capacity = capacity
        self.on_error = on_error
        self._q: deque[tuple[_Publisher | None, Any]] = deque()
        self.dropped = 0
        self.failed = 0
        self.handed: dict[str, int] = {}
        self.published: dict[str, int] = {}
        self._topics: dict[Any, str] = {}  # by publisher (kept: a node's are long-lived)

    def publish(self, pub: _Publisher, msg: Any) -> bool:
        """Queue ``msg`` for ``pub`` (never blocks). False if the queue is full (dropped)."""
        topic = self._topics.get(pub)
        if topic is None:  # rclpy's topic_name asks the C layer each time
            topic = self._topics[pub] = pub.topic_name
        self.handed[topic] = self.handed.get(topic, 0) + 1
        if len(self._q) >= self.capacity:
            self.dropped += 1
            return False
        self._q.append((pub, msg))
        return True

    def publish_built(self, pub: _Publisher, build: Callable[[], Any]) -> bool:
        """Queue a message that ``build()`` makes in the publishing thread (a large message
        whose construction is not the loop's business); counted as :meth:`publish`."""
        return self.publish(pub, _Build(build))

    def defer(self, fn: Callable[[], Any]) -> bool:
        """Queue ``fn`` to run in the publishing thread, in order with the messages."""
        if len(self._q) >= self.capacity:
            self.dropped += 1
            return False
        self._q.append((None, fn))
        return True

    def drain(self, limit: int | None = None, until_ns: int | None = None) -> int:
        """Publish what is queued, in order, at most ``limit`` entries and only while
        ``time.monotonic_ns()`` is before ``until_ns`` (the loop's next deadline, less a margin:
        the rest waits for the next drain rather than hold the interpreter when the loop wakes).
        From the publishing thread. Returns how many were taken."""
        q, published = self._q, self.published
        n = 0
        clock = time.monotonic_ns
        while q and (limit is None or n < limit):
            if until_ns is not None and clock() >= until_ns:
                break
            pub, item = q.popleft()
            n += 1
            try:
                if pub is None:
                    item()
                else:
                    pub.publish(item.build() if type(item) is _Build else item)
                    topic = self._topics[pub]
                    published[topic] = published.get(topic, 0) + 1
            except Exception as exc:  # a failed publish loses that message only
                self.failed += 1
                if self.on_error is not None:
                    self.on_error(exc)
        return n

    @property
    def pending(self) -> int:
        return len(self._q)


class DeadlineLoop:
    """Run ``step(k)`` in a dedicated thread at absolute deadlines ``t0 + (k + 1) period``.

    Each iteration: sleep to the deadline; record the wake's lateness; if it is beyond
    ``resync_after_ns`` re-base the deadlines on now (one resynchronisation: the time lost is
    not caught up in a burst); run the :class:`Mailbox`; run ``step(k)``; an end after the next
    deadline is an overrun. ``step`` returning False ends the loop. The thread takes
    SCHED_FIFO ``priority`` itself (:attr:`priority_problem` says why not, if it could not).
    An exception in ``step`` ends the loop and is kept in :attr:`error` (the node logs it and
    stops safely)."""

    def __init__(
        self,
        period_ns: int,
        step: Callable[[int], bool | None],
        *,
        mailbox: Mailbox | None = None,
        priority: int = 0,
        cpu: int = -1,
        resync_after_ns: int | None = None,
        name: str = "rt-loop",
        clock: Callable[[], int] = time.monotonic_ns,
        sleeper: Callable[[int], None] | None = None,
    ) -> None:
        if period_ns <= 0:
            raise ValueError(f"period_ns: {period_ns} (must be > 0)")
        self.period_ns = int(period_ns)
        self.step = step
        self.mailbox = mailbox if mailbox is not None else Mailbox()
        self.priority = priority
        self.affinity = cpu
        self.resync_after_ns = int(resync_after_ns or 100 * period_ns)
        self.clock = clock
        self._sleeper = sleeper
        self.lateness = LatenessHistogram()
        self.busy = LatenessHistogram()  # wall time of each step, wake to end [ns]
        self.cpu = LatenessHistogram()  # the loop thread's CPU time in each step [ns]
        self.worst: list[tuple[int, int]] = [(0, -1)] * 10  # (lateness [ns], step): a heap
        self.steps = 0
        self.overruns = 0
        self.resynchronisations = 0
        self.deadline_ns = 0  # the deadline of the step running (read by the step)
        self.first_wake_ns: int | None = None
        self.last_wake_ns: int | None = None
        self.error: BaseException | None = None
        self.priority_problem: str | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self) -> None:
        self.mailbox.running = True
        self._thread.start()

    def stop(self, timeout_s: float = 2.0) -> bool:
        """Ask the loop to end after its current step and wait. True if it ended."""
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout_s)
        ended = not self._thread.is_alive()
        if ended:
            self.mailbox.running = False
            self.mailbox.drain()  # what was posted after the last step: run it now
        return ended

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def _run(self) -> None:
        try:
            problems = [set_thread_fifo(self.priority), pin_thread(self.affinity)]
            self.priority_problem = "; ".join(p for p in problems if p) or None
            sleep = self._sleeper or make_sleeper()
            clock, period = self.clock, self.period_ns
            hist, busy, mailbox, step = self.lateness, self.busy, self.mailbox, self.step
            cpu, thread_time = self.cpu, time.thread_time_ns
            deadline = clock()
            worst = self.worst
            k = 0
            while not self._stop.is_set():
                deadline += period
                sleep(deadline)
                now = clock()
                late = now - deadline
                if self.first_wake_ns is None:
                    self.first_wake_ns = now
                if late > self.resync_after_ns:  # hopelessly behind: start again from now
                    self.resynchronisations += 1
                    deadline = now
                self.deadline_ns = deadline
                hist.add(late)
                cpu0 = thread_time()
                if late > worst[0][0]:  # the latest wakes, with their step (a diagnosis)
                    heapq.heapreplace(worst, (late, k))
                mailbox.drain()  # the defined point: requests from other threads
                if step(k) is False:
                    self.steps = k + 1
                    self.last_wake_ns = now
                    break
                k += 1
                self.steps = k
                end = clock()
                busy.add(end - now)
                cpu.add(thread_time() - cpu0)
                if end > deadline + period:
                    self.overruns += 1
                self.last_wake_ns = now
        except BaseException as exc:  # kept for the node, which stops safely
            self.error = exc
        finally:
            self.mailbox.running = False

    def worst_wakes(self) -> list[tuple[int, float]]:
        """The ten latest wakes: (step, lateness [ms]), latest first."""
        return [(k, late * 1e-6) for late, k in sorted(self.worst, reverse=True) if k >= 0]

    def real_time_factor(self) -> float:
        """Steps x period over the wall time from the first wake to the last one."""
        if self.first_wake_ns is None or self.last_wake_ns is None or self.steps < 2:
            return float("nan")
        wall = self.last_wake_ns - self.first_wake_ns
        return (self.steps - 1) * self.period_ns / wall if wall > 0 else float("nan")


class Answerer(Protocol):
    """A controller that answers a station's state by a function call (same process)."""

    def rt_attach(self, mailbox: Mailbox | None, handoff: PublishHandoff | None) -> bool:
        """The loop that will call :meth:`rt_answer` (None: detached, back to messages).
        Returns False to decline (a controller not on the wall clock)."""

    def rt_answer(self, state: Any, wrench: Any) -> Any:
        """Answer one state (the station's state message and its wrench); return the command's
        values (torques), or None for no answer (the watchdog then acts)."""


#: the process's direct answers, by the topic of the state they answer (resolved name)
ANSWERERS: dict[str, Answerer] = {}


def register_answerer(state_topic: str, answerer: Answerer) -> None:
    """Offer ``answerer`` to a station of this process publishing ``state_topic``. A second
    answerer for one topic replaces none: the first stays, so two controllers never fight."""
    ANSWERERS.setdefault(state_topic, answerer)


def unregister_answerer(state_topic: str, answerer: Answerer) -> None:
    if ANSWERERS.get(state_topic) is answerer:
        del ANSWERERS[state_topic]


def find_answerer(state_topic: str) -> Answerer | None:
    return ANSWERERS.get(state_topic)
