"""Integration: SIGKILL one node of the paper-1 graph mid-task, restart it, and check that the
robot stays safe while it is gone and that the loop closes again after the restart.

One process per node (as ``paper_demo.launch.yaml`` with ``compose:=false`` starts them: the
installed executables, the parameter files of config/), lockstep clock, the short task
(config/tasks/short_constrained.yaml). Each test starts its own graph, waits until the probe
presses on the wall in the constrained phase (sim time >= KILL_AT_S, in contact: the "slide"
segment), SIGKILLs the victim's process group, keeps it gone until the sim reports its safe
state (or GONE_MAX_S), restarts it with the same command and measures, from a probe node in
the test process:

  - detection / time to safe state: kill -> first /sim/ground_truth with the watchdog not OK
    (wall time, and the sim time that passed meanwhile);
  - matched: restart -> the probe's graph shows every endpoint the victim had before the kill
    again, from the new process (new GIDs: a SIGKILLed participant's endpoints stay in the
    graph until its lease expires, so plain counts would say "matched" at once);
  - closed loop: the first command the sim accepts again that starts a run of CLOSED_STEPS
    consecutive accepted steps (watchdog OK, consecutive stamps) at lockstep pace (within
    CLOSED_WALL_S of wall time): the sim no longer steps alone on the safe torque.

Target: a restarted controller answers within RECOVERY_S of its first state (its own log,
"first answer ... ms after the first state": its subscriptions have matched by then); the
probe sees the loop closed within CLOSE_BOUND_S of matching (that includes the time the other
processes take to discover the new endpoints, seconds on a loaded 2-core machine; before the
fix of the lockstep waits it was 11-25 s). Safety, checked while the victim is gone
(``gone_*``) and from its restart until CHECK_AFTER_S after the loop closed (``restarted_*``):
|q_dot| < SAFE_QDOT_RAD_S on both joints and the contact force < SAFE_FORCE_N. A killed sim
publishes nothing, so its "gone" figures are those of its last messages. The recorder is
restarted into a new bag (the same command refuses the existing one, as ``ros2 bag record``
does); its killed bag is repaired and read with rosbags. Every test prints one line
``[restart] {...}`` with its figures (the README's fault table) and the nodes' warnings from
the kill on, and fails with every problem found, not just the first.
"""

from __future__ import annotations

import itertools
import json
import os
import re
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy

from visforce_cli import executables
from visforce_msgs.msg import ConstrainedGroundTruth
from visforce_runtime.testing import Collector, RosTestEnv, wait_for

TASK = "config/tasks/short_constrained.yaml"
DURATION_S = 60.0  # sim max_duration_s: long enough for an outage and a recovery
KILL_AT_S = 3.9  # [s sim] in the 'slide' segment (constrained, 2-3 N on the wall)
GONE_MAX_S = 4.0  # [s wall] keep the victim gone until the safe state shows, at most this
GONE_AFTER_SAFE_S = 0.5  # [s wall] and this long in the safe state
RECOVERY_S = 0.5  # target: the restarted controller's first answer after its first state
CLOSE_BOUND_S = 5.0  # matched -> closed loop, seen from the probe (DDS discovery included)
CLOSED_STEPS = 100  # accepted steps in a row that count as a closed loop ...
CLOSED_WALL_S = 1.0  # ... within this much wall time (lockstep pace, not 1 step per timeout)
CHECK_AFTER_S = 1.0  # [s wall] safety is watched this long after the loop closed
RECOVERY_WAIT_S = 20.0  # [s wall] how long the test waits for a closed loop at all
SAFE_FORCE_N = 20.0  # contact force bound (the task asks 3 N; the touchdown peaks at ~6 N)
SAFE_QDOT_RAD_S = 1.0  # joint speed bound (the task's largest is ~0.1 rad/s)
OK = ConstrainedGroundTruth.WATCHDOG_OK
TIMEOUT = ConstrainedGroundTruth.WATCHDOG_TIMEOUT
NS = 1_000_000_000
IGNORED_TOPICS = {"/rosout", "/parameter_events"}


