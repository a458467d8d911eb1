"""ROS shell around :mod:`visforce_control.trajectory`: the trajectory designer node.

Node name ``designer``. Publishes the desired image position / force trajectory of a task
(Dean-Leon et al., section X-B) for the controller.

Publishes:
  /trajectory/desired   visforce_msgs/VisualForceTrajectory  one sample per tick (RELIABLE)
Subscribes:
  /clock                rosgraph_msgs/Clock              only with use_sim_time: one sample per
                                                         clock message, stamped with it
  /tracker/features     visforce_msgs/ImageFeatures      the tool tip's position, for
                                                         ``start: current`` and idle samples
  /controller/hold      std_msgs/Bool                    the controller's HOLD flag (transient
                                                         local, on change): true freezes the
                                                         task clock
Service:
  /designer/load_task   visforce_msgs/LoadTask           validate and load a task (see below)

Ticks. With ``use_sim_time:=true`` (read at start) the node publishes exactly one sample per
/clock message, header.stamp = that clock time, and the task time advances by the clock
difference (integer nanoseconds, so a lockstep run is deterministic). Otherwise a wall timer
at ``rate_hz`` publishes samples stamped with the current time.

Task clock. A task starts when its start point is known: for ``start: current`` that is the
first TRACKING /tracker/features position; the first sample after the start has t_task = 0.
Until then (and with no task) PHASE_IDLE samples are published at the idle point: where the
last task's trajectory was, else the pending task's explicit start, else the last tracked
position, else (0, 0). With sim time, a task started by that first position has t_task = 0
at the frame's capture stamp + ``start_delay_s`` (IDLE samples at the start point until
then), so a lockstep run starts on the same step whatever the message timing; a frame that
arrives later than that starts the task at the next tick. While /controller/hold is true
(vision stale: the controller holds) the task time does not advance: x_sd and lambda_d stay
where they stopped and their derivatives are published as zero; the trajectory resumes from
there when the hold ends.
After the last segment the end is held (same phase, zero velocity).

LoadTask. ``yaml`` is validated against the ``limits.*`` parameters. Rejected: ok=false with
the message naming the field and value; the running task is untouched. Accepted with
``start=true``: it replaces the running task and starts now (``start: current`` uses the last
tracked position, or waits for the first one). Accepted with ``start=false``: it becomes the
pending task, the running one carries on. ``yaml=""`` with ``start=true`` starts the pending
task (e.g. the task file with ``autostart: false``).

Parameters (config/designer.yaml): ``task_file``, ``autostart`` and ``rate_hz`` are read at
start; ``frame_id`` applies live to the next sample; ``limits.*`` (the fields of
:class:`visforce_control.trajectory.Limits`: l1, l2, reach margin, minimum |sin q2|,
force_max_N, longest segment, path check step) apply live to the next task loaded.

At start the node loads ``task_file`` (empty = the installed
share/visforce_bringup/config/tasks/paper_constrained.yaml) and, with ``autostart``, starts it.
A missing or malformed file is logged with the file and the field; the node stays IDLE and
keeps running (a task can still be loaded through the service).
"""

from __future__ import annotations

import os
from typing import Any

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Bool, Header

from visforce_control.trajectory import Limits, Sample, Task, TaskError, Trajectory, idle_sample
from visforce_msgs.msg import ImageFeatures, VisualForceControllerState, VisualForceTrajectory
from visforce_msgs.srv import LoadTask
from visforce_runtime.fastmsg import builder
from visforce_runtime.node_main import run_node
from visforce_runtime.params import P, declare
from visforce_runtime.rejects import Rejections

PHASE_HOLD = VisualForceControllerState.PHASE_HOLD
_ZERO2 = (0.0, 0.0)
_header, _trajectory = builder(Header), builder(VisualForceTrajectory)


def default_task_file() -> str:
    """The paper task installed with ``visforce_bringup``, or "" if that package is not in the
    ament index (a station without it gives ``task_file``)."""
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    try:
        share = get_package_share_directory("visforce_bringup")
    except (PackageNotFoundError, ValueError):
        return ""
    return os.path.join(share, "config", "tasks", "paper_constrained.yaml")


LIMITS = "limits."  # prefix of the parameters of visforce_control.trajectory.Limits

