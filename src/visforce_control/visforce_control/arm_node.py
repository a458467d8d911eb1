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
            without it, logged); a twist applies from the step after its frame is due, so the
            run is deterministic.
  realtime  every state is answered at once with the latest twist; a twist older than
            ``twist_timeout_s`` is replaced by zero (the arm stops).
Services:
  arm/reset            std_srvs/Trigger                  resume after a joint-limit stop

Joint limits (``joint_limit_policy``): ``freeze`` holds a joint that the solution would drive
past ``limit_margin_rad`` from a range end and solves for the others; ``stop`` lets the drive
run the joint to its stop and then halts the whole arm (zero velocity, logged) until
``arm/reset`` (after which a joint still at its limit may move away; it is watched again once
it has left), as the TX90's controller faults at a soft limit (Gans et al., section 6: "the
IBVS experiment stops ... because the robot arm hits its joint limit").
The robot description (``robot_description_file``, default the simulator's TX90 MJCF) is
loaded with Pinocchio; ``camera_frame`` names the optical frame in it.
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

from visforce_control.arm import JointMapper, MapperConfig
from visforce_msgs.msg import JointVelocityCommand
from visforce_tools.lockstep import FrameGate
from visforce_tools.node_main import run_node
from visforce_tools.params import P, declare

NS = 1_000_000_000
JOINTS = [f"joint_{i}" for i in range(1, 7)]
TX90_SPEED = [math.radians(v) for v in (400.0, 400.0, 430.0, 540.0, 475.0, 760.0)]

PARAMS = [
    P("clock_mode", "lockstep", "lockstep or realtime", choices=("lockstep", "realtime")),
    P("joint_names", JOINTS, "the arm's joints, in command order", length=6),
    P(
        "robot_description_file",
        "",
        "MJCF (or URDF) of the arm with the camera frame (empty: the simulator's TX90)",
        read_only=True,
    ),
    P("camera_frame", "camera_optical", "the camera's optical frame in the description"),
    P("velocity_limit", TX90_SPEED, "joint velocity limits [rad/s]", 1e-3, 100.0, length=6),
    P("servo_delay_s", 0.035, "lockstep: a frame's twist applies this long after capture [s]",
      0.0, 1.0),  # fmt: skip
    P("sync_timeout_s", 2.0, "lockstep: wall wait for a missing twist [s]", 0.01, 60.0),
    P("twist_timeout_s", 0.2, "realtime: a twist older than this commands zero [s]", 0.01, 10.0),
    P(
        "manipulability_threshold",
        MapperConfig().manipulability_threshold,
        "damped least squares below this manipulability",
        0.0,
        10.0,
    ),
    P("max_damping", MapperConfig().max_damping, "DLS damping at a singularity", 0.0, 10.0),
    P(
        "limit_margin_rad",
        MapperConfig().limit_margin_rad,
        "freeze: a joint this close to a range end is not driven further [rad]",
        0.0,
        1.0,
    ),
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
        "stop: a joint this close to a range end has hit it [rad]",
        1e-6,
        0.1,
    ),
]


def _ns(stamp: Any) -> int:
    return stamp.sec * NS + stamp.nanosec


def default_description() -> str:
    from ament_index_python.packages import get_package_share_directory

    return f"{get_package_share_directory('visforce_sim')}/models/tx90_eyeinhand.xml"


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
        self._last_state_ns: int | None = None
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
    def _on_info(self, msg: CameraInfo) -> None:
        if self.lockstep:
            self._gate.announce(_ns(msg.header.stamp))

    def _on_twist_cmd(self, msg: TwistStamped) -> None:
        t = msg.twist
        z = np.array([t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z])
        if not np.all(np.isfinite(z)):
            self.get_logger().warn(
                "twist_cmd: non-finite twist ignored (zero until a valid one)",
                throttle_duration_sec=1.0,
            )
            z = np.zeros(6)
        if self.lockstep:
            self._gate.deliver(_ns(msg.header.stamp), z)
            self._try_step()
        else:
            self._twist, self._twist_wall = z, time.monotonic()

    def _on_state(self, js: JointState) -> None:
        if len(js.position) != 6 or not all(map(math.isfinite, js.position)):
            self.get_logger().error(
                f"joint_states: need 6 finite positions, got {list(js.position)}; not answered",
                throttle_duration_sec=1.0,
            )
            return
        if js.name and list(js.name) != self._names:
            self.get_logger().error(
                f"joint_states: joints {list(js.name)}, expected {self._names}; not answered",
                throttle_duration_sec=1.0,
            )
            return
        if self.lockstep:
            k = _ns(js.header.stamp)
            if self._last_state_ns is not None and k + NS <= self._last_state_ns:
                # time went back by a second or more: the sim restarted; forget the old run
                self._states.clear()
                self._gate.clear()
                self._twist = np.zeros(6)
                self.get_logger().info("joint_states: time went back; lockstep restarts")
            self._last_state_ns = k
            self._states[k] = js
            self._try_step()
        else:
            if time.monotonic() - self._twist_wall > self.p["twist_timeout_s"]:
                self._twist = np.zeros(6)
            self._answer(js)

    def _try_step(self) -> None:
        while self._states:
            k = min(self._states)
            missing = self._gate.missing(k)
            if missing:
                now = time.monotonic()
                if self._waiting_since is None:
                    self._waiting_since = now
                if now - self._waiting_since < self.p["sync_timeout_s"]:
                    return
                self.get_logger().warn(
                    f"step t={k / NS:.3f} s: no twist_cmd for {len(missing)} frame(s) within "
                    f"{self.p['sync_timeout_s']} s; going ahead without",
                    throttle_duration_sec=1.0,
                )
            self._waiting_since = None
            self._answer(self._states.pop(k))
            for _, z in self._gate.take(k):  # due frames act from the next step on
                if z is not None:
                    self._twist = z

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

    def _answer(self, js: JointState) -> None:
        q = np.asarray(js.position, float)
        self._last_q = q
        v = np.asarray(js.velocity, float) if len(js.velocity) == 6 else np.zeros(6)
        if not np.all(np.isfinite(v)):
            v = np.zeros(6)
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
        header = Header(stamp=js.header.stamp)
        self.pub_cmd.publish(
            JointVelocityCommand(header=header, name=self._names, velocity=q_dot.tolist())
        )
        z = self.mapper.J @ v  # the measured camera twist, at this state's q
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
