"""ROS shell around :class:`visforce_sim.station.Station`: the constrained-robot station.

Publishes (stamped with the time of the step they describe):
  /clock                 rosgraph_msgs/Clock                   every step, lockstep mode only
  /joint_states          sensor_msgs/JointState                1 kHz, position from the encoders
  /jr3/wrench            geometry_msgs/WrenchStamped           1 kHz, JR3 sensor frame `jr3`
  /camera/image_raw      sensor_msgs/Image                     30 Hz rgb8 640x480, stamp = capture
  /camera/camera_info    sensor_msgs/CameraInfo                with every image, same header
  /sim/ground_truth      visforce_msgs/ConstrainedGroundTruth  1 kHz (tests and reports only)
Subscribes:
  /joint_effort_cmd      visforce_msgs/JointEffortCommand      header.stamp = state it answers
Services:
  /sim/reset             std_srvs/Trigger                      back to the initial state

Clocks (parameter ``clock_mode``):
  lockstep  the sim publishes state k (stamp k ms) and advances one 1 ms step when the command
            whose stamp equals state k's arrives. No answer within
            ``lockstep.command_timeout_s`` of wall time -> the safe torque, one counted timeout,
            and the sim steps on the wall clock in that safe state until a controller answers
            again (an answer to any of the last 50 states resumes lockstep), so a dead
            controller never hangs it.
  realtime  the sim steps on absolute 1 ms wall-clock deadlines, in a thread of its own that
            sleeps to each deadline (:class:`visforce_runtime.rtloop.DeadlineLoop`), and holds
            the last command (zero-order hold); no valid command for
            ``realtime.command_timeout_s`` after the first state no command has followed yet
            -> safe torque (the sim's own lateness is not counted against the controller).
            The loop publishes through a non-blocking hand-off drained by the executor thread
            (:class:`~visforce_runtime.rtloop.PublishHandoff`); commands, ``sim/reset`` and
            parameter sets reach it at the start of a step (its mailbox). A controller in the
            same process (a container) answers each state by a direct call in the loop's
            thread (``realtime.direct_answer``), with no message round trip; its command is
            still published, for the bag. At exit the sim prints one ``[sim] realtime:`` line
            of JSON: steps, real-time factor, resynchronisations, lateness p50/p99/max, late
            answers, safe-torque timeouts, camera frames captured and skipped.
Rendering runs in a process of its own (``render_process``), so it never stalls the physics;
at most ``camera.max_in_flight`` frames render at once. In lockstep the frame is published
``camera.latency_s`` after capture, waiting for the render if needed (deterministic); in
realtime as soon as it is rendered and the latency has passed, and a capture while the
renderer is still busy is skipped (a queue would only add latency).

Parameters (``PARAMS``): the clocks, start and camera pipeline of every station's node
(``COMMON_PARAMS``), ``seed`` and ``safe.damping``, and the station's own: every field of
:class:`~visforce_sim.station.StationConfig` from its one table (``StationConfig.params()``:
``initial_q``, ``tau_limit``, ..., nested ones dotted: ``lugre.*``, ``jr3.*``, ``contact.*``,
``camera.*``); its ``dt`` must be the node's fixed 1 ms step. Station settings set live must
form a valid config and apply at the next ``sim/reset``.
"""

from __future__ import annotations

import contextlib
import gc
import json
import time
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Vector3, Wrench, WrenchStamped
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Empty, Header
from std_srvs.srv import Trigger

from visforce_msgs.msg import ConstrainedGroundTruth, JointEffortCommand
from visforce_runtime.fastmsg import builder
from visforce_runtime.node_main import executor_alive, run_node, spin, spin_for
from visforce_runtime.params import P, declare
from visforce_runtime.rt import set_fifo_priority
from visforce_runtime.rtloop import (
    DeadlineLoop,
    LatenessHistogram,
    Mailbox,
    PublishHandoff,
    find_answerer,
    pin_thread,
)
from visforce_sim.render_process import SLOTS, ProcessRenderer, RenderJob
from visforce_sim.station import Station, StationConfig
from visforce_sim.watchdog import Watchdog, WatchdogConfig

NS_PER_STEP = 1_000_000  # 1 ms physics / control period
DT = 1e-3
RESYNC_WINDOW_NS = 50 * NS_PER_STEP  # degraded lockstep: answers this recent resume lockstep
DRAIN_MARGIN_NS = 200_000  # realtime: the executor stops publishing this long before a deadline
CATCH_UP_AFTER_S = 0.02  # realtime: a step this late follows a stall of the process ...
CATCH_UP_WAIT_S = 0.002  # ... then, until on time again, wait this long for each answer

