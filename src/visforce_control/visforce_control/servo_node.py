"""ROS shell around :class:`visforce_control.servo.session.ServoSession`: the servo node.

Gans et al., "SIPVS", and its baselines on an eye-in-hand camera: one law step per tracked
camera frame, the commanded camera twist out.

Subscribes (relative names: the eye-in-hand graph runs under the namespace ``/eih``):
  features             visforce_msgs/ImageFeatures   tracked points (ids, pixels, per-point
                                                     status), stamp = capture
  camera/camera_info   sensor_msgs/CameraInfo        the calibration K (the law's A)
  camera_twist         geometry_msgs/TwistStamped    the camera's measured twist (the arm
                                                     node's, from the encoders), 1 kHz
  sim/ground_truth     visforce_msgs/EyeInHandGroundTruth  read only by IBVS with
                                                     ``ibvs_depth: true`` (the true depths
                                                     the paper gives that baseline)
Publishes:
  twist_cmd            geometry_msgs/TwistStamped    the commanded camera twist (v, omega) in
                                                     the camera frame, stamp = the frame's
                                                     capture; zero when inactive
  servo/state          visforce_msgs/VisualServoState  every internal signal of the step
Services:
  servo/teach_goal     std_srvs/Trigger              the last tracked points become the goal
  servo/reset          std_srvs/Trigger              forget the run (estimates, twist)

The law (``method``: ibvs | pbvs | vs25d | sipvs) and every gain are parameters, switchable
at run time (``visforce param set /eih/servo method pbvs``); each law has its own gains
(``sipvs.k``, ``pbvs.k``, ...), so a switch takes the new law's set. The goal comes from
``goal_file`` (YAML ``{ids: [...], u: [...], v: [...]}``, written by a teach) or from
``servo/teach_goal``. The law's parameters are
:class:`~visforce_control.servo.session.ServoConfig`'s table (``SERVO_SPEC``): its fields as
they are, the gains once per law, and ``use_ids`` with ``[-1]`` for "all" (a ROS array
parameter cannot default to empty). With fewer than ``min_points`` of the goal's points
tracked the node commands a zero twist (the arm holds) and says why in ``servo/state``; it
resumes when they return.

Bad input (each rejection is logged, at most once a second per field, and counted in
``self.rejected`` by ``"<topic>.<field>"``; nothing rejected reaches the law's integrators):
  features            ids, u and v of different lengths, repeated ids
                      (``.ids``, ``.u``, ``.v``), a status that is not
                      TRACKING/LOST/ERROR (``.status``), a frame older than the last or a
                      repeat of it, or one that jumps by ``JUMP_NS`` or more from it either
                      way (``.header.stamp``): the frame is not stepped, the twist for it is
                      zero; a frame after a gap that is within ``FRAME_WINDOW_NS`` of the
                      measured twists' time (a restarted tracker) is the run's and stepped.
                      The frame after a jump that continues it (the sim restarted)
                      restarts the run (as servo/reset) and is stepped. A TRACKING point
                      with a non-finite pixel or one outside the camera_info's image (by
                      more than ``PIXEL_SLACK``; ``.u``/``.v``) is taken as LOST. Ids not in
                      the goal are not used. A point_status of another length than ids
                      (``.point_status``, counted): the message's status stands for every
                      point.
  camera/camera_info  a k that is not a finite pinhole calibration (fx, fy in (0, 1e6],
                      |cx|, |cy| <= 1e6, second-row skew 0, last row 0 0 1; ``.k``): ignored.
  camera_twist        non-finite, |v| > ``MAX_SPEED_M_S`` or |omega| > ``MAX_RATE_RAD_S``
                      (``.twist``), older than the last or a jump (``.header.stamp``, as
                      features; the sample after a jump that continues it restarts the
                      measured history): ignored.
  sim/ground_truth    (read only for ibvs_depth true) feature_ids and feature_depth of
                      different lengths or a depth not finite in (0, 100] m
                      (``.feature_depth``): ignored.
"""