@pytest.fixture
def domain_id(monkeypatch: pytest.MonkeyPatch) -> int:
    """A domain outside conftest's blocks (1..192): every pytest process gives its first test
    the same id there, and a graph of 1 kHz nodes must not share it with another engineer's
    concurrent run (this test's recorder recorded their /out/* topics)."""
    did = 193 + (os.getpid() * 7 + next(_DOMAINS)) % 40  # Fast DDS: ids <= 232
    monkeypatch.setenv("ROS_DOMAIN_ID", str(did))
    return did


_DOMAINS = itertools.count()


# ---- the graph ---------------------------------------------------------------------------


def node_commands(root: Path, bag: Path) -> dict[str, list[str]]:
    """The five commands of ``paper_demo.launch.yaml compose:=false`` (``visforce launch -p``
    prints them), with the short task and a longer sim duration."""
    cfg = root / "config"

    def exe(pkg: str, name: str) -> str:
        return executables.find_executable(pkg, name)

    waits = (
        "/clock=2,/sim/ground_truth=1,/jr3/wrench=2,/camera/camera_info=3,/tracker/features=3,"
        "/trajectory/desired=2,/controller/state=1,/joint_effort_cmd=2"
    )
    return {
        "recorder": [
            exe("visforce_cli", "recorder"),
            *("--ros-args", "-r", "__node:=recorder", "-p", "all:=true"),
            *("-p", "exclude_regex:='^/clock$'", "-p", f"output:='{bag}'"),
            *("-p", "compression:=lz4", "-p", "use_sim_time:=true"),
        ],
        "tracker": [
            exe("visforce_vision", "tracker"),
            *("--ros-args", "-r", "__node:=tracker", "--params-file", str(cfg / "tracker.yaml")),
        ],
        "designer": [
            exe("visforce_control", "designer"),
            *("--ros-args", "-r", "__node:=designer"),
            *("--params-file", str(cfg / "designer.yaml"), "-p", "sim_clock:=true"),
            *("-p", f"task_file:='{root / TASK}'"),
        ],
        "controller": [
            exe("visforce_control", "controller"),
            *("--ros-args", "-r", "__node:=controller"),
            *("--params-file", str(cfg / "controller.yaml")),
            *("-p", "clock_mode:=lockstep", "-p", "theorem:=2"),
        ],
        "sim": [
            exe("visforce_sim", "sim"),
            *("--ros-args", "-r", "__node:=sim", "--params-file", str(cfg / "sim.yaml")),
            *("-p", "clock_mode:=lockstep", "-p", f"max_duration_s:={DURATION_S}"),
            *("-p", "seed:=0", "-p", "lockstep.wait_for_subscribers:=2"),
            *("-p", "lockstep.wait_for_image_subscribers:=2"),
            *("-p", f"lockstep.wait_for_topics:='{waits}'"),
        ],
    }


class Proc:
    """A node's process: its merged output collected on a thread, with wall times."""

    def __init__(self, ros: RosTestEnv, name: str, cmd: list[str]) -> None:
        self.name, self.cmd = name, cmd
        self.started = time.monotonic()
        self.proc = ros.start(cmd)
        self.lines: list[tuple[float, str]] = []
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            with self._lock:
                self.lines.append((time.monotonic(), line.rstrip("\n")))

    def text(self, since: float = 0.0) -> str:
        with self._lock:
            return "\n".join(s for t, s in self.lines if t >= since)

    def grep(self, pattern: str, since: float = 0.0) -> list[str]:
        return [s for s in self.text(since).splitlines() if re.search(pattern, s)]

    def timeline(self, t0: float, pattern: str = "", limit: int = 12) -> list[str]:
        """Lines since ``t0`` matching ``pattern``, each prefixed with its wall time - t0."""
        with self._lock:
            lines = [(t, s) for t, s in self.lines if t >= t0 and re.search(pattern, s)]
        return [f"+{t - t0:7.3f} s {self.name}: {s[:200]}" for t, s in lines[:limit]]

    def kill(self) -> float:
        """SIGKILL the process group (the node and its helpers, e.g. the sim's renderer)."""
        t = time.monotonic()
        os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait(timeout=5.0)
        self._thread.join(timeout=2.0)
        return t


