"""ROS shell around :class:`visforce_control.arm.JointMapper`: the eye-in-hand arm node.

Maps the servo's camera twist to joint velocities, 1 kHz, one answer per joint state
(Gans et al., eq. 3: zeta = J q_dot, with J the camera Jacobian from the robot description).

Subscribes (relative names; the eye-in-hand graph runs under ``/eih``):
  joint_states         sensor_msgs/JointState            1 kHz
  twist_cmd            geometry_msgs/TwistStamped        the servo's camera twist, stamp =
                                                         the frame it came from
  camera/camera_info   sensor_msgs/CameraInfo            (lockstep) announces each frame
Publishes:
  joint_velocity_cmd   visforce_msgs/JointVelocityCommand  stamp = the state it answers
  camera_twist         geometry_msgs/TwistStamped        the camera's twist J(q) q_dot from the
                                                         measured joint velocities (the servo's
                                                         measured twist), stamp = the state

Clocks (``clock_mode``):
  lockstep  state k is answered when the twist of every frame captured at or before
            k - ``servo_delay_s`` has arrived (at most ``sync_timeout_s`` of wall time, then
            without it, logged, holding the last twist); a twist applies from the step after
            its frame is due, so the run is deterministic. A frame is not waited for once a
            later frame's twist has come (its own never will: a restarted arm's first frames,
            whose twists went out before it subscribed) or once the sim has stepped on alone
            more than ``RESYNC_NS`` past the state (it takes no answer that old). Once a
            frame's twist failed to come the servo is taken as gone: later frames are waited
            for at most ``ABSENT_WAIT_S`` (not at all when the sim has already sent a newer
            state) and a frame without its twist stops the arm (zero twist), until a twist_cmd
            arrives again; a twist that comes after its frame's step (the first one of a servo
            that was away) is taken at once, from the next step on.
  realtime  every state is answered at once with the latest twist; a twist older than
            ``twist_timeout_s`` is replaced by zero (the arm stops).

Bad input (each rejection is logged, throttled, naming the field, and counted in
``self.rejected`` by ``"<topic>.<field>"``):
  joint_states  not 6 finite positions, or positions more than ``POSITION_SLACK_RAD`` outside
                the joint ranges (``.position``), other joint names (``.name``): not answered
                (the sim's watchdog applies its safe command); velocities not 6, non-finite or
                beyond ``VELOCITY_SLACK`` x the limits (``.velocity``): the state is answered,
                the measured twist is zero. Lockstep, ``.header.stamp``: a state older than
                the last one (a repeat is answered again), or one that jumps more than
                ``JUMP_NS`` ahead of it, is not taken into the run: it is answered with zero
                velocity, and when the next state continues it (the sim restarted, from 0)
                the arm forgets the old run and follows the new one.
  twist_cmd     non-finite, |v| > ``MAX_SPEED_M_S`` or |omega| > ``MAX_RATE_RAD_S``
                (``.twist``): zero for that frame (realtime: zero until a valid one). Lockstep,
                ``.header.stamp``: a frame already past and not newer than the twist applied,
                or later than the last state by more than ``FUTURE_NS``: ignored.
  camera/camera_info  lockstep, ``.header.stamp``: a frame already past (its step answered)
                or later than the last state by more than ``FUTURE_NS``: not waited for.
Services:
  arm/reset            std_srvs/Trigger                  resume after a joint-limit stop

Joint limits (``joint_limit_policy``): ``freeze`` holds a joint that the solution would drive
past ``limit_margin_rad`` from a range end and solves for the others; ``stop`` lets the drive
run the joint to its stop and then halts the whole arm (zero velocity, logged) until
``arm/reset`` (after which a joint still at its limit may move away; it is watched again once
it has left), as the TX90's controller faults at a soft limit (Gans et al., section 6: "the
IBVS experiment stops ... because the robot arm hits its joint limit").
The robot description (``robot_description_file``, default the simulator's TX90 MJCF) is
loaded with Pinocchio; ``camera_frame`` names the optical frame in it. The mapper's
parameters (``manipulability_threshold``, ``max_damping``, ``limit_margin_rad``) are
:class:`~visforce_control.arm.MapperConfig`'s table (``MAPPER_SPEC``).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from geometry_msgs.msg import Twist, TwistStamped, Vector3
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, JointState
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from visforce_control.arm import JointMapper, MapperConfig, StampGuard
from visforce_msgs.msg import JointVelocityCommand
from visforce_runtime.lockstep import FrameGate
from visforce_runtime.node_main import run_node
from visforce_runtime.params import P, declare
from visforce_runtime.rejects import Rejections

NS = 1_000_000_000
JOINTS = [f"joint_{i}" for i in range(1, 7)]
TX90_SPEED = [math.radians(v) for v in (400.0, 400.0, 430.0, 540.0, 475.0, 760.0)]
MAX_SPEED_M_S = 10.0  # a commanded camera twist beyond these is rejected (the servo's own
MAX_RATE_RAD_S = 20.0  # bounds, max_speed_m_s and max_rate_rad_s, go up to these)
POSITION_SLACK_RAD = 0.05  # a measured position this far outside a joint range is not real
VELOCITY_SLACK = 2.0  # a measured joint velocity beyond this many times its limit neither
JUMP_NS = NS  # lockstep: a state this far from the last one (either way) is a jump
FUTURE_NS = NS // 10  # lockstep: a frame stamped this far after the last state is not real
LATE_NS = NS // 2  # lockstep: a late twist this far behind its frame's step is not taken
ABSENT_WAIT_S = 0.05  # lockstep: wall wait for a frame's twist while the servo is away
RESYNC_NS = 50_000_000  # lockstep: the sim stepping alone resumes on answers this recent

PARAMS = [
    P(
        "clock_mode",
        "lockstep",
        "lockstep (answer each state once its frames' twists are in) or realtime (at once)",
        choices=("lockstep", "realtime"),
    ),
    P("joint_names", JOINTS, "the arm's joints, in command order", length=6),
    P(
        "robot_description_file",
        "",
        "MJCF (or URDF) of the arm with the camera frame (empty: the simulator's TX90)",
        read_only=True,
    ),
    P("camera_frame", "camera_optical", "the camera's optical frame in the description"),
    P(
        "velocity_limit",
        TX90_SPEED,
        "joint velocity limits (the solution is scaled down to them)",
        1e-3,
        100.0,
        length=6,
        unit="rad/s",
    ),
    P(
        "servo_delay_s",
        0.035,
        "lockstep: a frame's twist applies this long after capture",
        0.0,
        1.0,
        unit="s",
    ),
    P("sync_timeout_s", 2.0, "lockstep: wall wait for a missing twist", 0.01, 60.0, unit="s"),
    P(
        "twist_timeout_s",
        0.2,
        "realtime: a twist older than this commands zero",
        0.01,
        10.0,
        unit="s",
    ),
    *MapperConfig.params(),
    P(
        "joint_limit_policy",
        "freeze",
        "at a joint limit: freeze (hold that joint, servo on with the others) or stop (halt "
        "the arm until arm/reset, as a robot controller faults at a soft limit)",
        choices=("freeze", "stop"),
    ),
    P(
        "limit_tolerance_rad",
        1e-3,
        "stop: a joint this close to a range end has hit it",
        1e-6,
        0.1,
        unit="rad",
    ),
]


def _ns(stamp: Any) -> int:
    return stamp.sec * NS + stamp.nanosec


def default_description() -> str:
    """The TX90's MJCF, installed with ``visforce_models`` (the file the eye-in-hand sim loads)."""
    from visforce_models.model import model_path

    return str(model_path("tx90_eyeinhand.xml"))


