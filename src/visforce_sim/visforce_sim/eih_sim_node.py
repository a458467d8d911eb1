"""ROS shell around :class:`visforce_sim.eyeinhand.EyeInHandStation`: the eye-in-hand station
of Gans et al. (SIPVS), a Staubli TX90 with a wrist camera over a planar target.

Publishes (relative names: the eye-in-hand graph runs under ``/eih``; stamped with the time
of the step they describe):
  /clock                 rosgraph_msgs/Clock                 every step, lockstep mode only
  joint_states           sensor_msgs/JointState              1 kHz, true positions, velocities
  camera/image_raw       sensor_msgs/Image                   30 Hz rgb8 640x480, stamp = capture
  camera/camera_info     sensor_msgs/CameraInfo              with every image, same header
  sim/ground_truth       visforce_msgs/EyeInHandGroundTruth  1 kHz (tests and reports only)
Subscribes:
  joint_velocity_cmd     visforce_msgs/JointVelocityCommand  header.stamp = state it answers
Services:
  sim/reset              std_srvs/Trigger                    back to the start pose

The clocks, the lockstep protocol, the watchdog and the camera pipeline are the constrained
station's (:mod:`visforce_sim.sim_node`). The drive is a joint-velocity interface with
velocity and acceleration limits and stops at the joint ranges (the core's ``step``). Its safe
command -- a rejected command, or no answer in time -- is zero velocity, reached within the
acceleration limits: the watchdog's damping is zero and its values are velocities.

Bad commands (each logged, at most once a second per field, and counted in ``self.rejected``
by ``"<topic>.<field>"``; the watchdog's ``rejected_commands`` counts the first two):
  joint_velocity_cmd.name      not the six joints in order: the safe command (zero velocity)
  joint_velocity_cmd.velocity  not six finite values: the safe command; finite values beyond
                               the velocity limits are saturated by the drive (not rejected)
  joint_velocity_cmd.header.stamp  lockstep: a command answering no state the sim waits for
                               (an old state, a repeat, a future one): ignored

Start pose (``start_from``): ``pose_error`` puts the camera at ``initial_pose_error`` = [x (m),
u phi (rad)] from the goal (the paper's e_p, eq. 11: the current camera's pose in the goal
frame), solved by inverse kinematics on the goal configuration's branch; ``q`` starts at
``initial_q``.

Parameters (``PARAMS``): the clocks, start and camera pipeline of every station's node
(:data:`visforce_sim.sim_node.COMMON_PARAMS`), ``start_from`` and ``initial_pose_error``,
and the station's own: every field of :class:`~visforce_sim.eyeinhand.EyeInHandConfig` from
its one table (``EyeInHandConfig.params()``: ``acceleration_limits``, ``goal_position``, ...,
nested ones dotted: ``camera.focal_px``, ``target.*``); its ``dt`` must be the node's fixed
1 ms step, and the node renders when ``render`` and ``camera.enabled`` (both only at start)
hold. Station settings set live must form a valid config and apply at the next ``sim/reset``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Pose, Quaternion
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from visforce_msgs.msg import EyeInHandGroundTruth, JointVelocityCommand
from visforce_runtime.fastmsg import builder
from visforce_runtime.node_main import run_node
from visforce_runtime.params import P
from visforce_runtime.rejects import Rejections
from visforce_sim.eyeinhand import (
    EyeInHandConfig,
    EyeInHandStation,
    IKError,
    rotvec_from_matrix,
)
from visforce_sim.render_process import ProcessRenderer
from visforce_sim.sim_node import (
    COMMON_PARAMS,
    NS_PER_STEP,
    RESTART_ONLY,
    RESYNC_WINDOW_NS,
    SimNode,
    fixed_dt,
)
from visforce_sim.watchdog import Watchdog, WatchdogConfig

#: the paper's section-6 start (Gans et al., SIPVS, section 6): [-250, -200, -100] mm and
#: u phi = [0.5749, 0.0859, 1.0954] rad
EXPERIMENT_ERROR = [-0.25, -0.2, -0.1, 0.5749, 0.0859, 1.0954]
#: the station's parameters: EyeInHandConfig's whole table (nested ones dotted,
#: ``target.size``). ``dt`` must be the node's fixed 1 ms step (NS_PER_STEP); ``render``
#: (only at start) and ``camera.enabled`` both must hold for the node to render.
STATION_PARAMS = EyeInHandConfig.params()
#: the eye-in-hand station's node: the common ones, the start pose, then the station's
PARAMS = [
    *COMMON_PARAMS,
    P(
        "start_from",
        "pose_error",
        "start pose: pose_error (initial_pose_error from the goal) or q (initial_q)",
        choices=("pose_error", "q"),
    ),
    P(
        "initial_pose_error",
        EXPERIMENT_ERROR,
        "start camera pose in the goal frame, [x, u phi] (eq. 11's e_p)",
        -3.2,
        3.2,
        length=6,
        unit="m, rad",
    ),
    *STATION_PARAMS,
]

_joint_state, _header = builder(JointState), builder(Header)
_gt = builder(EyeInHandGroundTruth)


class EyeInHandSimNode(SimNode):
    """The eye-in-hand station's node (see the module doc)."""

    PARAMS = PARAMS
    RESTART_ONLY = RESTART_ONLY | {"render"}
    NODE_NAME = "sim"

    def __init__(self, **kwargs: Any) -> None:
        self.rejected = Rejections()  # rejected commands by "<topic>.<field>"
        super().__init__(**kwargs)

    def _reject(self, key: str, why: str) -> None:
        """Count a rejected input under ``key`` ("<topic>.<field>") and log why (throttled
        per key: :class:`visforce_runtime.rejects.Rejections`)."""
        self.rejected.reject(self.get_logger(), key, why)

    def _on_command(self, msg: JointVelocityCommand) -> None:
        if self.lockstep:
            st = msg.header.stamp
            ns = st.sec * 1_000_000_000 + st.nanosec
            age_ns = self._k * NS_PER_STEP - ns
            current = (st.sec, st.nanosec) == self._state_stamp and not self._answered
            if not (current or (self._degraded and 0 < age_ns <= RESYNC_WINDOW_NS)):
                self._reject(
                    "joint_velocity_cmd.header.stamp",
                    f"t = {ns / 1e9:.3f} s answers no state waiting (the sim is at "
                    f"t = {self._k * NS_PER_STEP / 1e9:.3f} s); ignored",
                )
        super()._on_command(msg)

    def _log_rejected(self) -> None:
        reason = self.watchdog.reason
        field = reason.split(":", 1)[0].split("[", 1)[0].strip() or "velocity"
        self._reject(
            f"joint_velocity_cmd.{field}",
            f"{reason}; applying the safe command (zero velocity); "
            f"{self.watchdog.rejected} rejected so far",
        )

    def _describe(self) -> str:
        e = self._start_error
        where = (
            f"start at e_p = {np.round(e, 4).tolist()}" if e is not None else "start at initial_q"
        )
        return f"TX90 eye-in-hand, {where}, d* = {self.station.d_star:.3f} m"

    def _station_config(self, values: dict[str, Any]) -> dict[str, Any]:
        """The core's config dict (flat, dotted): STATION_PARAMS, ``initial_q`` only when the
        start is ``q`` (a pose-error start is solved from the goal), ``render`` only with
        ``camera.enabled``."""
        fixed_dt(values)
        cfg = {p.name: values[p.name] for p in STATION_PARAMS if p.name != "initial_q"}
        if values["start_from"] == "q":
            cfg["initial_q"] = values["initial_q"]
        cfg["render"] = bool(values["render"] and values["camera.enabled"])
        return cfg

    def _camera_on(self) -> bool:
        return bool(self.p["camera.enabled"] and self.p["render"])

    def _check_config(self, cfg: dict[str, Any]) -> None:
        EyeInHandConfig.from_params(cfg)

    def _make_station(self) -> None:
        cfg = self._station_config(self.p)
        self._station_cfg = cfg
        station = EyeInHandStation(EyeInHandConfig.from_params(cfg))
        self._start_error = None
        if self.p["start_from"] == "pose_error":
            e = np.asarray(self.p["initial_pose_error"], float)
            try:
                q0 = station.ik_from_error(e)
            except IKError as exc:
                raise ValueError(f"initial_pose_error {e.tolist()}: {exc}") from exc
            self._start_error = e
        else:
            q0 = np.asarray(self.p["initial_q"], float)
        station.reset(q0)
        self.station = station
        self.watchdog = Watchdog(
            WatchdogConfig(
                joint_names=tuple(station.joint_names),
                timeout=float(self.p["realtime.command_timeout_s"]),
                damping=(0.0,) * 6,  # safe command: zero velocity
                tau_limit=tuple(float(v) for v in station.v_max),
                value_name="velocity",
            )
        )
        self._reset_stepping()

    def _create_io(self, reliable: QoSProfile) -> None:
        self.pub_js = self.create_publisher(JointState, "joint_states", reliable)
        self.pub_gt = self.create_publisher(EyeInHandGroundTruth, "sim/ground_truth", reliable)
        self._sub_cmd = self.create_subscription(
            JointVelocityCommand, "joint_velocity_cmd", self._on_command, reliable
        )

    def _make_renderer(self) -> ProcessRenderer:
        return ProcessRenderer(
            self._station_cfg,
            width=int(self.station.cfg.camera.width),
            height=int(self.station.cfg.camera.height),
            station="eyeinhand",
        )

    def _command_values(self, msg: JointVelocityCommand) -> Any:
        return msg.velocity

    def _camera_info_dict(self) -> dict:
        return self.station.camera_info

    def _true_qdot(self) -> np.ndarray:
        return np.array(self.station.data.qvel)

    def _publish_station_state(self, stamp: Time) -> None:
        q, qd = self.station.joint_state()
        self._state_msg = _joint_state(
            header=_header(stamp=stamp),
            name=self._joint_names,
            position=q.tolist(),
            velocity=qd.tolist(),
            effort=[],
        )
        self._wrench_now = None
        self._pub(self.pub_js, self._state_msg)

    def _ground_truth_msg(self, stamp: Time) -> EyeInHandGroundTruth:
        g = self.station.ground_truth()
        R, t = g.camera_in_goal
        x, y, z, w = _quaternion(R)
        px = g.pixels
        return _gt(
            header=_header(stamp=stamp, frame_id="camera_goal"),
            q=g.q.tolist(),
            q_dot=g.q_dot.tolist(),
            at_joint_limit=[bool(b) for b in g.at_joint_limit],
            camera_in_goal=Pose(
                position=Point(x=float(t[0]), y=float(t[1]), z=float(t[2])),
                orientation=Quaternion(x=x, y=y, z=z, w=w),
            ),
            d_star=float(g.d_star),
            feature_ids=[int(i) for i in g.feature_ids],
            feature_u=px[:, 0].tolist(),
            feature_v=px[:, 1].tolist(),
            feature_depth=g.depths.tolist(),
            feature_in_view=[bool(b) for b in g.in_view],
            watchdog_state=int(self.watchdog.state),
            rejected_commands=int(self.watchdog.rejected),
            timeouts=int(self.watchdog.timeouts),
        )


def _quaternion(R: np.ndarray) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation matrix, w >= 0 (via the rotation vector: exact, robust)."""
    r = rotvec_from_matrix(R)
    phi = float(np.linalg.norm(r))
    if phi < 1e-12:
        return 0.0, 0.0, 0.0, 1.0
    u = r / phi
    s = math.sin(0.5 * phi)
    x, y, z, w = (float(u[0] * s), float(u[1] * s), float(u[2] * s), math.cos(0.5 * phi))
    return (x, y, z, w) if w >= 0 else (-x, -y, -z, -w)


def main(args: list[str] | None = None) -> int:
    return run_node(EyeInHandSimNode, args)