@dataclass
class Sample:
    wall: float  # [s] monotonic receive time
    k: int  # step (stamp in ms)
    q_dot: tuple[float, float]
    force: float
    in_contact: bool
    watchdog: int
    rejected: int
    timeouts: int


class GroundTruth(Collector):
    """/sim/ground_truth, each message kept as a Sample with its receive time."""

    def _cb(self, msg: ConstrainedGroundTruth) -> None:
        s = msg.header.stamp
        sample = Sample(
            time.monotonic(),
            round((s.sec * NS + s.nanosec) / 1e6),
            (float(msg.q_dot[0]), float(msg.q_dot[1])),
            float(msg.normal_force),
            bool(msg.in_contact),
            int(msg.watchdog_state),
            int(msg.rejected_commands),
            int(msg.timeouts),
        )
        with self._lock:
            self.messages.append(sample)

    def since(self, wall: float) -> list[Sample]:
        with self._lock:
            return [m for m in self.messages if m.wall >= wall]

    def last(self) -> Sample | None:
        with self._lock:
            return self.messages[-1] if self.messages else None


@dataclass
class Graph:
    ros: RosTestEnv
    cmds: dict[str, list[str]]
    procs: dict[str, Proc] = field(default_factory=dict)
    dead: list[Proc] = field(default_factory=list)
    t_kill: float = 0.0

    def start(self, name: str) -> Proc:
        self.procs[name] = Proc(self.ros, name, self.cmds[name])
        return self.procs[name]

    def log(self, name: str, since: float = 0.0, tail: int = 40) -> str:
        lines = [p.text(since) for p in [*self.dead, self.procs[name]] if p.name == name]
        return "\n".join("\n".join(lines).splitlines()[-tail:])

    def tails(self, tail: int = 12) -> str:
        return "\n".join(f"--- {n}:\n{self.log(n, tail=tail)}" for n in self.procs)


def start_graph(ros: RosTestEnv, root: Path, tmp_path: Path) -> tuple[Graph, GroundTruth, Any]:
    probe = ros.node("restart_probe")
    reliable = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
    gt = GroundTruth(probe, ConstrainedGroundTruth, "/sim/ground_truth", reliable)
    graph = Graph(ros, node_commands(root, tmp_path / "bag"))
    for name in ("recorder", "tracker", "designer", "controller", "sim"):  # the sim waits
        graph.start(name)
    return graph, gt, probe


def endpoints(ros_node: Any, name: str) -> dict[tuple[str, str], set[bytes]]:
    """(topic, 'pub'|'sub') -> GIDs of node ``name``'s endpoints, as the probe's graph sees
    them (a killed node's stay until their lease expires)."""
    out: dict[tuple[str, str], set[bytes]] = {}
    for topic, _ in ros_node.get_topic_names_and_types():
        if topic in IGNORED_TOPICS:
            continue
        for kind, infos in (
            ("pub", ros_node.get_publishers_info_by_topic(topic)),
            ("sub", ros_node.get_subscriptions_info_by_topic(topic)),
        ):
            gids = {bytes(i.endpoint_gid) for i in infos if i.node_name == name}
            if gids:
                out[(topic, kind)] = gids
    return out


def rematched(ros_node: Any, name: str, before: dict[tuple[str, str], set[bytes]]) -> bool:
    """Every endpoint the node had before, present again with a new GID."""
    now = endpoints(ros_node, name)
    return all(now.get(key, set()) - old for key, old in before.items())


def closed_at(samples: list[Sample]) -> Sample | None:
    """The first sample starting CLOSED_STEPS accepted, consecutive steps within
    CLOSED_WALL_S: lockstep with a controller answering, not the sim stepping alone."""
    start = None  # index of the first sample of the current run of accepted steps
    for i, s in enumerate(samples):
        if s.watchdog != OK:
            start = None
            continue
        if start is None or s.k != samples[i - 1].k + 1:
            start = i
        first = i - CLOSED_STEPS + 1
        if first >= start and s.wall - samples[first].wall <= CLOSED_WALL_S:
            return samples[first]
    return None