def load_model(path: str):
    """A Pinocchio model of the arm from its MJCF or URDF."""
    import pinocchio as pin

    if path.endswith(".urdf"):
        return pin.buildModelFromUrdf(path)
    return pin.buildModelFromMJCF(path)


class ArmNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("arm", **kwargs)
        self.p = declare(self, PARAMS, self._on_change)
        self.lockstep = self.p["clock_mode"] == "lockstep"
        path = self.p["robot_description_file"] or default_description()
        self.mapper = JointMapper(
            load_model(path), self.p["camera_frame"], self.p["velocity_limit"], self._mapper_cfg()
        )
        self._names = list(self.p["joint_names"])
        self._gate = FrameGate(int(self.p["servo_delay_s"] * NS))
        self._states: dict[int, JointState] = {}
        self._waiting_since: float | None = None
        self._twist = np.zeros(6)
        self._twist_wall = -math.inf
        self.limit_hits = 0
        self.stopped = ""  # stop policy: why the arm is halted ("" = running)
        self._exempt = np.zeros(6, bool)  # stop policy: at a limit at arm/reset, until it leaves
        self._last_q: np.ndarray | None = None  # the last answered joint positions
        self.rejected = Rejections()  # rejected inputs by "<topic>.<field>"
        self._stamps = StampGuard(JUMP_NS)  # lockstep: the run's state stamps
        self._servo_here = True  # lockstep: the frames' twists come (False: the servo is away)
        self._taken_ns: int | None = None  # lockstep: frames up to this stamp were due
        self._applied_ns: int | None = None  # lockstep: the frame of the twist applied
        self._latest_ns: int | None = None  # lockstep: the latest frame with a twist
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        history = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_cmd = self.create_publisher(JointVelocityCommand, "joint_velocity_cmd", history)
        self.pub_twist = self.create_publisher(TwistStamped, "camera_twist", history)
        self.create_subscription(JointState, "joint_states", self._on_state, reliable)
        self.create_subscription(TwistStamped, "twist_cmd", self._on_twist_cmd, reliable)
        self.create_subscription(CameraInfo, "camera/camera_info", self._on_info, reliable)
        self.create_service(Trigger, "arm/reset", self._on_reset)
        if self.lockstep:
            self.create_timer(0.005, self._try_step)  # enforces sync_timeout_s
        self.get_logger().info(f"arm ready: {path}, camera frame {self.p['camera_frame']}")

    def _mapper_cfg(self, values: dict | None = None) -> MapperConfig:
        v = {**self.p, **(values or {})}
        return MapperConfig(
            float(v["manipulability_threshold"]),
            float(v["max_damping"]),
            float(v["limit_margin_rad"]) if v["joint_limit_policy"] == "freeze" else 0.0,
        )

    def _on_change(self, changed: dict[str, Any]) -> str | None:
        if {"clock_mode", "joint_names", "camera_frame"} & changed.keys():
            return "clock_mode, joint_names and camera_frame take effect only at start"
        try:
            cfg = self._mapper_cfg(changed)
            cfg.validate()
        except ValueError as exc:
            return str(exc)
        self.mapper.cfg = cfg
        if "velocity_limit" in changed:
            self.mapper.v_max = np.asarray(changed["velocity_limit"], float)
        if "servo_delay_s" in changed:
            self._gate.delay_ns = int(changed["servo_delay_s"] * NS)
        return None

    # ---- inputs ------------------------------------------------------------------------
    def _reject(self, key: str, why: str) -> None:
        """Count a rejected input under ``key`` ("<topic>.<field>") and log why (throttled
        per key: :class:`visforce_runtime.rejects.Rejections`)."""
        self.rejected.reject(self.get_logger(), key, why)

    def _frame_stamp_bad(self, k: int) -> str:
        """Why a frame stamped k cannot be one of this run's (lockstep), or ""."""
        last = self._stamps.last
        if last is not None and k > last + FUTURE_NS:
            return f"frame at {k / NS:.3f} s is after the last state ({last / NS:.3f} s)"
        return ""

    def _on_info(self, msg: CameraInfo) -> None:
        if not self.lockstep:
            return
        k = _ns(msg.header.stamp)
        why = self._frame_stamp_bad(k)
        if not why and self._taken_ns is not None and k <= self._taken_ns:
            why = f"frame at {k / NS:.3f} s is past (its step was answered); not waited for"
        if why:
            self._reject("camera/camera_info.header.stamp", why)
            return
        self._gate.announce(k)

    def _on_twist_cmd(self, msg: TwistStamped) -> None:
        t = msg.twist
        z = np.array([t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z])
        if not np.all(np.isfinite(z)):
            self._reject("twist_cmd.twist", f"non-finite {z.tolist()}: zero for its frame")
            z = np.zeros(6)
        elif np.linalg.norm(z[:3]) > MAX_SPEED_M_S or np.linalg.norm(z[3:]) > MAX_RATE_RAD_S:
            self._reject(
                "twist_cmd.twist",
                f"{z.tolist()} beyond |v| {MAX_SPEED_M_S} m/s, |omega| {MAX_RATE_RAD_S} rad/s: "
                "zero for its frame",
            )
            z = np.zeros(6)
        if not self.lockstep:
            self._twist, self._twist_wall = z, time.monotonic()
            return
        k = _ns(msg.header.stamp)
        why = self._frame_stamp_bad(k)
        if not why and self._taken_ns is not None and k <= self._taken_ns:
            # its frame's step is past: a late twist (a servo that was away) is taken at once,
            # a repeated or old one is not
            if (self._applied_ns is None or k > self._applied_ns) and (
                self._taken_ns - k <= LATE_NS
            ):
                self._twist, self._applied_ns = z, k
                self._latest_ns = k if self._latest_ns is None else max(k, self._latest_ns)
                self._servo_here = True
                return
            why = f"frame at {k / NS:.3f} s is past and not newer than the twist applied"
        if why:
            self._reject("twist_cmd.header.stamp", why)
            return
        if k in self._gate._results:  # (FrameGate keeps the delivered results there)
            self._reject("twist_cmd.header.stamp", f"frame at {k / NS:.3f} s already has one")
            return
        self._gate.deliver(k, z)
        self._latest_ns = k if self._latest_ns is None else max(k, self._latest_ns)
        self._servo_here = True
        self._try_step()

    def _state_bad(self, js: JointState) -> tuple[str, str]:
        """(field, why) of a joint state that cannot be answered, or ("", "")."""
        if len(js.position) != 6 or not all(map(math.isfinite, js.position)):
            return "position", f"need 6 finite positions, got {list(js.position)}"
        q = np.asarray(js.position, float)
        out = (q < self.mapper.lower - POSITION_SLACK_RAD) | (
            q > self.mapper.upper + POSITION_SLACK_RAD
        )
        if out.any():
            joints = [self._names[i] for i in np.flatnonzero(out)]
            return "position", f"{joints} outside the joint ranges: {q.tolist()}"
        if js.name and list(js.name) != self._names:
            return "name", f"joints {list(js.name)}, expected {self._names}"
        return "", ""

    def _on_state(self, js: JointState) -> None:
        field, why = self._state_bad(js)
        if field:
            self._reject(f"joint_states.{field}", f"{why}; not answered")
            return
        if not self.lockstep:
            if time.monotonic() - self._twist_wall > self.p["twist_timeout_s"]:
                self._twist = np.zeros(6)
            self._answer(js)
            return
        k = _ns(js.header.stamp)
        verdict = self._stamps.check(k)
        if verdict in ("stale", "jump"):
            # not this run's: answered with zero velocity (a restarted sim's first state
            # needs an answer to send its second, which confirms the restart)
            what = "is older than" if verdict == "stale" else "jumps from"
            self._reject(
                "joint_states.header.stamp",
                f"t = {k / NS:.3f} s {what} the last state ({self._stamps.last / NS:.3f} s); "
                "answered with zero velocity, followed if the next state continues it",
            )
            self._answer(js, provisional=True)
            return
        if verdict == "restart":
            # the state after a jump continues it: the sim restarted; forget the old run
            self._states.clear()
            self._gate.clear()
            self._twist = np.zeros(6)
            self._taken_ns = self._applied_ns = self._latest_ns = None
            self._servo_here = True
            self.get_logger().info(
                f"joint_states: time jumped to {self._stamps.start / NS:.3f} s; lockstep restarts"
            )
        self._states[k] = js
        self._try_step()

    def _try_step(self) -> None:
        while self._states:
            k = min(self._states)
            missing = self._gate.missing(k)
            hold = True  # a frame gone ahead without: its twist is the last one
            if missing:
                now = time.monotonic()
                if self._waiting_since is None:
                    self._waiting_since = now
                waited = now - self._waiting_since
                newest = max(self._states)
                # the sim stepped on without this answer, past the states it would still
                # resynchronise on; or a later frame's twist came (this one's never will)
                behind = newest - k > RESYNC_NS
                hopeless = self._latest_ns is not None and max(missing) < self._latest_ns
                if self._servo_here and not (behind or hopeless):
                    if waited < self.p["sync_timeout_s"]:
                        return
                    self.get_logger().warn(
                        f"step t={k / NS:.3f} s: no twist_cmd for {len(missing)} frame(s) "
                        f"within {self.p['sync_timeout_s']} s; going ahead without (the "
                        "servo is taken as gone: zero twist until a twist_cmd comes)",
                        throttle_duration_sec=1.0,
                    )
                elif not hopeless:
                    if not self._servo_here and newest == k and waited < ABSENT_WAIT_S:
                        return
                    hold = False  # the servo is away (or the sim went on alone): stop
            self._waiting_since = None
            self._answer(self._states.pop(k))
            self._taken_ns = k - self._gate.delay_ns
            for s, z in self._gate.take(k):  # due frames act from the next step on
                if z is not None:
                    self._twist, self._applied_ns = z, s
                elif not hold:
                    self._twist = np.zeros(6)
            if missing and not hopeless:
                self._servo_here = False

    def _on_reset(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        was, self.stopped = self.stopped, ""
        # the joints at a limit in the last answered state may move away from it
        self._exempt[:] = False if self._last_q is None else self._at_limit(self._last_q)
        resp.success = True
        resp.message = f"arm running again (was halted: {was})" if was else "arm was running"
        return resp

    def _at_limit(self, q: np.ndarray) -> np.ndarray:
        tol = self.p["limit_tolerance_rad"]
        return (q <= self.mapper.lower + tol) | (q >= self.mapper.upper - tol)

    def _answer(self, js: JointState, provisional: bool = False) -> None:
        """Publish the joint velocities and the measured twist answering ``js``; a
        provisional answer (a state that jumped in time) is zero velocity and changes no
        state of the run."""
        q = np.asarray(js.position, float)
        v = np.asarray(js.velocity, float) if len(js.velocity) == 6 else np.zeros(6)
        if len(js.velocity) not in (0, 6) or not np.all(np.isfinite(v)):
            self._reject(
                "joint_states.velocity",
                f"need 6 finite velocities, got {list(js.velocity)}: measured twist zero",
            )
            v = np.zeros(6)
        elif np.any(np.abs(v) > VELOCITY_SLACK * self.mapper.v_max):
            self._reject(
                "joint_states.velocity",
                f"{v.tolist()} beyond {VELOCITY_SLACK:g} x the velocity limits: measured "
                "twist zero",
            )
            v = np.zeros(6)
        if provisional:
            self._publish(js, np.zeros(6), self.mapper.jacobian(q) @ v)
            return
        self._last_q = q
        if self.p["joint_limit_policy"] == "stop" and not self.stopped:
            at = self._at_limit(q)
            self._exempt &= at  # a joint that left its limit after arm/reset is watched again
            hit = at & ~self._exempt
            if hit.any():
                self.limit_hits += 1
                joints = ", ".join(self._names[i] for i in np.flatnonzero(hit))
                self.stopped = f"{joints} at its range end (t = {_ns(js.header.stamp) / NS:.3f} s)"
                self.get_logger().error(
                    f"joint limit: {self.stopped}; the arm stops (joint_limit_policy stop, "
                    "arm/reset resumes)"
                )
        if self.stopped:
            q_dot = np.zeros(6)
            self.mapper.J = self.mapper.jacobian(q)
        else:
            try:
                q_dot = self.mapper.solve(q, self._twist)
            except (ValueError, np.linalg.LinAlgError) as exc:
                self.get_logger().error(
                    f"solve: {exc}; commanding zero", throttle_duration_sec=1.0
                )
                q_dot = np.zeros(6)
        if self.p["joint_limit_policy"] == "freeze" and self.mapper.limited.any():
            self.limit_hits += 1
            joints = [self._names[i] for i in np.flatnonzero(self.mapper.limited)]
            self.get_logger().warn(
                f"joint limit: {', '.join(joints)} held at the range end",
                throttle_duration_sec=1.0,
            )
        if not np.all(np.isfinite(q_dot) & (np.abs(q_dot) <= self.mapper.v_max * (1 + 1e-9))):
            self.get_logger().error(  # never expected: solve bounds it
                f"solve: {q_dot.tolist()} not within the velocity limits; commanding zero",
                throttle_duration_sec=1.0,
            )
            q_dot = np.zeros(6)
        self._publish(js, q_dot, self.mapper.J @ v)  # the measured twist at this state's q

    def _publish(self, js: JointState, q_dot: np.ndarray, z: np.ndarray) -> None:
        header = Header(stamp=js.header.stamp)
        self.pub_cmd.publish(
            JointVelocityCommand(header=header, name=self._names, velocity=q_dot.tolist())
        )
        self.pub_twist.publish(
            TwistStamped(
                header=Header(stamp=js.header.stamp, frame_id=self.p["camera_frame"]),
                twist=Twist(
                    linear=Vector3(x=float(z[0]), y=float(z[1]), z=float(z[2])),
                    angular=Vector3(x=float(z[3]), y=float(z[4]), z=float(z[5])),
                ),
            )
        )


def main(args: list[str] | None = None) -> int:
    return run_node(ArmNode, args)