#: the parameters of every station's node: clocks, start, watchdog timing, camera pipeline
COMMON_PARAMS = [
    P(
        "clock_mode",
        "lockstep",
        "lockstep (a step per answered state) or realtime (1 ms wall-clock deadlines)",
        choices=("lockstep", "realtime"),
    ),
    P("max_duration_s", 0.0, "stop stepping at this sim time (0: never)", 0.0, 1e6, unit="s"),
    P("publish_ground_truth", True, "publish sim/ground_truth (tests and reports only)"),
    P(
        "lockstep.command_timeout_s",
        0.25,
        "wall wait for the command answering a state; then the safe command, stepping on the "
        "wall clock until a controller answers again",
        1e-3,
        60.0,
        unit="s",
    ),
    P(
        "lockstep.start_timeout_s",
        10.0,
        "wall wait for a first command (realtime: for the graph) before stepping",
        0.0,
        600.0,
        unit="s",
    ),
    P(
        "lockstep.wait_for_subscribers",
        1,
        "start (both clocks) once joint_states has this many subscribers",
        0,
        100,
    ),
    P(
        "lockstep.wait_for_image_subscribers",
        0,
        "and camera/image_raw this many (tracker, recorder)",
        0,
        100,
    ),
    P(
        "lockstep.wait_for_topics",
        "",
        "and these topics this many subscribers: 'topic=N,topic=N' (e.g. a recorder's, "
        "on the topics other nodes publish from the first step); empty: none",
        read_only=True,
    ),
    P(
        "sched_priority",
        0,
        "realtime clock: SCHED_FIFO priority of the sim's threads (0 = normal policy)",
        0,
        98,
        read_only=True,
    ),
    P(
        "camera.render_priority",
        0,
        "realtime clock: SCHED_FIFO priority of the renderer process (0 = normal policy)",
        0,
        98,
        read_only=True,
    ),
    P(
        "realtime.command_timeout_s",
        0.005,
        "command age that triggers the safe command",
        1e-3,
        1.0,
        unit="s",
    ),
    P(
        "realtime.report_period_s",
        60.0,
        "realtime clock: log the loop's lateness, late answers and timeouts over each such "
        "period of wall time (0: only at exit)",
        0.0,
        3600.0,
        unit="s",
    ),
    P(
        "realtime.cpu",
        -1,
        "realtime clock: run the loop's thread and this process's executor thread on this CPU "
        "only (-1: any), the loop one SCHED_FIFO level above the executor: the two then hand "
        "the interpreter over on one core, and the loop is never interrupted by the executor",
        -1,
        1023,
        read_only=True,
    ),
    P(
        "realtime.direct_answer",
        True,
        "realtime clock, a controller in this process (a container): it answers each state by "
        "a call in the loop's thread instead of a message round trip",
        read_only=True,
    ),
    P("camera.enabled", True, "render and publish camera frames (only at start)"),
    P("camera.rate_hz", 30.0, "camera frame rate", 1.0, 120.0, unit="Hz"),
    P(
        "camera.latency_s",
        0.02,
        "capture-to-publication delay (header.stamp = capture)",
        0.0,
        0.5,
        unit="s",
    ),
    P(
        "camera.max_in_flight",
        1,
        "frames being rendered at once; at a capture with this many in flight, realtime "
        "skips the frame (a queue would only add latency) and lockstep waits",
        1,
        SLOTS,
    ),
]
#: the station's parameters: StationConfig's whole table (nested ones dotted,
#: ``jr3.noise_enabled``). ``dt`` is the node's fixed 1 ms step (NS_PER_STEP: the stamps and
#: the lockstep protocol count in it): any other value is refused.
STATION_PARAMS = StationConfig.params()
#: the constrained station's node: the common ones, its own, then the station's
PARAMS = [
    *COMMON_PARAMS,
    P("seed", 0, "random seed of the JR3 noise and bias", 0, 2**31 - 1),
    P(
        "safe.damping",
        [2.0, 0.5],
        "safe torque -damping * q_dot per joint (a rejected or missing command)",
        0.0,
        100.0,
        length=2,
        unit="N m s/rad",
    ),
    *STATION_PARAMS,
]
RESTART_ONLY = {"clock_mode", "camera.enabled"}


def fixed_dt(values: dict[str, Any]) -> None:
    """Raise ValueError unless the station's ``dt`` is the node's step, DT."""
    if values["dt"] != DT:
        raise ValueError(f"dt: the sim node steps at a fixed {DT:g} s, got {values['dt']!r}")


# the messages of every step, built by visforce_runtime.fastmsg (a tenth of the constructors' cost)
_time, _header, _clock = builder(Time), builder(Header), builder(Clock)
_vector3, _wrench, _wrench_stamped = builder(Vector3), builder(Wrench), builder(WrenchStamped)
_point, _joint_state, _ground_truth = (
    builder(Point),
    builder(JointState),
    builder(ConstrainedGroundTruth),
)


