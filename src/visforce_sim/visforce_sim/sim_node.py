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
  realtime  the sim steps on absolute 1 ms wall-clock deadlines and holds the last command
            (zero-order hold); no valid command for ``realtime.command_timeout_s`` after the
            first state no command has followed yet -> safe torque (the sim's own lateness is
            not counted against the controller).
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
import time
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Vector3, Wrench, WrenchStamped
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from visforce_msgs.msg import ConstrainedGroundTruth, JointEffortCommand
from visforce_runtime.fastmsg import builder
from visforce_runtime.node_main import executor_alive, run_node, spin, spin_for
from visforce_runtime.params import P, declare
from visforce_runtime.rt import set_fifo_priority
from visforce_sim.render_process import SLOTS, ProcessRenderer, RenderJob
from visforce_sim.station import Station, StationConfig
from visforce_sim.watchdog import Watchdog, WatchdogConfig

NS_PER_STEP = 1_000_000  # 1 ms physics / control period
DT = 1e-3
RESYNC_WINDOW_NS = 50 * NS_PER_STEP  # degraded lockstep: answers this recent resume lockstep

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
        # realtime only: in lockstep a FIFO sim gains nothing and starves the recorder
        problem = None if self.lockstep else set_fifo_priority(int(self.p["sched_priority"]))
        if problem:
            self.get_logger().warn(f"sched_priority: {problem}")
        self._start_renderer()
        self.lateness: list[float] = []  # realtime: lateness of each step [s]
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
        return self._k * NS_PER_STEP if self.lockstep else self.get_clock().now().nanoseconds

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

    def _publish_station_state(self, stamp: Time) -> None:
        """The station's state messages of this step (all stamped ``stamp``)."""
        # the wrench first: a realtime controller answers each joint state as it arrives,
        # with the latest wrench, which is then the same step's
        f, t = self.station.wrench()
        fx, fy, fz = f.tolist()
        tx, ty, tz = t.tolist()
        self.pub_wrench.publish(
            _wrench_stamped(
                header=_header(stamp=stamp, frame_id="jr3"),
                wrench=_wrench(
                    force=_vector3(x=fx, y=fy, z=fz), torque=_vector3(x=tx, y=ty, z=tz)
                ),
            )
        )
        q, qd, tau = self.station.joint_state()
        self.pub_js.publish(
            _joint_state(
                header=_header(stamp=stamp),
                name=self._joint_names,
                position=q.tolist(),
                velocity=qd.tolist(),
                effort=tau.tolist(),
            )
        )
        if self.p["publish_ground_truth"]:
            self.pub_gt.publish(self._ground_truth_msg(stamp))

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
            try:
                frame = job.result(timeout=10.0)  # lockstep: wait, for determinism
            except Exception as exc:  # a failed render loses a frame, never the sim
                self.get_logger().error(f"camera render failed: {exc}", throttle_duration_sec=1.0)
                continue
            img = Image()
            img.header.stamp, img.header.frame_id = stamp_of(capture_ns), "camera_optical"
            img.height, img.width = frame.shape[0], frame.shape[1]
            img.encoding, img.is_bigendian, img.step = "rgb8", 0, frame.shape[1] * 3
            img.data = frame.tobytes()
            info = self._camera_info_msg()
            info.header = img.header
            self.pub_img.publish(img)
            self.pub_info.publish(info)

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
            if self.watchdog.command(msg.name, self._command_values(msg), time.monotonic()):
                self._answered = True  # (any valid command: the latest is the one applied)
            else:
                self._log_rejected()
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
        """Spin: lockstep is event-driven; realtime runs the 1 kHz deadline loop here, in the
        one thread that also serves the callbacks (commands) until each absolute deadline."""
        if self.lockstep:
            spin(executor)
            return
        self._realtime_start(executor)
        self._publish_state()  # state 0, now that every subscriber is matched
        next_t = time.monotonic()
        while executor_alive(executor) and not self._stopped:
            next_t += DT
            waited = False
            while (left := next_t - time.monotonic()) > 0 and executor_alive(executor):
                spin_for(executor, left)
                waited = True
            if not waited and not self._answered and executor_alive(executor):
                # late, with the last state unanswered: one executor turn (~0.1 ms) serves
                # what has arrived first. With the controller in this process (a container)
                # that is where its answer is computed: a stall of the process then delays
                # the loop for its length instead of stepping it open on a held command.
                # (On time, an answer still missing at the deadline is the controller's
                # lateness: the sim steps on the held command, as a drive would.)
                spin_for(executor, 0.0)
            now = time.monotonic()
            late = now - next_t
            if late > 0.1:  # hopelessly behind (process suspended?): resynchronise
                next_t = now
            before = self.watchdog.timeouts
            ok = self.watchdog.check_timeout(now) == Watchdog.OK
            tau = self.watchdog.torque(now, self._true_qdot()) if ok else self._safe_tau()
            if self.watchdog.timeouts != before:
                self.get_logger().warn(
                    f"{self.watchdog.reason}: applying the safe torque", throttle_duration_sec=1.0
                )
            self._step(tau)
            self.lateness.append(max(0.0, late))
            if len(self.lateness) >= 200_000:
                del self.lateness[:100_000]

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
        resp.success, resp.message = True, "station reset to its initial state"
        return resp

    def lateness_summary(self) -> str:
        if not self.lateness:
            return "no realtime steps"
        a = np.asarray(self.lateness) * 1e3
        return (
            f"realtime step lateness over {a.size} steps: p50 {np.percentile(a, 50):.3f} ms, "
            f"p99 {np.percentile(a, 99):.3f} ms, max {a.max():.3f} ms, "
            f"late > 1 ms: {int((a > 1.0).sum())}"
        )

    def destroy_node(self) -> None:
        self._stopped = True
        if not self.lockstep:
            print(f"[sim] {self.lateness_summary()}", flush=True)
        if self._renderer is not None:
            self._renderer.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(SimNode, args)