def safety(samples: list[Sample], t0: float, prefix: str = "") -> dict[str, Any]:
    """The largest joint speed and contact force of ``samples``, with when (sim s, and wall s
    after ``t0``)."""
    if not samples:
        return {f"{prefix}max_abs_qdot_rad_s": 0.0, f"{prefix}max_force_N": 0.0}
    fast = max(samples, key=lambda s: max(map(abs, s.q_dot)))
    hard = max(samples, key=lambda s: s.force)
    return {
        f"{prefix}max_abs_qdot_rad_s": round(max(map(abs, fast.q_dot)), 3),
        f"{prefix}max_qdot_at": [fast.k / 1000, round(fast.wall - t0, 3)],
        f"{prefix}max_force_N": round(hard.force, 2),
        f"{prefix}max_force_at": [hard.k / 1000, round(hard.wall - t0, 3)],
    }


def kill_and_restart(
    ros: RosTestEnv, root: Path, tmp_path: Path, victim: str, restart_cmd: list[str] | None = None
) -> tuple[Graph, GroundTruth, dict[str, Any]]:
    """Start the graph, kill ``victim`` in the constrained phase, restart it; measure."""
    graph, gt, probe = start_graph(ros, root, tmp_path)

    def pressing() -> bool:
        s = gt.last()
        return s is not None and s.k >= KILL_AT_S * 1000 and s.in_contact

    assert wait_for(pressing, 120.0, 0.02), "the task never reached the wall:\n" + graph.tails()
    at_kill = gt.last()
    before = endpoints(probe, victim)
    assert before, f"no endpoints of {victim} in the graph"
    old = graph.procs[victim]
    t_kill = graph.t_kill = old.kill()
    graph.dead.append(old)

    # gone: until the sim reports its safe state (and a little longer), or GONE_MAX_S
    def safe_sample() -> Sample | None:
        return next((s for s in gt.since(t_kill) if s.watchdog != OK), None)

    safe = wait_for(safe_sample, GONE_MAX_S, 0.02)
    if safe is not None:
        wait_for(lambda: False, max(0.0, min(GONE_AFTER_SAFE_S, t_kill + GONE_MAX_S - safe.wall)))
    if restart_cmd is not None:
        graph.cmds[victim] = restart_cmd
    new = graph.start(victim)
    t_start = new.started
    matched = wait_for(lambda: rematched(probe, victim, before), 20.0, 0.01)
    t_matched = time.monotonic() if matched else None
    # the closed loop: from the restart on (the sim's watchdog may never have left OK)
    closed = wait_for(lambda: closed_at(gt.since(t_start)), RECOVERY_WAIT_S, 0.05)
    end = (closed.wall if closed else time.monotonic()) + CHECK_AFTER_S
    wait_for(lambda: time.monotonic() >= end, CHECK_AFTER_S + 1.0, 0.05)
    window = gt.since(t_kill)
    gone = [s for s in window if s.wall < t_start]
    last = gt.last()
    res: dict[str, Any] = {
        "victim": victim,
        "killed_at_sim_s": at_kill.k / 1000,
        "detected_safe_state_s": round(safe.wall - t_kill, 3) if safe else None,
        "safe_state_sim_steps_after_kill": (safe.k - at_kill.k) if safe else None,
        "watchdog_while_gone": sorted({s.watchdog for s in gone}),
        "sim_s_stepped_while_gone": round((gone[-1].k - at_kill.k) / 1000, 3) if gone else 0.0,
        "gone_s": round(t_start - t_kill, 3),
        "start_to_matched_s": round(t_matched - t_start, 3) if matched else None,
        "start_to_closed_s": round(closed.wall - t_start, 3) if closed else None,
        # 0 when the loop closed before the probe saw every endpoint again: under load the
        # probe's discovery of a new participant can lag the graph's by seconds (Fast DDS
        # re-announces a participant every 3 s); matched_late says so
        "matched_late": bool(closed and matched and closed.wall < t_matched),
        "matched_to_closed_s": (
            round(max(0.0, closed.wall - t_matched), 3) if closed and matched else None
        ),
        "closed_at_sim_s": closed.k / 1000 if closed else None,
        # counted since the kill (a restarted sim counts from 0)
        "timeouts": last.timeouts - (0 if victim == "sim" else at_kill.timeouts),
        "rejected": last.rejected - (0 if victim == "sim" else at_kill.rejected),
        **safety(gone, t_kill, "gone_"),
        **safety(gt.since(t_start), t_kill, "restarted_"),
    }
    return graph, gt, res