def stamp_of(ns: int) -> Time:
    return _time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class SimNode(Node):
    """The station's ROS shell. The clocks, the lockstep protocol, the watchdog, the camera
    pipeline and the realtime loop are here; what is the station's own (its core, its
    messages, its command) is in the methods a subclass overrides (see
    :mod:`visforce_sim.eih_sim_node`): ``PARAMS``, ``_make_station``, ``_create_io``,
    ``_publish_station_state``, ``_command_values``, ``_camera_info_dict``, ``_make_renderer``,
    ``_true_qdot``, ``_station_config``."""

    PARAMS = PARAMS
    RESTART_ONLY = RESTART_ONLY
    NODE_NAME = "sim"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(self.NODE_NAME, **kwargs)
        self.p = declare(self, self.PARAMS, self._on_param_change)
        self.lockstep = self.p["clock_mode"] == "lockstep"
        self._wait_topics = self._parse_wait_topics(self.p["lockstep.wait_for_topics"])
        self._make_station()

        # 5 s of history: a sample a starved subscriber missed (a shared-memory queue full on
        # an overloaded realtime run) is repaired by the reliable protocol (heartbeat every
        # 50 ms, config/fastdds.xml) before it falls out of the queue
        reliable = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_clock = self.create_publisher(Clock, "/clock", reliable)
        self.pub_img = self.create_publisher(Image, "camera/image_raw", QoSProfile(depth=10))
        self.pub_info = self.create_publisher(
            CameraInfo, "camera/camera_info", QoSProfile(depth=10)
        )
        self._create_io(reliable)
        self.create_service(Trigger, "sim/reset", self._on_reset)

        # a new message per publish: inside a container with intra-process delivery
        # (visforce_runtime.intra) the subscribers get the very object
        self._joint_names = list(self.station.joint_names)

        self._renderer: ProcessRenderer | None = None
        # realtime: the loop's mailbox (requests from the executor thread) and its
        # non-blocking publisher, drained by the executor thread every millisecond
        self.mailbox = Mailbox(on_error=self._loop_error)
        self.handoff = PublishHandoff(on_error=self._publish_error)
        self._rt_loop: DeadlineLoop | None = None
        self._answerer = None
        self._direct_answered = False
        self._answered_at: float | None = None  # realtime: when state k's answer came
        self._catching_up = False  # realtime: behind after a stall, answers awaited
        self.answers_due = 0  # realtime: states whose answer was due by the next deadline
        self.late_answers = 0  # ... and came after it (or never)
        self.frames_captured = 0
        self.frames_published = 0
        if not self.lockstep:
            # the loop wakes the executor thread with a message on a hidden topic of this
            # node, at most one in flight: what the loop handed over since is drained with it.
            # (rclpy's EventsExecutor has no guard conditions, and resetting one of its timers
            # from the loop's thread once left the executor spinning.) A 20 ms timer catches
            # anything left.
            wake_qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
            self._wake_pub = self.create_publisher(Empty, "~/_rt_wake", wake_qos)
            self.create_subscription(Empty, "~/_rt_wake", self._on_drain, wake_qos)
            self._wake_msg = Empty()
            self._wake_pending = False
            self.create_timer(0.02, self._on_drain)
        # realtime only: in lockstep a FIFO sim gains nothing and starves the recorder
        problem = None if self.lockstep else set_fifo_priority(int(self.p["sched_priority"]))
        if problem:
            self.get_logger().warn(f"sched_priority: {problem}")
        self._start_renderer()
        self.frames_dropped = 0

        self._t_created = time.monotonic()
        self._graph_ready_at: float | None = None
        self._first_published = False
        if self.lockstep:
            self._timer = self.create_timer(0.002, self._lockstep_watch)
        self.get_logger().info(
            f"station ready: {self.p['clock_mode']} clock, camera "
            f"{'on' if self._renderer else 'off'}, {self._describe()}"
        )

    # ---- the station's own: overridden by another station's node --------------------------
    def _describe(self) -> str:
        return f"LuGre {'on' if self.p['lugre.enabled'] else 'off'}, seed {self.p['seed']}"

    def _station_config(self, values: dict[str, Any]) -> dict[str, Any]:
        """The core's config dict (flat, dotted) from parameter values: STATION_PARAMS."""
        fixed_dt(values)
        return {p.name: values[p.name] for p in STATION_PARAMS}

    def _camera_on(self) -> bool:
        """Whether the node renders and publishes camera frames (at start)."""
        return bool(self.p["camera.enabled"])

    def _create_io(self, reliable: QoSProfile) -> None:
        """The station's own publishers and its command subscription (``self._sub_cmd``)."""
        self.pub_js = self.create_publisher(JointState, "joint_states", reliable)
        self.pub_wrench = self.create_publisher(WrenchStamped, "jr3/wrench", reliable)
        self.pub_gt = self.create_publisher(ConstrainedGroundTruth, "sim/ground_truth", reliable)
        self._sub_cmd = self.create_subscription(
            JointEffortCommand, "joint_effort_cmd", self._on_command, reliable
        )

    def _make_renderer(self) -> ProcessRenderer:
        cam = self.station.cfg.camera
        return ProcessRenderer(self._station_cfg, width=int(cam.width), height=int(cam.height))

    def _command_values(self, msg: Any) -> Any:
        """The command's values (torques here)."""
        return msg.effort

    def _camera_info_dict(self) -> dict:
        return self.station.camera.camera_info

    # ---- configuration --------------------------------------------------------------------
    def _make_station(self) -> None:
        """(Re)build the core from the current parameters (at start and on /sim/reset)."""
        cfg = self._station_config(self.p)
        self._station_cfg = cfg
        self.station = Station(StationConfig.from_params(cfg), seed=int(self.p["seed"]))
        self.watchdog = Watchdog(
            WatchdogConfig(
                joint_names=tuple(self.station.joint_names),
                timeout=float(self.p["realtime.command_timeout_s"]),
                damping=tuple(self.p["safe.damping"]),
                tau_limit=tuple(self.station.cfg.tau_limit),
            )
        )
        self._reset_stepping()

    def _reset_stepping(self) -> None:
        self._k = 0  # step index of the state last published
        self._answered = False  # lockstep: state k answered?
        self._state_stamp: tuple[int, int] | None = None  # (sec, nanosec) of state k, once sent
        self._state_wall = time.monotonic()
        self._started = False  # lockstep: a first command arrived (or start timeout passed)
        self._degraded = False  # lockstep: no controller answering, stepping on wall time
        self._stopped = False
        # frames in flight belong to the old run: collect them (a render takes milliseconds),
        # so that the renderer frees their slots, and publish none of them
        for _, _, job in getattr(self, "_pending", ()):
            with contextlib.suppress(Exception):
                job.result(timeout=10.0)
        self._pending: list[tuple[int, int, RenderJob]] = []  # (publish step, capture ns, job)

    def _on_param_change(self, changed: dict[str, Any]) -> str | None:
        fixed = self.RESTART_ONLY & changed.keys()
        if fixed:
            return f"{', '.join(sorted(fixed))}: only at start (restart the node to change it)"
        try:  # station settings must form a valid config; they apply at the next /sim/reset
            self._check_config(self._station_config({**self.p, **changed}))
        except ValueError as exc:
            return str(exc)
        return None

    def _check_config(self, cfg: dict[str, Any]) -> None:
        StationConfig.from_params(cfg)

    # ---- stepping -------------------------------------------------------------------------
    def _step(self, tau: np.ndarray) -> None:
        """Advance one step with ``tau`` and publish the new state.

        Every callback and the realtime loop run on the one executor thread: no lock needed.
        """
        if self._stopped:
            return
        if self._renderer is not None and self._is_capture_step(self._k):
            self.frames_captured += 1
            latency = int(round(self.p["camera.latency_s"] / DT))
            try:
                if self._renderer.in_flight() >= self.p["camera.max_in_flight"]:
                    if not self.lockstep:  # realtime: the renderer is behind
                        raise RuntimeError(f"{self._renderer.in_flight()} frames still rendering")
                    if self._pending:  # lockstep: wait, never drop
                        self._pending[0][2].result(timeout=10.0)
                job = self._renderer.submit(self.station.render_qpos())
                self._pending.append((self._k + latency, self._now_ns(), job))
            except RuntimeError as exc:  # realtime: the renderer is behind; or it is gone
                self.frames_dropped += 1
                self.get_logger().warn(
                    f"camera: frame dropped ({exc}; {self.frames_dropped} so far)",
                    throttle_duration_sec=1.0,
                )
        self.station.step(tau)
        self._k += 1
        self._publish_frames()
        self._publish_state()
        if self._k == 1:
            self._wall_first_step = time.monotonic()
            self._cpu_first_step = time.process_time()
        if self._k % 1000 == 0:
            self.get_logger().info(f"t = {self.station.time:.3f} s")
        if 0 < self.p["max_duration_s"] <= self.station.time + 1e-12:
            self._stopped = True
            wall = time.monotonic() - self._wall_first_step
            cpu_ms = (time.process_time() - self._cpu_first_step) * 1e3 / max(self._k - 1, 1)
            self.get_logger().info(
                f"max_duration_s reached at t = {self.station.time:.3f} s after {wall:.3f} s "
                f"of wall time (real-time factor {self.station.time / max(wall, 1e-9):.2f}); "
                f"this process: {cpu_ms:.3f} ms of CPU per step"
            )

    def _is_capture_step(self, k: int) -> bool:
        """A frame is captured at the first step of each camera period (33 or 34 steps)."""
        rate = self.p["camera.rate_hz"]
        return k == 0 or int(k * DT * rate + 1e-9) != int((k - 1) * DT * rate + 1e-9)

    def _now_ns(self) -> int:
        # realtime: the wall clock (the ROS clock of a node without use_sim_time), read
        # directly: rclpy's Clock.now() costs ten times more, in the loop
        return self._k * NS_PER_STEP if self.lockstep else time.time_ns()

    def _publish_state(self) -> None:
        stamp = stamp_of(self._now_ns())
        self._state_stamp = (stamp.sec, stamp.nanosec)
        self._answered = False
        self._state_wall = time.monotonic()
        if not self.lockstep:  # the watchdog times a silent controller from this state on
            self.watchdog.state_sent(self._state_wall)
        if self.lockstep:
            self.pub_clock.publish(_clock(clock=stamp))
        self._publish_station_state(stamp)
        if self._answerer is None:  # else after the answer (_rt_step): it waits for nobody
            self._publish_ground_truth(stamp)

    def _publish_ground_truth(self, stamp: Time) -> None:
        if self.p["publish_ground_truth"]:
            self._pub(self.pub_gt, self._ground_truth_msg(stamp))

    def _publish_station_state(self, stamp: Time) -> None:
        """The station's state messages of this step (all stamped ``stamp``)."""
        # the wrench first: a realtime controller answers each joint state as it arrives,
        # with the latest wrench, which is then the same step's
        f, t = self.station.wrench()
        fx, fy, fz = f.tolist()
        tx, ty, tz = t.tolist()
        self._pub(
            self.pub_wrench,
            _wrench_stamped(
                header=_header(stamp=stamp, frame_id="jr3"),
                wrench=_wrench(
                    force=_vector3(x=fx, y=fy, z=fz), torque=_vector3(x=tx, y=ty, z=tz)
                ),
            ),
        )
        self._wrench_now = f  # the direct answer's wrench (realtime)
        q, qd, tau = self.station.joint_state()
        self._state_msg = _joint_state(
            header=_header(stamp=stamp),
            name=self._joint_names,
            position=q.tolist(),
            velocity=qd.tolist(),
            effort=tau.tolist(),
        )
        self._pub(self.pub_js, self._state_msg)

    def _pub(self, pub: Any, msg: Any) -> None:
        """Publish: at once in lockstep; realtime: through the loop's non-blocking hand-off
        (the executor thread publishes it within a millisecond)."""
        if self.lockstep:
            pub.publish(msg)
        elif not self.handoff.publish(pub, msg):
            self.get_logger().error(
                f"{pub.topic_name}: the publish hand-off is full ({self.handoff.dropped} "
                "dropped): the executor thread does not keep up",
                throttle_duration_sec=1.0,
            )

    def _ground_truth_msg(self, stamp: Time) -> ConstrainedGroundTruth:
        g = self.station.ground_truth()  # fresh arrays: the message takes them as they are
        x, y, z = g.tip.tolist()
        return _ground_truth(
            header=_header(stamp=stamp, frame_id="base"),
            q=g.q,
            q_dot=g.q_dot,
            tip=_point(x=x, y=y, z=z),
            marker_pixel=g.marker_pixel,
            in_contact=bool(g.in_contact),
            normal_force=float(g.normal_force),
            tangential_force=float(g.tangential_force),
            penetration=float(g.penetration),
            lugre_z=g.lugre_z,
            lugre_friction=g.lugre_friction,
            tau_applied=g.tau_applied,
            watchdog_state=int(self.watchdog.state),
            rejected_commands=int(self.watchdog.rejected),
            timeouts=int(self.watchdog.timeouts),
        )

    def _publish_frames(self) -> None:
        while self._pending and self._pending[0][0] <= self._k:
            _, capture_ns, job = self._pending[0]
            if not self.lockstep and not job.done():
                return  # realtime: latency = max(latency_s, render time)
            self._pending.pop(0)
            if self.lockstep:
                self._publish_frame(capture_ns, job)
            else:  # the copy and the publish are the executor thread's, not the loop's
                self.handoff.defer(lambda c=capture_ns, j=job: self._publish_frame(c, j))

    def _publish_frame(self, capture_ns: int, job: RenderJob) -> None:
        """Publish one rendered frame and its camera info (stamp = capture)."""
        try:
            frame = job.result(timeout=10.0)  # lockstep: wait, for determinism
        except Exception as exc:  # a failed render loses a frame, never the sim
            self.get_logger().error(f"camera render failed: {exc}", throttle_duration_sec=1.0)
            return
        img = Image()
        img.header.stamp, img.header.frame_id = stamp_of(capture_ns), "camera_optical"
        img.height, img.width = frame.shape[0], frame.shape[1]
        img.encoding, img.is_bigendian, img.step = "rgb8", 0, frame.shape[1] * 3
        img.data = frame.tobytes()
        info = self._camera_info_msg()
        info.header = img.header
        self.pub_img.publish(img)
        self.pub_info.publish(info)
        self.frames_published += 1

    def _camera_info_msg(self) -> CameraInfo:
        ci = self._camera_info_dict()
        m = CameraInfo()
        m.header.frame_id = "camera_optical"
        m.width, m.height = int(ci["width"]), int(ci["height"])
        m.distortion_model = ci["distortion_model"]
        m.d, m.k, m.r, m.p = ci["d"], ci["k"], ci["r"], ci["p"]
        return m

    # ---- commands and watchdog ---------------------------------------------------------
    def _on_command(self, msg: JointEffortCommand) -> None:
        if not self.lockstep:
            if self._answerer is not None:
                return  # answered in the loop (direct); this is the bag's copy
            arrived = time.monotonic()
            stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec)
            names, values = msg.name, self._command_values(msg)
            # applied at the loop's next step start, never while a step runs
            self.mailbox.post(lambda: self._take_command(names, values, stamp, arrived))
            return
        if (msg.header.stamp.sec, msg.header.stamp.nanosec) != self._state_stamp:
            # Answers an older state: stale, ignored -- unless the sim is stepping alone
            # (degraded) and the answer is recent: then the controller is back, resync.
            age_ns = self._k * NS_PER_STEP - (
                msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            )
            if not (self._degraded and 0 < age_ns <= RESYNC_WINDOW_NS):
                return
        if self._answered or self._stopped:
            return
        self._answered = True
        ok, tau = self.watchdog.check(msg.name, self._command_values(msg), self._true_qdot())
        if not ok:
            self._log_rejected()
        if self._degraded:
            self._degraded = False
            self.get_logger().info("a controller answers again: lockstep resumed")
        self._started = True
        self._step(tau)

    def _take_command(
        self, names: Any, values: Any, stamp: tuple[int, int] | None, arrived: float
    ) -> None:
        """Realtime: offer a command to the watchdog (the latest valid one is held); one
        answering the state last sent marks it answered at ``arrived``."""
        if self.watchdog.command(names, values, arrived):
            self._answered = True  # (any valid command: the latest is the one applied)
            if stamp == self._state_stamp and self._answered_at is None:
                self._answered_at = arrived
        else:
            self._log_rejected()

    def _log_rejected(self) -> None:
        self.get_logger().warn(
            f"{self._sub_cmd.topic_name} rejected ({self.watchdog.rejected} so far): "
            f"{self.watchdog.reason}; applying the safe command",
            throttle_duration_sec=1.0,
        )

    def _true_qdot(self) -> np.ndarray:
        """The drive's own velocity estimate, used by the safe damping torque."""
        return np.array(self.station.data.qvel[:2])

    def _safe_tau(self) -> np.ndarray:
        return self.watchdog.safe_torque(self._true_qdot())

    def _parse_wait_topics(self, text: str) -> list[tuple[str, int]]:
        """'topic=N,topic=N' -> [(topic, N)]; a malformed entry is logged and skipped."""
        out = []
        for entry in (e.strip() for e in text.split(",")):
            if not entry:
                continue
            topic, _, count = entry.rpartition("=")
            if not topic.startswith("/") or not count.isdigit():
                self.get_logger().error(
                    f"lockstep.wait_for_topics: '{entry}' is not '/topic=N'; ignored"
                )
                continue
            out.append((topic, int(count)))
        return out

    def _graph_connected(self) -> bool:
        """The start condition of both clocks: /joint_states has ``lockstep.wait_for_subscribers``
        subscribers, /joint_effort_cmd a publisher, the image
        ``lockstep.wait_for_image_subscribers`` and each of ``lockstep.wait_for_topics`` its
        count."""
        return (
            self.pub_js.get_subscription_count() >= self.p["lockstep.wait_for_subscribers"]
            and self._sub_cmd.get_publisher_count() > 0
            and self.pub_img.get_subscription_count()
            >= self.p["lockstep.wait_for_image_subscribers"]
            and all(self.count_subscribers(t) >= n for t, n in self._wait_topics)
        )

    def _realtime_start(self, executor) -> None:
        """Realtime: hold the first deadline until the graph is connected (as the lockstep
        start does, :meth:`_graph_connected`) and 0.2 s more, at most
        ``lockstep.start_timeout_s`` after creation; so a recorder is matched on every topic
        from the first step and the bag misses none."""
        ready_at = None
        while executor_alive(executor):
            now = time.monotonic()
            if ready_at is None and self._graph_connected():
                ready_at = now
            if ready_at is not None and now - ready_at > 0.2:
                return
            if now - self._t_created > self.p["lockstep.start_timeout_s"]:
                self.get_logger().warn(
                    "start: the graph is not connected after lockstep.start_timeout_s "
                    f"({self.p['lockstep.start_timeout_s']:g} s; /joint_states has "
                    f"{self.pub_js.get_subscription_count()} subscribers); stepping anyway"
                )
                return
            executor.spin_once(timeout_sec=0.02)

    def _lockstep_start(self) -> bool:
        """Before the first answer: publish state 0 once the graph is connected.

        Waits until /joint_states has ``lockstep.wait_for_subscribers`` subscribers,
        /joint_effort_cmd a publisher, the image ``lockstep.wait_for_image_subscribers`` and
        each of ``lockstep.wait_for_topics`` its count, then 0.2 s more so that both
        directions are matched,
        and re-sends state 0 every second while nobody answers it. Returns True when
        ``lockstep.start_timeout_s`` passed without an answer: then the sim steps alone.
        """
        now = time.monotonic()
        timed_out = now - self._t_created > self.p["lockstep.start_timeout_s"]
        if not self._first_published:
            ready = self._graph_connected()
            if ready and self._graph_ready_at is None:
                self._graph_ready_at = now
            if timed_out or (
                self._graph_ready_at is not None and now - self._graph_ready_at > 0.2
            ):
                self._publish_state()
                self._first_published = True
            return False
        if timed_out:
            return True
        if now - self._state_wall > 1.0:
            self._publish_state()  # state 0 again: its first copy found nobody listening
        return False

    def _lockstep_watch(self) -> None:
        """Timer: when the controller misses a state, step in the safe state on wall time."""
        if self._stopped:
            return
        waited = time.monotonic() - self._state_wall
        if not self._started:
            if not self._lockstep_start():
                return
            limit = 0.0  # nobody answered before the start timeout: step alone
        elif self._degraded:
            limit = DT
        else:
            limit = self.p["lockstep.command_timeout_s"]
        if waited < limit:
            return
        if not self._degraded:
            self.watchdog.timeout(
                f"timeout: no {self._sub_cmd.topic_name} for t = {self.station.time:.3f} s "
                f"within {limit:.3f} s"
            )
            self.get_logger().warn(
                f"{self.watchdog.reason}: safe torque, stepping on the wall clock until "
                "a controller answers"
            )
        self._degraded, self._started = True, True
        # one step per tick (2 ms): half real time, leaving a controller that comes back
        # ~100 ms of wall time to answer one of the last 50 states and resume lockstep
        self.watchdog.state = Watchdog.TIMEOUT
        self._step(self._safe_tau())

    def spin(self, executor) -> None:
        """Spin: lockstep is event-driven; realtime runs the 1 kHz loop in a thread of its own
        (:meth:`_rt_step`) while this thread serves the executor: commands, the publish
        hand-off, services, parameters."""
        if self.lockstep:
            spin(executor)
            return
        self._realtime_start(executor)
        if self.p["realtime.direct_answer"]:
            answerer = find_answerer(self.pub_js.topic_name)
            if answerer is not None and answerer.rt_attach(self.mailbox, self.handoff):
                self._answerer = answerer
                self._direct_answered = True
                self.get_logger().info(
                    "realtime: the controller in this process answers each state directly"
                )
        prio, cpu = int(self.p["sched_priority"]), int(self.p["realtime.cpu"])
        problem = pin_thread(cpu)  # this (the executor's) thread, beside the loop's
        if problem:
            self.get_logger().warn(f"realtime.cpu: {problem}")
        self._rt_loop = loop = DeadlineLoop(
            NS_PER_STEP,
            self._rt_step,
            mailbox=self.mailbox,
            priority=prio + 1 if prio > 0 else 0,
            cpu=cpu,
            name="sim-loop",
        )
        # what exists now (modules, classes, the nodes, the model) leaves the cyclic
        # collector's view: an automatic full collection of this heap took about 90 ms, long
        # enough to stall the loop; afterwards one scans only what the run itself made
        gc.collect()
        gc.freeze()
        loop.start()
        try:
            while executor_alive(executor) and loop.alive:
                spin_for(executor, 0.05)
        finally:
            loop.stop()
            self.handoff.drain()  # the last steps' messages (the recorder's finish takes them)
            if self._answerer is not None:
                self._answerer.rt_attach(None, None)
                self._answerer = None
        if loop.priority_problem:
            self.get_logger().warn(f"sched_priority: {loop.priority_problem}")
        if loop.error is not None:
            self.get_logger().error(
                f"realtime loop stopped: {type(loop.error).__name__}: {loop.error}"
            )

    def _rt_step(self, k: int) -> bool:
        """One step of the realtime loop (its thread), at the deadline of step ``k``:
        the held command (or the safe torque), the physics, the state's messages, and with a
        direct answerer its answer. Returns False at the end (``max_duration_s``)."""
        now = time.monotonic()
        deadline = self._rt_loop.deadline_ns * 1e-9 if self._rt_loop is not None else now
        if k == 0:  # state 0, now that every subscriber is matched
            self._publish_state()
        else:
            late = now - deadline
            if late > CATCH_UP_AFTER_S:  # a stall of the process: catch up answered
                self._catching_up = True
            elif late <= DT:
                self._catching_up = False
            if self._catching_up and self._answered_at is None and self._answerer is None:
                self._await_answer(now + CATCH_UP_WAIT_S)
                now = time.monotonic()
            self.answers_due += 1  # state k-1's answer: before this deadline?
            if self._answered_at is None or self._answered_at > deadline:
                self.late_answers += 1
            before = self.watchdog.timeouts
            ok = self.watchdog.check_timeout(now) == Watchdog.OK
            tau = self.watchdog.torque(now, self._true_qdot()) if ok else self._safe_tau()
            if self.watchdog.timeouts != before:
                self.get_logger().warn(
                    f"{self.watchdog.reason}: applying the safe torque", throttle_duration_sec=1.0
                )
            self._answered_at = None
            self._step(tau)
        if self._answerer is not None:  # every state published is answered, the last too
            values = self._answerer.rt_answer(self._state_msg, self._wrench_now)
            if values is not None:
                t = time.monotonic()
                self._take_command(self._joint_names, values, self._state_stamp, t)
            self._publish_ground_truth(self._state_msg.header.stamp)  # the answer first
        period = self.p["realtime.report_period_s"]
        if period > 0 and k > 0 and k % max(1, int(round(period / DT))) == 0:
            window = self._rt_loop.lateness.take_window() if self._rt_loop else None
            counts = (self.late_answers, self.answers_due, int(self.watchdog.timeouts))
            self.handoff.defer(lambda: self._log_window(k, window, counts))
        if not self._wake_pending and self.handoff.pending:
            self._wake_pending = True
            self._wake_pub.publish(self._wake_msg)  # through DDS: another thread's
        return not self._stopped

    def _log_window(self, k: int, window: Any, counts: tuple[int, int, int]) -> None:
        """The ``[sim] realtime window`` line (the executor thread formats it, not the loop)."""
        if window is None:
            return
        w = {"step": k, **LatenessHistogram.window_summary(window)}
        late, due, timeouts = counts
        w.update(late_answers=late, answers_due=due, safe_torque_timeouts=timeouts)
        print(f"[sim] realtime window: {json.dumps(w)}", flush=True)

    def _await_answer(self, until: float) -> None:
        """Behind the wall clock (after a stall of the process) with the last state still
        unanswered by a controller of another thread: wait for its answer, a little, so that
        the steps caught up are answered one by one rather than run open on the held command
        into the watchdog's timeout."""
        while self._answered_at is None and time.monotonic() < until:
            time.sleep(1e-4)
            self.mailbox.drain()

    def _on_drain(self, _msg: Any = None) -> None:
        self._wake_pending = False
        loop = self._rt_loop
        # publish until shortly before the loop's next deadline (nothing, within the margin);
        # the rest goes after the loop's next step, which wakes this thread again
        until = None
        if loop is not None and loop.alive:  # the first deadline not yet passed, less a margin
            now = time.monotonic_ns()
            ahead = loop.deadline_ns + NS_PER_STEP
            if ahead < now:
                ahead += ((now - ahead) // NS_PER_STEP + 1) * NS_PER_STEP
            until = ahead - DRAIN_MARGIN_NS
        self.handoff.drain(until_ns=until)

    def _loop_error(self, exc: BaseException) -> None:
        self.get_logger().error(
            f"realtime: a request to the loop failed: {type(exc).__name__}: {exc}",
            throttle_duration_sec=1.0,
        )

    def _publish_error(self, exc: BaseException) -> None:
        self.get_logger().error(
            f"realtime: a publish failed: {type(exc).__name__}: {exc}", throttle_duration_sec=1.0
        )

    def _start_renderer(self) -> None:
        """(Re)start the render process for the current station config (camera on)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if not self._camera_on():
            return
        self._render_cfg = dict(self._station_cfg)
        self._renderer = self._make_renderer()
        if not self.lockstep:  # its GL threads inherit it
            problem = set_fifo_priority(
                int(self.p["camera.render_priority"]), self._renderer.pid, reset_on_fork=False
            )
            if problem:
                self.get_logger().warn(f"camera.render_priority: {problem}")

    def _on_reset(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        try:  # realtime: at the loop's next step start (a renderer restart takes seconds)
            self.mailbox.call(self._reset, timeout_s=15.0)
        except TimeoutError as exc:
            resp.success, resp.message = False, f"sim/reset: {exc}"
            return resp
        resp.success, resp.message = True, "station reset to its initial state"
        return resp

    def _reset(self) -> None:
        self._make_station()
        if self._renderer is not None and self._station_cfg != self._render_cfg:
            # the scene changed (camera, target, ...): render it, not the one of the start
            self.get_logger().info("sim/reset: the station config changed; renderer restarts")
            try:
                self._start_renderer()
            except RuntimeError as exc:
                self.get_logger().error(f"sim/reset: renderer restart failed ({exc}); camera off")
                self._renderer = None
        self._t_created, self._graph_ready_at = time.monotonic(), None
        self._first_published = not self.lockstep
        if not self.lockstep:
            self._publish_state()
            if self._answerer is not None:
                self._publish_ground_truth(self._state_msg.header.stamp)
            self._answered_at = None

    def realtime_report(self) -> dict[str, Any]:
        """The realtime run's figures (the ``[sim] realtime:`` line)."""
        loop = self._rt_loop
        if loop is None:
            return {"steps": 0}
        lat = loop.lateness.summary()
        return {
            "steps": loop.steps,
            "real_time_factor": loop.real_time_factor(),
            "resynchronisations": loop.resynchronisations,
            "overruns": loop.overruns,
            "step_lateness_p50_ms": lat["p50_ms"],
            "step_lateness_p99_ms": lat["p99_ms"],
            "step_lateness_max_ms": lat["max_ms"],
            "step_wall_p50_ms": loop.busy.summary()["p50_ms"],
            "step_wall_p99_ms": loop.busy.summary()["p99_ms"],
            "step_cpu_p50_ms": loop.cpu.summary()["p50_ms"],
            "step_cpu_p99_ms": loop.cpu.summary()["p99_ms"],
            "latest_wakes": [[k, round(ms, 3)] for k, ms in loop.worst_wakes()],
            "direct_answer": self._direct_answered,
            "answers_due": self.answers_due,
            "late_answers": self.late_answers,
            "late_answer_fraction": self.late_answers / max(self.answers_due, 1),
            "safe_torque_timeouts": int(self.watchdog.timeouts),
            "rejected_commands": int(self.watchdog.rejected),
            "frames_captured": self.frames_captured,
            "frames_skipped": self.frames_dropped,
            "frames_published": self.frames_published,
            "skipped_frames_fraction": self.frames_dropped / max(self.frames_captured, 1),
            "publish_dropped": self.handoff.dropped,
            "published": dict(self.handoff.published),
        }

    def lateness_summary(self) -> str:
        loop = self._rt_loop
        if loop is None or loop.lateness.count == 0:
            return "no realtime steps"
        lat = loop.lateness.summary()
        return (
            f"realtime step lateness over {lat['steps']} steps: p50 {lat['p50_ms']:.3f} ms, "
            f"p99 {lat['p99_ms']:.3f} ms, max {lat['max_ms']:.3f} ms, "
            f"resynchronisations: {loop.resynchronisations}"
        )

    def destroy_node(self) -> None:
        self._stopped = True
        if self._rt_loop is not None:
            self._rt_loop.stop()
        if not self.lockstep:
            print(f"[sim] {self.lateness_summary()}", flush=True)
            print(f"[sim] realtime: {json.dumps(self.realtime_report())}", flush=True)
        if self._renderer is not None:
            self._renderer.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(SimNode, args)
