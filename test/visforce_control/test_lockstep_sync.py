"""visforce_control.lockstep_sync.StepSynchroniser: when the controller answers a lockstep
state (no ROS: stamps in ns, wall times passed in)."""

from __future__ import annotations

import pytest
from fuzz import FUZZ
from hypothesis import Phase, given, settings
from hypothesis import strategies as st

from visforce_control.lockstep_sync import BACK, IGNORED, JUMP, NS, OK, StepSynchroniser

pytestmark = pytest.mark.unit
MS = 1_000_000
W, D, F = "/jr3/wrench", "/trajectory/desired", "/tracker/features"
DELAY = 30 * MS
TIMEOUT, FIRST = 2.0, 0.25  # (sums with the wall times below are exact)


def _sync(**kw) -> StepSynchroniser:
    kw = {
        "vision_delay_ns": DELAY,
        "sync_timeout_s": TIMEOUT,
        "first_sample_timeout_s": FIRST,
        **kw,
    }
    return StepSynchroniser((W, D), F, **kw)


def _steps(sync: StepSynchroniser, wall: float = 0.0) -> list:
    out = []
    while (step := sync.next_step(wall)) is not None:
        out.append(step)
    return out


def _run(sync: StepSynchroniser, ms: int, wall: float = 0.0) -> list:
    """The inputs of the step at ``ms`` [ms], all of them; the steps answered then."""
    sync.sample(W, ms * MS, f"w{ms}")
    sync.sample(D, ms * MS, f"d{ms}")
    assert sync.state(ms * MS, f"s{ms}", wall) == OK
    return _steps(sync, wall)