def report(graph: Graph, res: dict[str, Any]) -> None:
    """One JSON line of figures, then what the nodes said from the kill on (wall s after it;
    the restart is at gone_s)."""
    print("[restart] " + json.dumps(res))
    patterns = {
        res["victim"]: r"WARN|ERROR|ready|started|resumed|backwards|fatal",
        "controller": r"WARN|ERROR",
        "designer": r"WARN|ERROR|started|backwards|holding|hold ended",
        "sim": r"WARN|ERROR|resumed|ready",
    }
    for name, pattern in patterns.items():
        for line in graph.procs[name].timeline(graph.t_kill, pattern, 6):
            print("[restart]   " + line)


def problems_of(res: dict[str, Any]) -> list[str]:
    """What is wrong with a kill and restart: unsafe while gone, not matched again, the loop
    not closed within RECOVERY_S of matching, unsafe after the restart."""
    out = []
    for when in ("gone", "restarted"):
        force, speed = res[f"{when}_max_force_N"], res[f"{when}_max_abs_qdot_rad_s"]
        if not force < SAFE_FORCE_N:
            out.append(f"{when}: contact force {force} N >= {SAFE_FORCE_N} N")
        if not speed < SAFE_QDOT_RAD_S:
            out.append(f"{when}: joint speed {speed} rad/s >= {SAFE_QDOT_RAD_S} rad/s")
    if res["start_to_matched_s"] is None:
        out.append("the restarted node's endpoints never showed in the graph")
    elif res["matched_to_closed_s"] is None:
        out.append(f"the loop did not close within {RECOVERY_WAIT_S} s of the restart")
    elif res["matched_to_closed_s"] > CLOSE_BOUND_S:
        out.append(f"matched -> closed loop {res['matched_to_closed_s']} s > {CLOSE_BOUND_S} s")
    answer = res.get("first_answer_ms")
    if answer is not None and answer > 1e3 * RECOVERY_S:
        out.append(f"first answer {answer} ms after the first state > {RECOVERY_S} s")
    return out


def assert_no_problems(graph: Graph, res: dict[str, Any], problems: list[str]) -> None:
    assert not problems, (
        f"{res['victim']} killed and restarted:\n  "
        + "\n  ".join(problems)
        + f"\n{json.dumps(res)}\n{graph.tails()}"
    )


# ---- the tests ---------------------------------------------------------------------------


@pytest.mark.integration
@pytest.mark.timeout(150)
def test_controller_killed_and_restarted(ros, root, tmp_path) -> None:
    graph, _, res = kill_and_restart(ros, root, tmp_path, "controller")
    res["restarted_sync_timeouts"] = len(graph.procs["controller"].grep(r"going ahead without"))
    answers = graph.procs["controller"].grep(r"first answer .* ([0-9.]+) ms after the first")
    found = [re.search(r"([0-9.]+) ms after the first", line) for line in answers]
    res["first_answer_ms"] = float(found[-1].group(1)) if found and found[-1] else None
    if res["first_answer_ms"] is None:
        problems_extra = ["the restarted controller never logged its first answer"]
    else:
        problems_extra = []
    report(graph, res)
    problems = problems_of(res) + problems_extra
    # the sim's watchdog takes over at once (lockstep: the physics waits for the answer)
    if res["detected_safe_state_s"] is None or TIMEOUT not in res["watchdog_while_gone"]:
        problems.insert(0, "the sim's watchdog never reported TIMEOUT while it was gone")
    assert_no_problems(graph, res, problems)


