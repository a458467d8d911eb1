"""Kill and restart: the eye-in-hand graph as one process per node (lockstep), one node
SIGKILLed mid-run and started again. While it is gone the sim keeps the robot safe (zero
velocity reached within the acceleration limits, nothing beyond the joint ranges); once it is
back the loop closes again (measured from the restarted node's ready line to the first step
the sim takes on a command it answers, printed; asserted within CLOSE_BOUND_S, i.e. without
lockstep timeouts); a restarted sim (time going back) is followed by the others."""

from __future__ import annotations

import signal
import sys
import threading
import time

import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy

from visforce_runtime.testing import wait_for

NS = 1_000_000_000
A_MAX = 10.0  # [rad/s^2] config/eih_sim.yaml
DT = 1e-3
DEBUG = False
# the loop closes again within this of the restarted node's ready line: not after lockstep
# timeouts (5 s each in config/arm.yaml). The figure itself (the 0.5 s target of a restart,
# from the subscriptions matching) is printed for the README, not asserted: it includes DDS
# discovery, which takes up to seconds on a loaded 2-core machine
CLOSE_BOUND_S = 5.0
RELIABLE = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
Q_MIN = np.array([-np.pi, -2.2689280275926285, -2.530727415391778, -4.71238898038469,
                  -2.007128639793479, -4.71238898038469])  # fmt: skip
Q_MAX = np.array([np.pi, 2.5743606466916362, 2.530727415391778, 4.71238898038469,
                  2.443460952792061, 4.71238898038469])  # fmt: skip
READY = {"sim": "station ready", "servo": "servo ready", "arm": "arm ready",
         "point_tracker": "point tracker ready"}  # fmt: skip


@pytest.fixture(scope="module")
def goal(tmp_path_factory):
    from test_integration_sipvs import _goal_file

    path = tmp_path_factory.mktemp("goal") / "goal.yaml"
    _goal_file(path)
    return path


def commands(root, goal) -> dict[str, list[str]]:
    run = [sys.executable, "-m", "visforce_cli.cli", "run"]
    cfg = root / "config"
    ns = ["--ros-args", "-r", "__ns:=/eih"]
    return {
        "sim": [*run, "visforce_sim", "eih_sim", *ns, "--params-file", str(cfg / "eih_sim.yaml"),
                "-p", "max_duration_s:=120.0", "-p", "lockstep.command_timeout_s:=0.25",
                "-p", "lockstep.wait_for_image_subscribers:=1"],
        "point_tracker": [*run, "visforce_vision", "point_tracker", *ns,
                          "--params-file", str(cfg / "point_tracker.yaml")],
        "servo": [*run, "visforce_control", "servo", *ns, "--params-file",
                  str(cfg / "servo.yaml"), "-p", f"goal_file:={goal}"],
        "arm": [*run, "visforce_control", "arm", *ns, "--params-file", str(cfg / "arm.yaml"),
                "-p", "joint_limit_policy:=freeze"],
    }  # fmt: skip


class Proc:
    """A node's process with its output read (time-stamped) in a thread."""

    def __init__(self, ros, name: str, cmd: list[str]) -> None:
        self.name, self.lines = name, []
        self.proc = ros.start(cmd)
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append((time.monotonic(), line))

    def ready_at(self) -> float | None:
        return next((t for t, s in self.lines if READY[self.name] in s), None)

    def tail(self) -> str:
        return "".join(s for _, s in self.lines[-15:])


class Truth:
    """Every /eih/sim/ground_truth with its arrival time."""

    def __init__(self, node) -> None:
        from visforce_msgs.msg import EyeInHandGroundTruth

        self.msgs: list = []
        self.lock = threading.Lock()
        node.create_subscription(EyeInHandGroundTruth, "/eih/sim/ground_truth", self._cb, RELIABLE)

    def _cb(self, m) -> None:
        with self.lock:
            self.msgs.append((time.monotonic(), m))

    def since(self, t0: float) -> list:
        with self.lock:
            return [(t, m) for t, m in self.msgs if t >= t0]

    def moving(self, t0: float):
        """Arrival and message of the first state after t0 with the robot moving."""
        return next(((t, m) for t, m in self.since(t0) if np.any(np.abs(m.q_dot) > 1e-6)), None)


class Outputs:
    """Arrival times of what each node publishes into the loop (its first output after a
    restart: its subscriptions matched and it answered)."""

    TOPICS = {"servo": "/eih/twist_cmd", "arm": "/eih/joint_velocity_cmd",
              "point_tracker": "/eih/features", "sim": "/eih/joint_states"}  # fmt: skip

    def __init__(self, node) -> None:
        from geometry_msgs.msg import TwistStamped
        from sensor_msgs.msg import JointState

        from visforce_msgs.msg import ImageFeatures, JointVelocityCommand

        types = {"servo": TwistStamped, "arm": JointVelocityCommand,
                 "point_tracker": ImageFeatures, "sim": JointState}  # fmt: skip
        self.times: dict[str, list[float]] = {n: [] for n in types}
        for n, typ in types.items():
            node.create_subscription(
                typ,
                self.TOPICS[n],
                lambda _m, n=n: self.times[n].append(time.monotonic()),
                RELIABLE,
            )

    def first(self, name: str, t0: float) -> float | None:
        return next((t for t in list(self.times[name]) if t >= t0), None)


