"""Lockstep synchronisation of the visual/force controller (no ROS, no clock of its own).

In lockstep the simulator publishes state k (stamped k ns) and steps on only when the command
answering it arrives. The controller answers state k once

* each per-step input (the JR3 wrench, the desired sample) stamped k has arrived, and
* every camera frame announced with a capture stamp at or before k - ``vision_delay_ns`` has
  its result (the tracker's features): a frame acts exactly ``vision_delay_ns`` after capture,
  after the step that makes it due, in capture order; so a run is the same whatever the
  message timing.

A missing input is waited for ``sync_timeout_s`` of wall time if it has been sending;
``first_sample_timeout_s`` if it has sent nothing since start, restart or reset (its sample of
this step may have gone out before the subscription matched) and has a publisher; not at all
if it timed out and has sent nothing since (its node is gone or restarting), or if it has no
publisher. Then the step goes ahead without it (its latest value is used).

State stamps: the run's next state is later than the last one by at most a second. A state a
second or more earlier means the simulator restarted: so does the synchroniser. One more than
a second later is ignored but held in doubt: a next state less than a second after it confirms
the jump (restart there). Stale or repeated stamps are ignored. More than one state waiting
means the simulator stepped on without an answer (its watchdog timed out): only the newest
can still be answered, :meth:`StepSynchroniser.skip_stale` drops the others.

    sync = StepSynchroniser(("/jr3/wrench", "/trajectory/desired"), "/tracker/features",
                            vision_delay_ns=30_000_000, sync_timeout_s=2.0,
                            first_sample_timeout_s=0.2, has_publisher=lambda topic: True)
    verdict = sync.state(k, js, wall)        # "ok", "ignored", "back" or "jump" (restarted)
    sync.sample("/jr3/wrench", k, value)     # a per-step input's sample of step k
    sync.announce(capture_ns)                # camera_info; False: not a frame of this run
    sync.result(capture_ns, features)        # the frame's result
    skipped = sync.skip_stale()              # states stepped past without an answer
    while (step := sync.next_step(wall)) is not None:
        ...  # answer step.state with step.inputs, then fuse step.frames in order
"""

from __future__ import annotations

import bisect
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

NS = 1_000_000_000
#: state verdicts (:meth:`StepSynchroniser.state`)
OK, IGNORED, BACK, JUMP = "ok", "ignored", "back", "jump"
#: At most this many samples per input and frame results waiting (a publisher of stamps that
#: never become a step cannot grow them without bound: the oldest goes first).
MAX_PENDING = 256


@dataclass(frozen=True, slots=True)
class Step:
    """A state to answer now, with what to answer it with."""

    stamp_ns: int
    state: Any
    #: each per-step input's sample of this step; None: none came (use the latest one)
    inputs: dict[str, Any]
    #: the frames due after this step, in capture order: (capture ns, result or None if the
    #: result never came: vision is lost)
    frames: list[tuple[int, Any]]
    #: the inputs the step goes ahead without (now taken as absent until they send again)
    missing: tuple[str, ...] = ()
    #: [s] how long they were waited for (0.0: not at all)
    waited_s: float = 0.0
    #: wall time of the first state since start, restart or reset: on its first answer only
    first_state_wall: float | None = None