@pytest.mark.integration
@pytest.mark.timeout(150)
def test_designer_killed_and_restarted(ros, root, tmp_path) -> None:
    graph, _, res = kill_and_restart(ros, root, tmp_path, "designer")
    res["restarted_sync_timeouts"] = len(
        graph.procs["controller"].grep(r"going ahead without", graph.procs["designer"].started)
    )
    report(graph, res)
    assert_no_problems(graph, res, problems_of(res))


@pytest.mark.integration
@pytest.mark.timeout(150)
def test_tracker_killed_and_restarted(ros, root, tmp_path) -> None:
    graph, _, res = kill_and_restart(ros, root, tmp_path, "tracker")
    res["restarted_sync_timeouts"] = len(
        graph.procs["controller"].grep(r"going ahead without", graph.procs["tracker"].started)
    )
    report(graph, res)
    assert_no_problems(graph, res, problems_of(res))


@pytest.mark.integration
@pytest.mark.timeout(150)
def test_recorder_killed_bag_repaired_and_restarted(ros, root, tmp_path) -> None:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from visforce_cli import bagio

    bag, bag2 = tmp_path / "bag", tmp_path / "bag_restarted"
    cmd = node_commands(root, bag)["recorder"]
    # the same command refuses to write over the killed recording (as ros2 bag record does,
    # checked below): the restart records into a new bag
    again = [a.replace(str(bag), str(bag2)) for a in cmd]
    graph, _, res = kill_and_restart(ros, root, tmp_path, "recorder", restart_cmd=again)
    report(graph, res)
    problems = problems_of(res)
    # the recorder is not in the loop: the sim's watchdog never left OK
    if res["watchdog_while_gone"] != [OK] or res["timeouts"] != 0:
        problems.append("the loop opened without the recorder")
    if not wait_for(lambda: (bag2 / "metadata.yaml").exists(), 5.0):
        problems.append("the restarted recorder wrote no metadata.yaml")
    assert_no_problems(graph, res, problems)

    same = ros.run(cmd, timeout=30.0)
    assert same.returncode != 0 and "already exists" in same.stdout + same.stderr, same
    assert bagio.open_bag(bag).truncated_files  # the kill left the file open
    fixed = ros.run([sys.executable, "-m", "visforce_cli.cli", "bag", "repair", str(bag)])
    assert fixed.returncode == 0, fixed.stdout + fixed.stderr
    assert not bagio.open_bag(bag).truncated_files
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic == "/sim/ground_truth"]
        stamps = [t for _, t, _ in reader.messages(connections=conns)]
        c, _, raw = next(reader.messages(connections=conns))
        msg = reader.deserialize(raw, c.msgtype)
        total = reader.message_count
    print(f"[restart] killed recorder's bag, repaired, read by rosbags: {total} messages, "
          f"{len(stamps)} /sim/ground_truth up to {max(stamps) / NS:.3f} s")  # fmt: skip
    # a SIGKILL loses at most the last half second (recorder_node: flushed every 0.25 s)
    assert max(stamps) / NS > res["killed_at_sim_s"] - 1.0
    assert len(msg.q) == 2 and msg.watchdog_state == OK


@pytest.mark.integration
@pytest.mark.timeout(150)
def test_sim_killed_and_restarted(ros, root, tmp_path) -> None:
    graph, _, res = kill_and_restart(ros, root, tmp_path, "sim")
    t_restart = graph.procs["sim"].started
    back = r"(?i)backwards|went back|restart|reset"
    res["designer_detected"] = graph.procs["designer"].grep(back, t_restart)[:1]
    res["controller_detected"] = graph.procs["controller"].grep(back, t_restart)[:1]
    report(graph, res)
    problems = [
        f"{name} died" for name in ("controller", "designer", "tracker", "recorder")
        if graph.procs[name].proc.poll() is not None
    ]  # fmt: skip
    for name in ("designer", "controller"):
        if not res[f"{name}_detected"]:
            problems.append(f"the {name} logged nothing about the sim's time going back")
    assert_no_problems(graph, res, problems + problems_of(res))