def trace(msgs: list, t0: float) -> None:
    """Print every 10th state: arrival, step, watchdog state, largest |q_dot| (DEBUG)."""
    for t, m in msgs[::10]:
        k = m.header.stamp.sec * 1000 + m.header.stamp.nanosec // 1_000_000
        print(f"{t - t0:.3f} s k={k} wd={m.watchdog_state} |qd|={np.abs(m.q_dot).max():.4f}")


def check_safe(msgs: list) -> float:
    """Within the limits all along; returns the sim time [s] from the first state to rest."""
    q = np.array([m.q for _, m in msgs])
    qd = np.array([m.q_dot for _, m in msgs])
    steps = np.array([(m.header.stamp.sec * NS + m.header.stamp.nanosec) // 1_000_000
                      for _, m in msgs])  # fmt: skip
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(qd))
    assert np.all(q >= Q_MIN - 1e-9) and np.all(q <= Q_MAX + 1e-9), "beyond a joint range"
    consecutive = np.diff(steps) == 1
    dv = np.abs(np.diff(qd, axis=0))[consecutive]
    assert np.all(dv <= A_MAX * DT + 1e-9), f"acceleration {dv.max() / DT:.2f} rad/s^2"
    rest = np.flatnonzero(np.all(np.abs(qd) < 1e-9, axis=1))
    assert rest.size, f"never at rest: |q_dot| {np.abs(qd[-1]).max():.3g} at the end"
    return (steps[rest[0]] - steps[0]) * DT


@pytest.mark.integration
@pytest.mark.timeout(150)
@pytest.mark.parametrize(
    "victim",
    [
        "servo",
        "arm",
        "point_tracker",
        "sim",
    ],
)
def test_a_killed_node_leaves_the_robot_safe_and_its_restart_closes_the_loop(
    ros, root, goal, victim
) -> None:
    cmds = commands(root, goal)
    probe = ros.node("restart_probe")
    truth, outputs = Truth(probe), Outputs(probe)
    procs = {n: Proc(ros, n, c) for n, c in cmds.items()}
    # the run is servoing: the robot moving under the servo's twist
    assert wait_for(lambda: truth.moving(0.0) is not None and len(truth.msgs) > 300, 60.0), {
        n: p.tail() for n, p in procs.items()
    }
    time.sleep(0.3)
    t_kill = time.monotonic()
    ros.stop(procs[victim].proc, signal.SIGKILL)
    if victim != "sim":  # gone: the sim keeps the robot safe
        wait_for(lambda: (g := truth.since(t_kill)) and len(g) > 200
                 and np.all(np.abs(g[-1][1].q_dot) < 1e-9), 10.0)  # fmt: skip
    time.sleep(0.5)
    gone = truth.since(t_kill)
    if victim != "sim":
        assert len(gone) > 50, f"the sim stalled while {victim} was gone"
        if DEBUG:
            trace(gone, t_kill)
            print("".join(s for _, s in procs["arm"].lines[-40:]))
            print("".join(s for _, s in procs["servo"].lines[-15:]))
        rest_s = check_safe(gone)
        assert all(p.proc.poll() is None for n, p in procs.items() if n != victim)
    t_restart = time.monotonic()
    procs[victim] = Proc(ros, victim, cmds[victim])
    assert wait_for(lambda: procs[victim].ready_at() is not None, 30.0), procs[victim].tail()
    ready = procs[victim].ready_at()
    if victim == "sim":  # a new run: time went back to 0; the others follow it
        got = wait_for(lambda: truth.moving(ready), 30.0)
        assert got, "\n".join(f"---- {n}\n{p.tail()}" for n, p in procs.items())
        closed = got[0] - ready
        print(f"\n[restart] sim: ready -> loop closed (robot moving, t = "
              f"{got[1].header.stamp.sec + got[1].header.stamp.nanosec / 1e9:.3f} s of the new "
              f"run) in {closed:.3f} s")  # fmt: skip
        assert got[1].header.stamp.sec < 5, "the new run does not start from 0"
        assert closed < 10.0
    else:
        got = wait_for(lambda: truth.moving(ready), 10.0)
        assert got, {n: p.tail() for n, p in procs.items()}
        first = outputs.first(victim, ready)  # None: the probe matched the new node late
        if victim == "arm":  # its first command the sim took
            first = next(t for t, m in truth.since(ready) if m.watchdog_state == 0)
        elif victim == "point_tracker" and first is None:  # the servo's first answer to it
            first = outputs.first("servo", ready)
        from_ready = got[0] - ready
        after = "unseen" if first is None else f"{got[0] - first:.3f} s"
        print(
            f"\n[restart] {victim}: at rest {rest_s:.3f} s of sim time after the kill "
            f"({len(gone)} states while gone); loop closed {from_ready:.3f} s after its ready "
            f"line, {after} after its first output"
        )
        assert from_ready < CLOSE_BOUND_S, f"the loop closed {from_ready:.3f} s after ready"
        assert got[1].watchdog_state == 0
    # and it runs on: states keep coming, all within the limits
    t1 = time.monotonic()
    assert wait_for(lambda: len(truth.since(t1)) > 200, 20.0)
    after = truth.since(t_restart if victim != "sim" else ready)
    q = np.array([m.q for _, m in after])
    assert np.all(q >= Q_MIN - 1e-9) and np.all(q <= Q_MAX + 1e-9)
    assert all(p.proc.poll() is None for p in procs.values()), {
        n: p.tail() for n, p in procs.items() if p.proc.poll() is not None
    }