class StepSynchroniser:
    """When a lockstep state can be answered (see the module doc).

    ``inputs`` are the per-step inputs and ``frames`` the input of the camera frames' results,
    by name (the names come back in :attr:`Step.missing` and key :attr:`Step.inputs`).
    ``has_publisher(name)`` says whether an input has a publisher at all; it is asked only
    about an input missing and not received yet since start, restart or reset.
    """

    def __init__(
        self,
        inputs: Iterable[str],
        frames: str,
        *,
        vision_delay_ns: int = 0,
        sync_timeout_s: float = 2.0,
        first_sample_timeout_s: float = 0.2,
        has_publisher: Callable[[str], bool] = lambda name: True,
    ) -> None:
        self.inputs = tuple(inputs)
        self.frames = frames
        self.has_publisher = has_publisher
        self.configure(vision_delay_ns, sync_timeout_s, first_sample_timeout_s)
        self.reset()

    def configure(
        self, vision_delay_ns: int, sync_timeout_s: float, first_sample_timeout_s: float
    ) -> None:
        """Set the delay and the waits (they may change between steps)."""
        if vision_delay_ns < 0:
            raise ValueError(f"vision_delay_ns must be >= 0, got {vision_delay_ns}")
        self.vision_delay_ns = int(vision_delay_ns)
        self.sync_timeout_s = float(sync_timeout_s)
        self.first_sample_timeout_s = float(first_sample_timeout_s)

    def reset(self) -> None:
        """Forget the run (start, restart or reset)."""
        self._states: dict[int, Any] = {}
        self._samples: dict[str, dict[int, Any]] = {name: {} for name in self.inputs}
        self._announced: list[int] = []  # capture stamps, sorted (a repeat is kept)
        self._results: dict[int, Any] = {}
        self._waiting_since: float | None = None
        self._seen: set[str] = set()  # inputs received since start, restart or reset
        self._absent: set[str] = set()  # inputs that timed out and sent nothing since
        self.skipped = 0  # states the simulator stepped past without an answer
        self._first_wall: float | None = None
        self._answered = False  # a state answered since start, restart or reset
        self._last_state_ns: int | None = None
        self._jump_to: int | None = None  # a state more than a second ahead, held in doubt

    # ---- what the controller reads back -------------------------------------------------
    @property
    def last_state_ns(self) -> int | None:
        """The stamp of the run's last state (None before its first)."""
        return self._last_state_ns

    @property
    def announced(self) -> list[int]:
        """Capture stamps announced and not due yet, sorted."""
        return self._announced

    @property
    def results(self) -> dict[int, Any]:
        """Frame results by capture stamp, not taken yet."""
        return self._results

    # ---- inputs ----------------------------------------------------------------------------
    def state(self, stamp_ns: int, state: Any, wall: float) -> str:
        """A state stamped ``stamp_ns``, received at ``wall`` [s]. Returns

        * ``"ok"``: the run's next state, kept to be answered;
        * ``"ignored"``: stale, repeated, or more than a second ahead (held in doubt);
        * ``"back"``: a second or more before the last: the synchroniser restarted, the state
          is the new run's first;
        * ``"jump"``: less than a second after a state held in doubt: likewise.
        """
        k = int(stamp_ns)
        last = self._last_state_ns
        verdict = OK
        if last is not None and k + NS <= last:
            verdict = BACK
        elif (
            last is not None
            and k > last + NS
            and self._jump_to is not None
            and 0 < k - self._jump_to <= NS
        ):
            verdict = JUMP  # the clock did jump (or a stray old stamp restarted us)
        elif last is not None and not last < k <= last + NS:
            self._jump_to = k if k > last else None
            return IGNORED
        if verdict != OK:
            self.reset()
        self._jump_to = None
        self._last_state_ns = k
        self._states[k] = state
        if self._first_wall is None:
            self._first_wall = wall
        return verdict

    def sample(self, name: str, stamp_ns: int, value: Any) -> bool:
        """Input ``name``'s sample of the step stamped ``stamp_ns`` (``value`` is not None).
        False: a second or more from the run's last state, so of no step of this run (a
        restart forgets the buffers anyway); it is not kept."""
        self._heard(name)
        return self._keep(self._samples[name], int(stamp_ns), value)

    def announce(self, capture_ns: int) -> bool:
        """A frame captured at ``capture_ns`` (its result will follow). False: it is a second
        or more from the run's last state and is ignored (a frame from the past would be
        waited for forever, one from the far future never be due)."""
        k = int(capture_ns)
        last = self._last_state_ns
        if last is not None and not last - NS < k <= last + NS:
            return False
        bisect.insort(self._announced, k)
        return True

    def result(self, capture_ns: int, value: Any) -> bool:
        """The result of the frame captured at ``capture_ns`` (``value`` is not None). False:
        a second or more from the run's last state (its frame cannot be announced), not kept.
        A result whose frame is never announced is dropped once it is a second old."""
        self._heard(self.frames)
        return self._keep(self._results, int(capture_ns), value)

    def _keep(self, buf: dict[int, Any], k: int, value: Any) -> bool:
        last = self._last_state_ns
        if last is not None and not last - NS < k <= last + NS:
            return False
        buf[k] = value
        if len(buf) > MAX_PENDING:
            del buf[min(buf)]
        return True

    def _heard(self, name: str) -> None:
        self._seen.add(name)
        self._absent.discard(name)

    # ---- decisions -------------------------------------------------------------------------
    def skip_stale(self) -> int:
        """Drop every waiting state but the newest (the last one taken, :attr:`last_state_ns`):
        the simulator publishes state k + 1 only after the answer to k, so more than one
        waiting means it stepped on without us. Returns how many were dropped."""
        if len(self._states) <= 1:
            return 0
        newest = max(self._states)
        stale = [k for k in self._states if k < newest]
        for k in stale:
            del self._states[k]
        self.skipped += len(stale)
        self._waiting_since = None
        return len(stale)

    def next_step(self, wall: float) -> Step | None:
        """The oldest waiting state if it can be answered at ``wall`` [s], else None (nothing
        waiting, or an input missing and still waited for). The step is taken: its samples
        and due frames are removed, older samples dropped."""
        if not self._states:
            return None
        k = min(self._states)
        missing = [name for name in self.inputs if k not in self._samples[name]]
        n_due = bisect.bisect_right(self._announced, k - self.vision_delay_ns)
        due = self._announced[:n_due]
        results = self._results
        if any(s not in results for s in due):
            missing.append(self.frames)
        waited = 0.0
        if missing:
            if self._waiting_since is None:
                self._waiting_since = wall
            waited = self._patience(missing)
            if wall - self._waiting_since < waited:
                return None
            self._absent.update(missing)
        self._waiting_since = None
        inputs = {}
        for name, buf in self._samples.items():
            inputs[name] = buf.pop(k, None)
            for old in [s for s in buf if s < k]:  # drop anything older than this step
                del buf[old]
        del self._announced[:n_due]
        frames = [(s, results.pop(s, None)) for s in due]
        for old in [s for s in results if s <= k - NS]:  # never announced: no longer can be
            del results[old]
        first = None
        if not self._answered:
            first, self._answered = self._first_wall, True
        return Step(
            stamp_ns=k,
            state=self._states.pop(k),
            inputs=inputs,
            frames=frames,
            missing=tuple(missing),
            waited_s=waited,
            first_state_wall=first,
        )

    def _patience(self, missing: list[str]) -> float:
        """[s] how long to wait for the ``missing`` inputs (the module doc)."""
        wait = 0.0
        for name in missing:
            if name in self._absent:
                continue
            if name in self._seen:
                return self.sync_timeout_s
            if self.has_publisher(name):
                wait = self.first_sample_timeout_s
        return wait