from __future__ import annotations

import bisect
import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from geometry_msgs.msg import Twist, TwistStamped, Vector3
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from visforce_control.arm import StampGuard
from visforce_control.servo.session import ServoConfig, ServoSession
from visforce_msgs.msg import EyeInHandGroundTruth, ImageFeatures, VisualServoState
from visforce_runtime.node_main import run_node
from visforce_runtime.params import P, declare
from visforce_runtime.rejects import Rejections

NS = 1_000_000_000
TWIST_HISTORY = 2000  # [states] of measured twists kept (2 s at 1 kHz)
JUMP_NS = NS  # a stamp this far from the last one (either way) is a jump (or a restart)
MAX_SPEED_M_S = 20.0  # a measured camera twist beyond these is not real (the TX90's joint
MAX_RATE_RAD_S = 50.0  # limits give the camera at most about 10 m/s and 25 rad/s)
PIXEL_SLACK = 2.0  # [px] a tracked point this far outside the image is not real
STATUSES = (ImageFeatures.TRACKING, ImageFeatures.LOST, ImageFeatures.ERROR)
FRAME_WINDOW_NS = NS // 5  # a frame after a gap is the run's when this near its measured time

#: each law keeps its own gains (``<method>.k`` ...), so a switch of ``method`` at run time
#: takes that law's tuned set; the adaptation gains belong to the laws that adapt
GAIN_KEYS = {
    "ibvs": ("k", "k_xi", "k_v", "gamma_theta"),
    "pbvs": ("k", "k_xi", "k_v"),
    "vs25d": ("k", "k_xi", "k_v"),
    "sipvs": ("k", "k_xi", "k_v", "gamma_theta", "gamma_d"),
}
_SPEC = {p.name: p for p in ServoConfig.params()}
#: ServoConfig's fields that are parameters as they are (the gains are per law, ``use_ids``
#: has its own form: a ROS array parameter cannot default to empty)
COMMON_KEYS = [n for n in _SPEC if n not in {g for gains in GAIN_KEYS.values() for g in gains}]
_USE_IDS = P(
    "use_ids",
    [-1],
    "IBVS and SIPVS use only these goal points ([-1]: all); the image term sums over them, so "
    "their number sets the gains",
    -1,
    100000,
)
PARAMS = [
    _SPEC["method"],
    _SPEC["ibvs_depth"],
    *(
        dataclasses.replace(_SPEC[g], name=f"{m}.{g}", description=f"{m}: {_SPEC[g].description}")
        for m, gains in GAIN_KEYS.items()
        for g in gains
    ),
    *(
        _USE_IDS if k == "use_ids" else _SPEC[k]
        for k in COMMON_KEYS
        if k not in ("method", "ibvs_depth")
    ),
    P("goal_file", "", "goal features YAML (ids, u, v); empty: teach with servo/teach_goal"),
    P(
        "save_goal_file",
        "",
        "servo/teach_goal also writes the taught goal here (YAML); empty: it does not",
    ),
    P(
        "teach_first_frame",
        False,
        "teach the goal from the first frame with at least min_points tracked points (as "
        "servo/teach_goal would), e.g. with the arm started at the goal pose",
    ),
    P("frame_id", "camera_optical", "header.frame_id of the twist (the camera frame)"),
]


def _ns(stamp: Any) -> int:
    return stamp.sec * NS + stamp.nanosec


class ServoNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("servo", **kwargs)
        self.p = declare(self, PARAMS, self._on_change)
        self.session: ServoSession | None = None
        self._A: np.ndarray | None = None
        self._last_features: ImageFeatures | None = None
        self._twist_ns: list[int] = []
        self._twists: dict[int, np.ndarray] = {}
        self._depths: dict[int, dict[int, float]] = {}
        self._size: tuple[int, int] | None = None  # camera_info's (width, height), if given
        self._frames = StampGuard(JUMP_NS)  # the features' stamps
        self._twist_stamps = StampGuard(JUMP_NS)  # the measured twists' stamps
        self.rejected = Rejections()  # rejected inputs by "<topic>.<field>"
        self._goal_pending = self._read_goal_file(self.p["goal_file"])
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_twist = self.create_publisher(TwistStamped, "twist_cmd", reliable)
        self.pub_state = self.create_publisher(VisualServoState, "servo/state", reliable)
        self.create_subscription(ImageFeatures, "features", self._on_features, reliable)
        self.create_subscription(CameraInfo, "camera/camera_info", self._on_info, reliable)
        self.create_subscription(
            TwistStamped, "camera_twist", self._on_twist, QoSProfile(depth=1000)
        )
        self.create_subscription(
            EyeInHandGroundTruth, "sim/ground_truth", self._on_truth, QoSProfile(depth=1000)
        )
        self.create_service(Trigger, "servo/teach_goal", self._on_teach)
        self.create_service(Trigger, "servo/reset", self._on_reset)
        self.get_logger().info(
            f"servo ready: {self.p['method']}, goal "
            f"{'from ' + self.p['goal_file'] if self._goal_pending else 'not taught yet'}"
        )

    # ---- configuration ---------------------------------------------------------------
    def _config(self, values: dict | None = None) -> ServoConfig:
        """The session's config: the common keys and the selected law's own gains."""
        v = {**self.p, **(values or {})}
        m = v["method"]
        gains = {g: v[f"{m}.{g}"] for g in GAIN_KEYS[m]}
        common = {k: v[k] for k in COMMON_KEYS if k != "use_ids"}
        use = tuple(int(i) for i in v["use_ids"] if int(i) >= 0)
        return ServoConfig(**common, use_ids=use, **gains)

    def _on_change(self, changed: dict[str, Any]) -> str | None:
        if "goal_file" in changed:
            try:
                goal = self._read_goal_file(changed["goal_file"])
            except ValueError as exc:
                return str(exc)
            if goal and self.session is not None:
                try:
                    self.session.set_goal(*goal)
                except ValueError as exc:
                    return f"goal_file: {exc}"
            self._goal_pending = goal
        law = {k: v for k, v in changed.items() if k in COMMON_KEYS or "." in k}
        if law:
            try:
                cfg = self._config(law)
                cfg.validate()
                for m in {k.split(".")[0] for k in law if "." in k} - {cfg.method}:
                    self._config({**law, "method": m}).validate()  # a law not active now
            except (ValueError, TypeError) as exc:
                return str(exc)
            if self.session is not None:
                self.session.set_config(cfg)
                self.get_logger().info(f"law {cfg.method}, gains updated")
        return None

    def _read_goal_file(self, path: str) -> tuple[list[int], np.ndarray] | None:
        if not path:
            return None
        try:
            doc = yaml.safe_load(Path(path).read_text())
            ids = [int(i) for i in doc["ids"]]
            px = np.column_stack([np.asarray(doc["u"], float), np.asarray(doc["v"], float)])
        except (OSError, KeyError, TypeError, ValueError, yaml.YAMLError) as exc:
            raise ValueError(f"goal_file: cannot read {path!r}: {exc}") from None
        if len(ids) != px.shape[0] or not np.all(np.isfinite(px)):
            raise ValueError(f"goal_file: {path!r} needs as many finite u, v as ids")
        if len(set(ids)) != len(ids) or len(ids) < self.p["min_points"]:
            raise ValueError(
                f"goal_file: {path!r} needs at least min_points = {self.p['min_points']} "
                f"distinct ids, has {len(set(ids))} of {len(ids)}"
            )
        return ids, px

    # ---- inputs ------------------------------------------------------------------------
    def _reject(self, key: str, why: str) -> None:
        """Count a rejected input under ``key`` ("<topic>.<field>") and log why (throttled
        per key: :class:`visforce_runtime.rejects.Rejections`)."""
        self.rejected.reject(self.get_logger(), key, why)

    def _on_info(self, msg: CameraInfo) -> None:
        K = np.asarray(msg.k, float).reshape(3, 3)
        with np.errstate(all="ignore"):
            ok = (
                np.all(np.isfinite(K))
                and 0.0 < K[0, 0] <= 1e6
                and 0.0 < K[1, 1] <= 1e6
                and abs(K[0, 1]) <= 1e6
                and abs(K[0, 2]) <= 1e6
                and abs(K[1, 2]) <= 1e6
                and K[1, 0] == 0.0
                and K[2].tolist() == [0.0, 0.0, 1.0]
            )
        if not ok:
            self._reject(
                "camera/camera_info.k",
                f"{K.reshape(-1).tolist()} is not a finite pinhole calibration; ignored",
            )
            return
        w, h = int(msg.width), int(msg.height)
        self._size = (w, h) if w > 0 and h > 0 else None
        if self._A is None or not np.allclose(K, self._A):
            self._A = K
            goal = self.session.goal if self.session is not None else None
            self.session = ServoSession(self._config(), K)
            try:
                if goal:
                    self.session.set_goal(list(goal), np.array(list(goal.values())))
                elif self._goal_pending:
                    self.session.set_goal(*self._goal_pending)
            except ValueError as exc:  # never here after _read_goal_file; never a crash
                self.get_logger().error(f"goal: {exc}; teach one with servo/teach_goal")

    def _on_twist(self, msg: TwistStamped) -> None:
        t = msg.twist
        z = np.array([t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z])
        if not np.all(np.isfinite(z)):
            self._reject("camera_twist.twist", f"non-finite {z.tolist()}; ignored")
            return
        if np.linalg.norm(z[:3]) > MAX_SPEED_M_S or np.linalg.norm(z[3:]) > MAX_RATE_RAD_S:
            self._reject(
                "camera_twist.twist",
                f"{z.tolist()} beyond |v| {MAX_SPEED_M_S} m/s, |omega| {MAX_RATE_RAD_S} rad/s; "
                "ignored",
            )
            return
        k = _ns(msg.header.stamp)
        last = self._twist_stamps.last
        verdict = self._twist_stamps.check(k)
        if verdict == "ok" and self._twist_ns and k == self._twist_ns[-1]:
            return  # a repeat (the arm answered a state twice): the same twist
        if verdict in ("stale", "jump"):
            self._reject(
                "camera_twist.header.stamp",
                f"t = {k / NS:.3f} s {'is older than' if verdict == 'stale' else 'jumps from'} "
                f"the last one ({last / NS:.3f} s); ignored",
            )
            return
        if verdict == "restart":  # time jumped and went on from there: the sim restarted
            self._twist_ns.clear()
            self._twists.clear()
            self._depths.clear()
            self.get_logger().info("camera_twist: time jumped; the measured history restarts")
        self._twist_ns.append(k)
        self._twists[k] = z
        if len(self._twist_ns) > TWIST_HISTORY:
            del self._twists[self._twist_ns.pop(0)]

    def _on_truth(self, msg: EyeInHandGroundTruth) -> None:
        if self.p["method"] != "ibvs" or self.p["ibvs_depth"] != "true":
            return
        d = np.asarray(msg.feature_depth, float)
        if len(msg.feature_ids) != len(d) or not np.all(np.isfinite(d) & (d > 0) & (d <= 100)):
            self._reject(
                "sim/ground_truth.feature_depth",
                f"{len(msg.feature_ids)} ids, depths {d.tolist()}: need one finite depth in "
                "(0, 100] m per id; ignored",
            )
            return
        self._depths[_ns(msg.header.stamp)] = dict(zip(msg.feature_ids, d.tolist(), strict=True))
        if len(self._depths) > TWIST_HISTORY:
            del self._depths[min(self._depths)]

    def _twist_at(self, k: int) -> np.ndarray:
        """The measured twist at stamp k: the latest at or before it (zero if none)."""
        i = bisect.bisect_right(self._twist_ns, k) - 1
        return self._twists[self._twist_ns[i]] if i >= 0 else np.zeros(6)

    def _features_bad(self, msg: ImageFeatures) -> tuple[str, str]:
        """(field, why) of a features message that cannot be stepped, or ("", "")."""
        n = len(msg.ids)
        for name in ("u", "v"):
            if len(getattr(msg, name)) != n:
                return name, f"{n} ids but {len(getattr(msg, name))} {name}"
        if len(set(msg.ids)) != n:
            return "ids", f"repeated ids {list(msg.ids)}"
        if msg.status not in STATUSES:
            return "status", f"{msg.status} is not TRACKING, LOST or ERROR"
        return "", ""

    def _on_features(self, msg: ImageFeatures) -> None:
        self._last_features = msg  # (a teach from a malformed one is refused)
        k = _ns(msg.header.stamp)
        field, why = self._features_bad(msg)
        if field:
            self._reject(f"features.{field}", f"{why}; zero twist for the frame")
            self._publish(msg.header.stamp, None, "malformed features")
            return
        last = self._frames.last
        verdict = self._frames.check(k)
        if verdict == "ok" and k == last:
            verdict = "stale"  # a repeated frame: stepped once only
        now = self._twist_stamps.last  # the run's time, from the 1 kHz measured twists
        if verdict == "jump" and k > last and now is not None and abs(k - now) < FRAME_WINDOW_NS:
            # frames resume after a gap (a restarted tracker) at the run's time: taken
            self._frames.last = k
            verdict = "ok"
        if verdict in ("stale", "jump"):
            what = "jumps from" if verdict == "jump" else "is not after"
            self._reject(
                "features.header.stamp",
                f"t = {k / NS:.3f} s {what} the last frame ({last / NS:.3f} s); zero twist",
            )
            self._publish(msg.header.stamp, None, f"features stamp {what} the last frame")
            return
        if verdict == "restart" and self.session is not None:
            self.session.reset()  # time jumped and went on from there: the sim restarted
            self.get_logger().info("features: time jumped; the run restarts")
        if len(msg.point_status) not in (0, len(msg.ids)):
            self._reject(
                "features.point_status",
                f"{len(msg.ids)} ids but {len(msg.point_status)} point_status: the message "
                "status stands for every point",
            )
        if self.p["teach_first_frame"] and self.session is not None and not self.session.goal:
            ok, why = self._teach()
            if not ok:
                self.get_logger().warn(f"teach_first_frame: {why}", throttle_duration_sec=2.0)
        if self.session is None:
            out_reason = "no camera_info yet (the calibration is unknown)"
            self._publish(msg.header.stamp, None, out_reason)
            return
        n = len(msg.ids)
        ok = (
            np.asarray(msg.point_status, int) == ImageFeatures.TRACKING
            if len(msg.point_status) == n
            else np.full(n, msg.status == ImageFeatures.TRACKING)
        )
        if msg.status == ImageFeatures.ERROR:
            ok[:] = False
        px = np.column_stack([np.asarray(msg.u, float), np.asarray(msg.v, float)]).reshape(-1, 2)
        self._check_pixels(px, ok)
        out = self.session.step(
            k / NS,
            list(msg.ids),
            px,
            ok,
            self._twist_at(k),
            depths=self._depths.get(k),
        )
        if not out.active:
            self.get_logger().warn(f"holding: {out.reason}", throttle_duration_sec=2.0)
        self._publish(msg.header.stamp, out, out.reason)

    def _check_pixels(self, px: np.ndarray, ok: np.ndarray) -> None:
        """A TRACKING point whose pixel is not finite or not in the image is taken as LOST."""
        with np.errstate(invalid="ignore"):
            bad = ~np.isfinite(px)
            if self._size is not None:
                w, h = self._size
                lo, hi = -0.5 - PIXEL_SLACK, np.array([w, h]) - 0.5 + PIXEL_SLACK
                bad |= (px < lo) | (px > hi)
        for j, name in enumerate("uv"):
            hit = ok & bad[:, j]
            if hit.any():
                self._reject(
                    f"features.{name}",
                    f"tracked points with {name} {px[hit, j].tolist()} (not in the "
                    f"{self._size or 'unknown'} image): taken as LOST",
                )
        ok &= ~bad.any(axis=1)

    def _publish(self, stamp, out, reason: str) -> None:
        header = Header(stamp=stamp, frame_id=self.p["frame_id"])
        tw = out.twist if out is not None and out.active else np.zeros(6)
        self.pub_twist.publish(
            TwistStamped(
                header=header,
                twist=Twist(
                    linear=Vector3(x=float(tw[0]), y=float(tw[1]), z=float(tw[2])),
                    angular=Vector3(x=float(tw[3]), y=float(tw[4]), z=float(tw[5])),
                ),
            )
        )
        st = VisualServoState(header=header, method=self.p["method"])
        st.active = bool(out is not None and out.active)
        st.reason = reason
        if out is not None:
            st.point_ids = [int(i) for i in out.point_ids]
            st.e_i = [float(x) for x in out.e_i]
            st.e_p = [float(x) if math.isfinite(x) else 0.0 for x in out.e_p]
            st.d_star_hat = float(out.d_star_hat) if math.isfinite(out.d_star_hat) else 0.0
            st.theta_hat = [float(x) for x in out.theta_hat]
            st.twist = [float(x) for x in tw]
            st.twist_dot = [float(x) for x in out.twist_dot]
        st.lyapunov = float("nan")
        self.pub_state.publish(st)

    # ---- services ----------------------------------------------------------------------
    def _on_teach(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        resp.success, resp.message = self._teach()
        return resp

    def _teach(self) -> tuple[bool, str]:
        """The last tracked points become the goal (and go to ``save_goal_file``)."""
        f = self._last_features
        if self.session is None or f is None:
            return False, "no camera_info or no features yet"
        if not len(f.u) == len(f.v) == len(f.ids):
            return False, "the last features are malformed (ids, u, v differ in length)"
        ok = [
            i
            for i in range(len(f.ids))
            if (len(f.point_status) != len(f.ids) or f.point_status[i] == ImageFeatures.TRACKING)
            and math.isfinite(f.u[i])
            and math.isfinite(f.v[i])
        ]
        try:
            self.session.set_goal([f.ids[i] for i in ok], np.array([[f.u[i], f.v[i]] for i in ok]))
        except ValueError as exc:
            return False, str(exc)
        msg = f"goal taught: {len(ok)} points"
        path = self.p["save_goal_file"]
        if path:
            goal = self.session.goal
            doc = {
                "ids": [int(i) for i in goal],
                "u": [float(p[0]) for p in goal.values()],
                "v": [float(p[1]) for p in goal.values()],
            }
            try:
                Path(path).parent.mkdir(parents=True, exist_ok=True)
                Path(path).write_text(yaml.safe_dump(doc, default_flow_style=None))
            except OSError as exc:
                return False, f"{msg}, but save_goal_file: {exc}"
            msg += f", written to {path}"
        self.get_logger().info(msg)
        return True, msg

    def _forget_inputs(self) -> None:
        self._twist_ns.clear()
        self._twists.clear()
        self._depths.clear()

    def _on_reset(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        self._forget_inputs()
        if self.session is not None:
            self.session.reset()
        resp.success, resp.message = True, "servo reset (estimates and twist)"
        return resp


def main(args: list[str] | None = None) -> int:
    return run_node(ServoNode, args)