# ---- in-order inputs: each state answered exactly once, as soon as its inputs are in ----------
@settings(FUZZ, max_examples=60, phases=[Phase.generate, Phase.shrink])  # (explain: slow)
@given(n=st.integers(1, 80), period=st.integers(1, 40), data=st.data())
def test_in_order_inputs_step_exactly_once_per_state(n, period, data) -> None:
    """A run of n 1 ms steps: a frame every ``period`` steps, announced at its capture step,
    its features up to the delay later; each step's state, wrench, desired sample and the
    features arriving then, in any order. Each state is answered once, at the input that
    completes it, with its own samples; each frame after the step it falls due at."""
    sync = _sync()
    frames = list(range(0, n, period))  # capture steps (= ms)
    arrive: dict[int, list[int]] = {}
    lag = st.one_of(st.sampled_from([0, DELAY // MS]), st.integers(0, DELAY // MS))
    for c in frames:  # (at the delay: in the step the frame falls due at)
        arrive.setdefault(c + data.draw(lag), []).append(c)
    received: set = set()
    got: dict[int, object] = {}

    def ready(k: int) -> bool:
        need = {("state", k), ("sample", W, k), ("sample", D, k)}
        need |= {("result", c) for c in frames if c * MS <= k * MS - DELAY}
        return need <= received

    for k in range(n):
        if k in frames:
            assert sync.announce(k * MS)
        step_inputs = [("state", k), ("sample", W, k), ("sample", D, k)]
        step_inputs += [("result", c) for c in arrive.get(k, [])]
        for ev in data.draw(st.permutations(step_inputs)):
            if ev[0] == "state":
                assert sync.state(k * MS, f"s{k}", 0.0) == OK
            elif ev[0] == "sample":
                sync.sample(ev[1], k * MS, f"{ev[1]}{k}")
            else:
                sync.result(ev[1] * MS, f"f{ev[1]}")
            received.add(ev)
            steps = _steps(sync)
            assert [s.stamp_ns for s in steps] == ([k * MS] if ready(k) and k not in got else [])
            for s in steps:
                got[k] = s
                assert s.state == f"s{k}" and s.inputs == {W: f"{W}{k}", D: f"{D}{k}"}
                assert s.missing == () and s.waited_s == 0.0
        assert k in got  # answered within its own step: the sim's next state may follow
    taken = [c for s in got.values() for c, _ in s.frames]
    assert taken == sorted(set(taken))  # in capture order, each once
    assert taken == [c * MS for c in frames if c * MS <= (n - 1) * MS - DELAY]
    for k, s in got.items():  # each frame after the step it fell due at, with its result
        for c, value in s.frames:
            assert (k - 1) * MS - DELAY < c <= k * MS - DELAY
            assert value == f"f{c // MS}"
    assert sync.skipped == 0 and sync.next_step(1e9) is None


def test_a_frame_not_due_yet_is_not_waited_for() -> None:
    sync = _sync()
    assert _run(sync, 0)[0].frames == []
    sync.announce(1 * MS)  # due at step 31
    for k in range(1, 31):
        assert len(_run(sync, k)) == 1, k
    sync.sample(W, 31 * MS, 0)
    sync.sample(D, 31 * MS, 0)
    sync.state(31 * MS, "s31", 0.0)
    assert _steps(sync, 0.0) == []  # due now: waited for
    sync.result(1 * MS, "f")
    (step,) = _steps(sync, 0.0)
    assert step.frames == [(1 * MS, "f")]


def test_frames_due_together_are_taken_in_capture_order() -> None:
    sync = _sync()
    _run(sync, 0)
    for c in (20, 0, 10):  # announced out of order
        sync.announce(c * MS)
    for c in (10, 20, 0):  # and their features likewise
        sync.result(c * MS, f"f{c}")
    (step,) = _run(sync, 60)  # (the sim stepped on: all three fall due at once)
    assert step.frames == [(0, "f0"), (10 * MS, "f10"), (20 * MS, "f20")]
    assert sync.announced == [] and sync.results == {}


# ---- a missing frame is waited for up to the timeout, then the step goes ahead --------------
def test_a_missing_frame_older_than_the_delay_is_waited_for_then_given_up() -> None:
    sync = _sync()
    sync.announce(0)
    sync.result(0, "f0")  # the tracker has been sending
    for k in range(30):
        assert _run(sync, k)[0].frames == [], k  # frame 0 falls due at 30 ms
    assert _run(sync, 30)[0].frames == [(0, "f0")]
    sync.announce(33 * MS)  # captured; its features never come
    for k in range(31, 63):
        assert _run(sync, k)[0].frames == [], k
    sync.sample(W, 63 * MS, "w")
    sync.sample(D, 63 * MS, "d")
    assert sync.state(63 * MS, "s63", 10.0) == OK
    assert sync.next_step(10.0) is None  # waited for from now on
    assert sync.next_step(10.0 + TIMEOUT - 1e-6) is None
    step = sync.next_step(10.0 + TIMEOUT)
    assert step is not None and (step.stamp_ns, step.state) == (63 * MS, "s63")
    assert step.missing == (F,) and step.waited_s == TIMEOUT
    assert step.frames == [(33 * MS, None)]  # given up: vision is lost
    assert step.inputs == {W: "w", D: "d"}
    # absent now: the next missing frame is not waited for at all ...
    sync.announce(34 * MS)
    (step,) = _run(sync, 64, wall=20.0)
    assert step.missing == (F,) and step.waited_s == 0.0 and step.frames == [(34 * MS, None)]
    # ... until the tracker sends again
    sync.announce(35 * MS)
    sync.result(35 * MS, "f35")
    sync.announce(36 * MS)
    assert _run(sync, 65, wall=30.0)[0].frames == [(35 * MS, "f35")]
    assert _run(sync, 66, wall=30.0) == []
    assert sync.next_step(30.0 + TIMEOUT).frames == [(36 * MS, None)]


def test_a_missing_per_step_input_is_waited_for_then_the_latest_is_used() -> None:
    sync = _sync()
    _run(sync, 0)
    sync.sample(D, 1 * MS, "d1")
    sync.state(1 * MS, "s1", 5.0)
    assert sync.next_step(5.0) is None
    assert sync.next_step(5.0 + TIMEOUT / 2) is None
    sync.sample(W, 1 * MS, "w1")  # arrives in time
    step = sync.next_step(5.0 + TIMEOUT / 2)
    assert step.inputs == {W: "w1", D: "d1"} and step.missing == ()
    sync.sample(W, 2 * MS, "w2")
    sync.state(2 * MS, "s2", 9.0)
    assert sync.next_step(9.0) is None
    assert sync.next_step(9.0 + TIMEOUT - 1e-6) is None
    step = sync.next_step(9.0 + TIMEOUT)
    assert step.inputs == {W: "w2", D: None}  # None: the caller uses its latest
    assert step.missing == (D,) and step.waited_s == TIMEOUT
    sync.state(3 * MS, "s3", 20.0)  # the designer is absent: not waited for
    sync.sample(W, 3 * MS, "w3")
    (step,) = _steps(sync, 20.0)
    assert step.missing == (D,) and step.waited_s == 0.0


def test_older_samples_are_dropped_once_a_step_is_answered() -> None:
    sync = _sync()
    for k in (0, 1, 2):
        sync.sample(W, k * MS, k)
    sync.sample(D, 2 * MS, "d")
    sync.state(2 * MS, "s2", 0.0)
    (step,) = _steps(sync)
    assert step.inputs == {W: 2, D: "d"}
    assert sync._samples == {W: {}, D: {}}  # (internal) samples 0 and 1 went with step 2
    sync.state(3 * MS, "s3", 0.0)
    assert sync.next_step(0.0) is None
    step = sync.next_step(TIMEOUT)
    assert step.inputs == {W: None, D: None}
    for k in range(4, 2000):  # samples for states that never come are not kept either
        sync.sample(W, k * MS, k)
        sync.sample(D, k * MS, k)
        if k % 100 == 0:
            sync.state(k * MS, k, 0.0)
            assert _steps(sync, 0.0)
    assert max(map(len, sync._samples.values())) < 100


# ---- the first-sample timeout: an input not received since start, restart or reset ---------
def test_an_input_never_received_is_waited_for_the_first_sample_timeout() -> None:
    publishers = {W: True, D: True, F: True}
    sync = _sync(has_publisher=lambda topic: publishers[topic])
    sync.sample(W, 0, "w0")
    sync.state(0, "s0", 1.0)  # no desired sample yet: maybe sent before we matched
    assert sync.next_step(1.0) is None
    assert sync.next_step(1.0 + FIRST - 1e-6) is None
    step = sync.next_step(1.0 + FIRST)
    assert step.missing == (D,) and step.waited_s == FIRST
    # an input that has sent is waited for the full timeout, whatever else is missing
    sync.sample(D, 1 * MS, "d1")
    sync.state(2 * MS, "s2", 3.0)  # neither the wrench (sent before) nor the desired sample
    assert sync.next_step(3.0) is None
    assert sync.next_step(3.0 + FIRST) is None
    assert sync.next_step(3.0 + TIMEOUT).missing == (W, D)
    # without a publisher: not waited for at all
    sync.reset()
    publishers[D] = False
    sync.sample(W, 0, "w0")
    sync.state(0, "s0", 5.0)
    step = sync.next_step(5.0)
    assert step.missing == (D,) and step.waited_s == 0.0
    # features never received: a due frame is waited for the first-sample timeout too
    sync.reset()
    sync.announce(0)
    sync.sample(W, 30 * MS, 0)
    sync.sample(D, 30 * MS, 0)
    sync.state(30 * MS, "s", 7.0)
    assert sync.next_step(7.0) is None
    assert sync.next_step(7.0 + FIRST / 2) is None
    step = sync.next_step(7.0 + FIRST)
    assert step.missing == (F,) and step.waited_s == FIRST and step.frames == [(0, None)]


def test_a_reset_forgets_what_was_received_and_what_timed_out() -> None:
    sync = _sync()
    _run(sync, 0)
    sync.state(1 * MS, "s1", 0.0)
    sync.sample(D, 1 * MS, "d")
    assert sync.next_step(0.0) is None
    assert sync.next_step(TIMEOUT).missing == (W,)  # the wrench is absent now
    sync.reset()
    assert sync.last_state_ns is None and sync.skipped == 0
    sync.sample(D, 0, "d")
    sync.state(0, "s0", 10.0)
    assert sync.next_step(10.0) is None  # neither seen nor absent: the first-sample wait
    assert sync.next_step(10.0 + FIRST).waited_s == FIRST


# ---- stale queued states ---------------------------------------------------------------------
def test_stale_queued_states_are_skipped_for_the_newest() -> None:
    sync = _sync()
    _run(sync, 0)
    for k in (1, 2, 3):  # the sim stepped on without us (its watchdog)
        sync.sample(W, k * MS, f"w{k}")
        assert sync.state(k * MS, f"s{k}", 0.0) == OK
    assert sync.next_step(0.0) is None  # (the oldest still waits for its desired sample)
    assert sync.skip_stale() == 2 and sync.skipped == 2
    assert sync.skip_stale() == 0
    sync.sample(D, 3 * MS, "d3")
    (step,) = _steps(sync)
    assert (step.stamp_ns, step.state, step.inputs) == (3 * MS, "s3", {W: "w3", D: "d3"})
    assert _steps(sync, 1e6) == []  # states 1 and 2 are never answered


def test_skipping_restarts_the_wait_of_the_newest() -> None:
    sync = _sync()
    _run(sync, 0)
    sync.state(1 * MS, "s1", 0.0)
    assert sync.next_step(0.0) is None  # waiting since 0.0
    sync.state(2 * MS, "s2", 1.9)
    assert sync.skip_stale() == 1
    assert sync.next_step(1.9) is None
    assert sync.next_step(TIMEOUT) is None  # the wait of state 2 began at 1.9
    assert sync.next_step(1.9 + TIMEOUT).stamp_ns == 2 * MS


# ---- state stamps: time going back restarts; a jump ahead is confirmed by the next state -----
def test_time_going_back_a_second_or_more_restarts() -> None:
    sync = _sync()
    for ms in (0, 1, 2, 900, 1800, 2000):  # forward by at most a second: the run's next
        assert len(_run(sync, ms)) == 1, ms
    last = 2000 * MS
    sync.announce(last - 5 * MS)
    sync.result(last - 5 * MS, "old")
    sync.sample(W, last + MS, "early")
    assert sync.state(last - NS + 1, "x", 0.0) == IGNORED  # less than a second back: stale
    assert sync.state(last, "x", 0.0) == IGNORED  # a repeat
    assert sync.last_state_ns == last
    assert sync.state(last - NS, "s0", 3.0) == BACK  # the sim restarted
    assert sync.last_state_ns == last - NS
    assert sync.announced == [] and sync.results == {}  # the old run's frames forgotten
    sync.sample(D, last - NS, "d")
    assert sync.next_step(3.0) is None  # no wrench since the restart: the first-sample wait
    step = sync.next_step(3.0 + FIRST)
    assert step.state == "s0" and step.inputs == {W: None, D: "d"} and step.missing == (W,)
    assert step.first_state_wall == 3.0  # the first answer since the restart


def test_a_jump_ahead_is_taken_only_when_the_next_state_confirms_it() -> None:
    sync = _sync()
    _run(sync, 0)
    far = 5 * NS
    assert sync.announce(NS // 2)
    assert sync.state(NS + 1, "x", 0.0) == IGNORED  # more than a second ahead: held in doubt
    assert sync.state(NS + 1, "x", 0.0) == IGNORED  # a repeat confirms nothing
    assert sync.state(far, "x", 0.0) == IGNORED  # far from the one in doubt: in doubt instead
    assert sync.last_state_ns == 0 and sync.announced == [NS // 2]
    assert sync.state(far + NS, "y", 0.0) == JUMP  # at most a second after it: restart
    assert sync.last_state_ns == far + NS and sync.announced == []
    assert sync.state(far + NS + MS, "z", 0.0) == OK
    # a stale state clears the one in doubt
    assert sync.state(far + 3 * NS, "x", 0.0) == IGNORED
    assert sync.state(far + NS, "x", 0.0) == IGNORED
    assert sync.state(far + 3 * NS + MS, "x", 0.0) == IGNORED
    assert sync.state(far + 3 * NS + 2 * MS, "x", 0.0) == JUMP


def test_frames_are_announced_only_near_the_run() -> None:
    sync = _sync()
    assert sync.announce(123 * NS)  # before the first state: anything
    sync = _sync()
    _run(sync, 0)
    last = sync.last_state_ns
    assert not sync.announce(last - NS) and not sync.announce(last + NS + 1)
    assert sync.announce(last - NS + 1) and sync.announce(last + NS)
    assert sync.announced == [last - NS + 1, last + NS]


def test_the_first_answer_reports_the_first_state_wall_once() -> None:
    sync = _sync()
    sync.sample(W, 0, 0)
    sync.sample(D, 0, 0)
    sync.state(0, "s0", 4.0)
    assert sync.next_step(4.5).first_state_wall == 4.0
    assert _run(sync, 1, wall=6.0)[0].first_state_wall is None
    sync.reset()
    assert _run(sync, 0, wall=8.0)[0].first_state_wall == 8.0


def test_the_delay_and_waits_can_change_between_steps() -> None:
    sync = _sync()
    sync.announce(0)
    _run(sync, 0)
    sync.configure(0, 1.0, 0.1)  # frame 0 is due now
    sync.result(0, "f")
    assert _run(sync, 1)[0].frames == [(0, "f")]
    sync.state(2 * MS, "s", 0.0)
    assert sync.next_step(0.0) is None
    assert sync.next_step(1.0).waited_s == 1.0
    with pytest.raises(ValueError):
        sync.configure(-1, 1.0, 0.1)


def test_the_module_needs_no_ros() -> None:
    import subprocess
    import sys

    code = "import sys, visforce_control.lockstep_sync; print('rclpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


# ---- hostile stamps: the buffers stay bounded ----------------------------------------------
def test_samples_and_results_a_second_or_more_from_the_run_are_not_kept() -> None:
    sync = _sync()
    assert _run(sync, 0) and _run(sync, 1)  # the run is at 1 ms
    for far in (1 * MS + NS + 1, 1 * MS - NS, 10**18, -(10**15)):
        assert not sync.sample(W, far, "x") and not sync.result(far, "x")
    assert sync.sample(W, 2 * MS, "w2") and sync.result(1 * MS, "f1")
    assert far not in sync.results and list(sync.results) == [1 * MS]
    assert sync.sample(W, 1 * MS + NS, "edge")  # (last - 1 s, last + 1 s]: kept


def test_results_of_frames_never_announced_are_dropped_a_second_on() -> None:
    sync = _sync()
    _run(sync, 0)
    for ms in range(1, 50):  # features for frames no camera_info ever announced
        assert sync.result(ms * MS + 7, f"f{ms}")
        _run(sync, ms)
    assert len(sync.results) == 49
    for ms in range(50, 1003):
        _run(sync, ms)  # the run moves on: at 1002 ms, the results of 2 ms and before go
    assert sorted(sync.results) == [ms * MS + 7 for ms in range(2, 50)]


def test_many_distinct_stamps_inside_the_window_are_capped() -> None:
    from visforce_control.lockstep_sync import MAX_PENDING

    sync = _sync()
    _run(sync, 0)
    for i in range(1, 5 * MAX_PENDING):
        sync.result(i * 1000, i)  # within the second after the run's last state
        sync.sample(D, NS - i, i)
    assert len(sync.results) == MAX_PENDING and min(sync.results) == 4 * MAX_PENDING * 1000
    assert len(sync._samples[D]) == MAX_PENDING  # (private: the buffer itself)