PARAMS = [
    P("sim_clock", False, "tick on /clock messages even without use_sim_time (lockstep graphs)"),
    P(
        "task_file",
        "",
        "task YAML loaded at start (empty: the installed paper task)",
        read_only=True,
    ),
    P(
        "autostart",
        True,
        "start the task file's task as soon as its start point is known",
        read_only=True,
    ),
    P(
        "rate_hz",
        1000.0,
        "sample rate on the wall clock (without use_sim_time)",
        1.0,
        10000.0,
        read_only=True,
        unit="Hz",
    ),
    P("frame_id", "camera_optical", "header.frame_id of the samples (the image frame)"),
    P(
        "start_delay_s",
        0.031,
        "sim time: a task waiting for its first tracked position starts this long after that "
        "frame's capture (the controller's vision_delay_s + one step)",
        0.0,
        1.0,
        unit="s",
    ),
    *Limits.params(LIMITS),  # the core's table: visforce_control.trajectory.LIMITS_SPEC
]


class DesignerNode(Node):
    """The designer; ``kwargs`` go to rclpy's Node (context, parameter_overrides, ...)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("designer", **kwargs)
        self.p = declare(self, PARAMS, self._on_change)
        self.sim_time = bool(self.get_parameter("use_sim_time").value) or self.p["sim_clock"]
        log = self.get_logger()

        self.traj: Trajectory | None = None  # the running task
        self.pending: Task | None = None  # loaded, not started
        self.start_requested = False  # start `pending` as soon as its start point is known
        self.t_ns = 0  # task time [ns]
        self._fresh = False  # the next tick is the task's first: t_task = 0
        self.hold = False
        self.position: tuple[float, float] | None = None  # last TRACKING tool-tip position
        self._position_ns: int | None = None  # capture stamp of `position`
        self._start_ns: int | None = None  # sim time: t_task = 0 at this stamp (see _try_start)
        self.idle_point: tuple[float, float] | None = None
        self.last_sample: Sample | None = None
        self._last_stamp_ns: int | None = None
        self._segment = -1
        self._finished = False
        self.ticks = 0
        self.rejected = Rejections()  # rejected inputs, by "topic.field"
        self._jump_to: int | None = None  # a tick more than a second ahead, held in doubt

        reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)  # 1 s at 1 kHz
        self.pub = self.create_publisher(VisualForceTrajectory, "/trajectory/desired", reliable)
        self.create_subscription(
            ImageFeatures, "/tracker/features", self._on_features, QoSProfile(depth=10)
        )
        # the controller's HOLD flag, published on change (not the 1 kHz /controller/state)
        self.create_subscription(
            Bool,
            "/controller/hold",
            self._on_hold,
            QoSProfile(
                depth=1,
                reliability=ReliabilityPolicy.RELIABLE,
                durability=DurabilityPolicy.TRANSIENT_LOCAL,
            ),
        )
        self.create_service(LoadTask, "~/load_task", self._on_load_task)

        path = str(self.p["task_file"]) or default_task_file()
        self._load_file(path)

        if self.sim_time:
            self.create_subscription(Clock, "/clock", self._on_clock, reliable)
            mode = "one sample per /clock message (sim time)"
        else:
            rate = float(self.p["rate_hz"])
            self.create_timer(1.0 / rate, self._on_timer)
            mode = f"{rate:g} Hz on the wall clock"
        log.info(f"designer ready: {mode}, publishing /trajectory/desired")

    # -- parameters, limits and loading -------------------------------------------------------
    def _on_change(self, changed: dict[str, Any]) -> str | None:
        """Live sets: frame_id applies to the next sample, limits.* to the next load."""
        try:
            self.limits({**self.p, **changed})
        except ValueError as exc:
            return str(exc)
        return None

    def limits(self, p: dict[str, Any] | None = None) -> Limits:
        """The validation limits from the ``limits.*`` parameters (read at each load),
        validated (ValueError naming the limit)."""
        p = self.p if p is None else p
        n = len(LIMITS)
        return Limits.from_params({k[n:]: v for k, v in p.items() if k.startswith(LIMITS)})

    def _load_file(self, path: str) -> None:
        log = self.get_logger()
        if not path:
            log.error(
                "task_file: no file given and the installed paper task was not found; "
                "staying IDLE (load a task with /designer/load_task)"
            )
            return
        try:
            with open(path, encoding="utf-8") as f:
                text = f.read()
        except (OSError, UnicodeDecodeError) as exc:
            why = exc.strerror if isinstance(exc, OSError) else f"not UTF-8 text: {exc.reason}"
            log.error(f"task_file {path}: cannot read it ({why}); staying IDLE")
            return
        try:
            task = Task.from_yaml(text, self.limits())
        except (TaskError, ValueError) as exc:
            log.error(f"task_file {path}: {exc}; staying IDLE")
            return
        self.pending = task
        log.info(
            f"task '{task.name}' loaded from {path}: {len(task.segments)} segments, "
            f"{task.duration_s:g} s"
        )
        if self.p["autostart"]:
            self.start_requested = True
            self._try_start()

    def _try_start(self, from_frame: bool = False) -> str | None:
        """Start the pending task if its start point is known. Returns an error message if
        the task cannot run from there (it stays pending), else None.

        ``from_frame``: started by the first tracked position. With sim time the task then
        begins at that frame's capture stamp + ``start_delay_s``, not at whichever /clock tick
        follows the message's arrival: the controller answers state k only once the frames
        captured up to k - ``vision_delay_s`` have their features, so the sim publishes the
        tick after that only when the frame has arrived. With ``start_delay_s`` =
        ``vision_delay_s`` + one step every lockstep run starts on the same step."""
        task = self.pending
        if task is None or not self.start_requested:
            return None
        if task.starts_at_current and self.position is None:
            return None  # wait for the first TRACKING features
        try:
            traj = task.bind(self.position)
        except TaskError as exc:
            self.start_requested = False
            self.get_logger().error(f"task '{task.name}' not started: {exc}")
            return str(exc)
        self.pending = None
        self.start_requested = False
        self.traj = traj
        self.t_ns = 0
        self._fresh = True
        self._start_ns = None
        if from_frame and self.sim_time and self._position_ns is not None:
            start = self._position_ns + int(round(self.p["start_delay_s"] * 1e9))
            if self._last_stamp_ns is not None and self._last_stamp_ns >= start:
                late = (self._last_stamp_ns - start) * 1e-9
                self.get_logger().warn(
                    f"first tracked frame arrived {late:.3f} s after capture + start_delay_s; "
                    "the task starts at the next tick"
                )
            else:
                self._start_ns = start
        self._segment = -1
        self._finished = False
        u, v = traj.start
        self.get_logger().info(
            f"task '{task.name}' started at ({u:.2f}, {v:.2f}) px, {traj.duration_s:g} s"
        )
        return None

    def _on_load_task(self, req: LoadTask.Request, res: LoadTask.Response) -> LoadTask.Response:
        if not req.yaml.strip():
            if not req.start:
                res.ok, res.message = False, "yaml: empty (give a task, or start=true)"
            elif self.pending is None:
                res.ok, res.message = False, "yaml: empty and no task is pending to start"
            else:
                task = self.pending
                if task.starts_at_current and self.position is not None:
                    try:
                        task.bind(self.position)
                    except TaskError as exc:
                        res.ok, res.message = False, str(exc)
                        return res
                self._stop_running()
                self.start_requested = True
                err = self._try_start()
                res.ok = err is None
                res.message = err or self._status_text(self.pending or self.traj.task)
            return res
        try:
            task = Task.from_yaml(req.yaml, self.limits())
        except (TaskError, ValueError) as exc:
            self.get_logger().warn(f"load_task rejected: {exc}")
            res.ok, res.message = False, str(exc)
            return res
        if req.start and task.starts_at_current and self.position is not None:
            try:
                task.bind(self.position)
            except TaskError as exc:
                self.get_logger().warn(f"load_task rejected: {exc}")
                res.ok, res.message = False, str(exc)
                return res
        self.pending = task
        self.start_requested = bool(req.start)
        if req.start:
            self._stop_running()
            self._try_start()
        res.ok = True
        res.message = self._status_text(task)
        self.get_logger().info(f"load_task: {res.message}")
        return res

    def _stop_running(self) -> None:
        """Drop the running task; until the next one starts, idle where it stopped."""
        if self.traj is not None and self.last_sample is not None:
            self.idle_point = self.last_sample.x_sd
        self.traj = None

    def _status_text(self, task: Task) -> str:
        if self.traj is not None and self.traj.task is task:
            state = "started"
        elif self.start_requested:
            state = "waiting for the first /tracker/features position to start"
        else:
            state = "pending (start with load_task yaml='' start=true)"
        return (
            f"task '{task.name}' loaded, {len(task.segments)} segments, "
            f"{task.duration_s:g} s: {state}"
        )

    # -- inputs ------------------------------------------------------------------------------
    def _reject(self, field: str, what: str) -> None:
        """Count a rejected input under ``field`` ("<topic>.<field>") and log why (throttled
        per key: :class:`visforce_runtime.rejects.Rejections`)."""
        self.rejected.reject(self.get_logger(), field, what)

    def _on_features(self, msg: ImageFeatures) -> None:
        if msg.status != ImageFeatures.TRACKING or len(msg.u) < 1 or len(msg.v) < 1:
            return
        u, v = float(msg.u[0]), float(msg.v[0])
        cam = Limits().camera  # a marker outside the image is no tracked position (its
        # idle samples were published there, and a waiting task failed to start for good)
        if not (0.0 <= u <= cam.width - 1 and 0.0 <= v <= cam.height - 1):  # (NaN too)
            self._reject("tracker/features.u", f"marker ({u}, {v}) px ignored")
            return
        self.position = (u, v)
        self._position_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if self.start_requested:
            self._try_start(from_frame=True)

    def _on_hold(self, msg: Bool) -> None:
        hold = bool(msg.data)
        if hold != self.hold:
            self.hold = hold
            t = self.t_ns * 1e-9
            what = "holding: task time frozen" if hold else "hold ended: task time resumes"
            self.get_logger().info(f"controller {what} at t_task = {t:.3f} s")

    # -- ticks -------------------------------------------------------------------------------
    def _on_clock(self, msg: Clock) -> None:
        stamp_ns = msg.clock.sec * 1_000_000_000 + msg.clock.nanosec
        self._tick(stamp_ns, msg.clock)

    def _on_timer(self) -> None:
        now = self.get_clock().now()
        self._tick(now.nanoseconds, now.to_msg())

    def _tick(self, stamp_ns: int, stamp: Any) -> None:
        dt = 0 if self._last_stamp_ns is None else stamp_ns - self._last_stamp_ns
        if dt <= -1_000_000_000:  # a second or more back: the clock restarted (a new sim)
            self.get_logger().warn(
                f"time went back by {-dt * 1e-9:.3f} s (a restarted clock); task time not "
                "advanced"
            )
            dt = 0
        elif (
            dt > 1_000_000_000
            and self._jump_to is not None
            and (0 <= stamp_ns - self._jump_to <= 1_000_000_000)
        ):  # a second tick after a jump: the clock did jump (a stalled process); go on
            self.get_logger().warn(f"time jumped by {dt * 1e-9:.3f} s; task time not advanced")
            dt = 0
        elif dt < 0 or dt > 1_000_000_000:
            # a stale tick, or a jump of more than a second: not this clock's next tick (the
            # task time would jump with it)
            self._jump_to = stamp_ns if dt > 0 else None
            self._reject(
                "clock.clock", f"tick {stamp_ns * 1e-9:.3f} s ignored (dt {dt * 1e-9:.3f} s)"
            )
            return
        self._jump_to = None
        self._last_stamp_ns = stamp_ns
        traj = self.traj
        if self._start_ns is not None and traj is not None:
            if stamp_ns < self._start_ns:  # started by a frame: wait for its stamp + delay
                traj = None
            else:  # the first tick at or after the start stamp: t_task = 0
                self._start_ns = None
        if traj is None:
            sample = idle_sample(self._idle_point() if self.traj is None else self.traj.start)
        else:
            if self._fresh:
                self._fresh = False
            elif not self.hold:
                self.t_ns += dt
            sample = traj.sample(self.t_ns * 1e-9)
            if self.hold:
                sample = sample._replace(x_sd_dot=_ZERO2, x_sd_ddot=_ZERO2, lambda_d_dot=0.0)
            self._log_progress(traj, sample)
        self.last_sample = sample
        self.pub.publish(  # a new message per publish (visforce_runtime.intra), built fast
            _trajectory(
                header=_header(stamp=stamp, frame_id=str(self.p["frame_id"])),
                phase=sample.phase,
                task_name=self.traj.task.name if self.traj is not None else "",
                t_task=self.t_ns * 1e-9 if traj is not None else 0.0,
                x_sd=sample.x_sd,
                x_sd_dot=sample.x_sd_dot,
                x_sd_ddot=sample.x_sd_ddot,
                lambda_d=float(sample.lambda_d),
                lambda_d_dot=float(sample.lambda_d_dot),
            )
        )
        self.ticks += 1

    def _idle_point(self) -> tuple[float, float] | None:
        if self.idle_point is not None:
            return self.idle_point
        if self.pending is not None and self.pending.start is not None:
            return self.pending.start
        return self.position

    def _log_progress(self, traj: Trajectory, sample: Sample) -> None:
        if sample.segment != self._segment:
            self._segment = sample.segment
            seg = traj.task.segments[sample.segment]
            self.get_logger().info(
                f"segment {sample.segment} '{seg.name}' ({seg.type}, {seg.duration_s:g} s) "
                f"at t_task = {self.t_ns * 1e-9:.3f} s"
            )
        if not self._finished and self.t_ns * 1e-9 >= traj.duration_s:
            self._finished = True
            u, v = traj.end_point
            self.get_logger().info(
                f"task '{traj.task.name}' finished at t_task = {self.t_ns * 1e-9:.3f} s; "
                f"holding ({u:.2f}, {v:.2f}) px"
            )


def main(args: list[str] | None = None) -> int:
    """Console script ``designer``: ``designer --ros-args --params-file config/designer.yaml``."""
    return run_node(DesignerNode, args)
