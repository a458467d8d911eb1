"""ROS shell around :class:`visforce_control.constrained_control.VisualForceController`, 1 kHz.

Subscribes:
  /joint_states          sensor_msgs/JointState               encoder positions, 1 kHz
  /jr3/wrench            geometry_msgs/WrenchStamped          JR3, sensor frame, 1 kHz
  /tracker/features      visforce_msgs/ImageFeatures          marker pixel, 30 Hz, capture stamp
  /camera/camera_info    sensor_msgs/CameraInfo               tells which frames to expect
  /trajectory/desired    visforce_msgs/VisualForceTrajectory  x_sd, lambda_d, phase
Publishes:
  /joint_effort_cmd      visforce_msgs/JointEffortCommand     stamp = the state it answers
  /controller/state      visforce_msgs/VisualForceControllerState  every internal signal
  /controller/hold       std_msgs/Bool                        HOLD flag, on change (latched)
Services:
  /controller/reset      std_srvs/Trigger                     restart (clears a force STOP)

Clocks (``clock_mode``):
  lockstep  answers state k when the state, the wrench and the trajectory sample stamped k
            have all arrived, and every camera frame captured at or before t_k -
            ``vision_delay_s`` has its features: a frame is used exactly ``vision_delay_s``
            after capture, so runs are deterministic. A missing input is waited for at most
            ``sync_timeout_s`` of wall time, then the step goes ahead without it (logged).
  realtime  answers every state as it arrives, with the latest wrench, the latest trajectory
            sample carried to the state's time by a second-order hold (so the designer may
            publish slower than 1 kHz), and the latest features (a frame is fused at its
            capture time from the encoder history, so its latency is compensated); it reports
            the lateness of each answer.
All gains are parameters with ranges, live-tunable (``visforce param set /controller K_d
"[25.0, 2.0]"``); structural ones (theorem, estimate error) restart the controller core.
"""

from __future__ import annotations

import bisect
import math
import time
from typing import Any

import numpy as np
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, JointState
from std_msgs.msg import Bool, Header
from std_srvs.srv import Trigger

from visforce_control.constrained_control import (
    ControllerConfig,
    Desired,
    VisualForceController,
)
from visforce_control.trajectory import extrapolate, sample_of
from visforce_msgs.msg import (
    ImageFeatures,
    JointEffortCommand,
    VisualForceControllerState,
    VisualForceTrajectory,
)
from visforce_runtime.fastmsg import builder
from visforce_runtime.node_main import run_node
from visforce_runtime.params import P, declare
from visforce_runtime.rejects import Rejections
from visforce_runtime.rt import set_fifo_priority

_header = builder(Header)
_command, _state = builder(JointEffortCommand), builder(VisualForceControllerState)

NS = 1_000_000_000
STRUCTURAL = {"theorem", "estimate_error", "estimate_signs", "dt", "velocity_cutoff_hz"}


def _gain_params() -> list[P]:
    cfg = ControllerConfig()
    out = []
    for name, (lo, hi) in ControllerConfig.RANGES.items():
        default = getattr(cfg, name)
        if isinstance(default, tuple):
            default = [float(x) for x in default]
            out.append(
                P(
                    name,
                    default,
                    f"{name} (see constrained_control.ControllerConfig)",
                    lo,
                    hi,
                    length=len(default),
                )
            )
        else:
            out.append(
                P(name, default, f"{name} (see constrained_control.ControllerConfig)", lo, hi)
            )
    return out


PARAMS = [
    P("clock_mode", "lockstep", "lockstep or realtime", choices=("lockstep", "realtime")),
    P("vision_delay_s", 0.030, "lockstep: a frame is used this long after capture [s]", 0.0, 1.0),
    P("sync_timeout_s", 2.0, "lockstep: wall wait for a missing input [s]", 0.01, 60.0),
    P(
        "first_sample_timeout_s",
        0.2,
        "lockstep: wall wait for an input not received yet since start, restart or reset "
        "(its first sample may have gone out before the subscription matched) [s]",
        0.0,
        60.0,
    ),
    P(
        "sched_priority",
        0,
        "realtime clock: SCHED_FIFO priority of the controller's threads (0 = normal policy)",
        0,
        98,
        read_only=True,
    ),
    P("joint_names", ["joint1", "joint2"], "joint names, in command order", length=2),
    *_gain_params(),
]


def _ns(stamp: Any) -> int:
    return stamp.sec * NS + stamp.nanosec


class _Refused:
    """A desired sample that failed its entry check: its step goes ahead, and the core holds
    over it (:meth:`visforce_control.constrained_control.Desired.rejected`)."""

    phase = VisualForceTrajectory.PHASE_IDLE

    def __init__(self, header: Any, reason: str) -> None:
        self.header, self.reason = header, reason


class ControllerNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("controller", **kwargs)
        self.p = declare(self, PARAMS, self._on_change)
        self.lockstep = self.p["clock_mode"] == "lockstep"
        self.ctrl = VisualForceController(self._config())
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        # publishers keep 1 s of 1 kHz history (as the sim's): a subscriber that stalls (a
        # starved recorder) gets every message late rather than losing the overwritten ones
        history = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.pub_cmd = self.create_publisher(JointEffortCommand, "joint_effort_cmd", history)
        self.pub_state = self.create_publisher(
            VisualForceControllerState, "controller/state", history
        )
        self.rejected = Rejections()  # rejected inputs, by "topic.field"
        self.create_subscription(JointState, "joint_states", self._on_state, reliable)
        self._subs = {
            "/jr3/wrench": self.create_subscription(
                WrenchStamped, "jr3/wrench", self._on_wrench, reliable
            ),
            "/tracker/features": self.create_subscription(
                ImageFeatures, "tracker/features", self._on_features, QoSProfile(depth=50)
            ),
            "/trajectory/desired": self.create_subscription(
                VisualForceTrajectory, "trajectory/desired", self._on_traj, reliable
            ),
        }
        self.create_subscription(
            CameraInfo, "camera/camera_info", self._on_info, QoSProfile(depth=50)
        )
        self.pub_hold = self.create_publisher(
            Bool,
            "controller/hold",
            QoSProfile(
                depth=1,
                reliability=ReliabilityPolicy.RELIABLE,
                durability=DurabilityPolicy.TRANSIENT_LOCAL,
            ),
        )
        self._hold = False
        self.pub_hold.publish(Bool(data=False))
        self.create_service(Trigger, "controller/reset", self._on_reset)
        self._joint_names = list(self.p["joint_names"])
        self._reset_buffers()
        self.lateness: list[float] = []
        if self.lockstep:
            self.create_timer(0.005, self._try_step)  # enforces sync_timeout_s
        # realtime only: in lockstep a FIFO controller gains nothing and starves the recorder
        problem = None if self.lockstep else set_fifo_priority(int(self.p["sched_priority"]))
        if problem:
            self.get_logger().warn(f"sched_priority: {problem}")
        self.get_logger().info(
            f"controller ready: Theorem {self.p['theorem']}, {self.p['clock_mode']} clock, "
            f"{self.ctrl.n_params} adaptive parameters, estimate error "
            f"{100 * self.p['estimate_error']:.0f} %"
        )

    # ---- configuration ---------------------------------------------------------------
    def _config(self, values: dict | None = None) -> ControllerConfig:
        v = {**self.p, **(values or {})}
        kw = {}
        for name in ControllerConfig.RANGES:
            x = v[name]
            kw[name] = tuple(float(e) for e in x) if isinstance(x, list) else x
        return ControllerConfig(**kw)

    def _on_change(self, changed: dict[str, Any]) -> str | None:
        if {"clock_mode", "joint_names"} & changed.keys():
            return "clock_mode and joint_names take effect only at start"
        gains = {k: v for k, v in changed.items() if k in ControllerConfig.RANGES}
        if not gains:
            return None
        try:
            cfg = self._config(gains)
            cfg.validate()
        except (ValueError, TypeError) as exc:
            return str(exc)
        if STRUCTURAL & gains.keys():
            self.ctrl = VisualForceController(cfg, self.ctrl.Y_dyn)
            self.get_logger().info(f"restarted the controller core for {sorted(gains)}")
        else:
            self.ctrl.set_gains(**{k: getattr(cfg, k) for k in gains})
        return None

    def _reset_buffers(self) -> None:
        self._states: dict[int, JointState] = {}
        self._wrench: dict[int, np.ndarray] = {}
        self._traj: dict[int, VisualForceTrajectory] = {}
        self._last_wrench = np.zeros(3)
        self._last_traj: VisualForceTrajectory | None = None
        self._expected: list[int] = []  # capture stamps announced by camera_info
        self._features: dict[int, ImageFeatures] = {}
        self._waiting_since: float | None = None
        self._next_k: int | None = None
        self._seen: set[str] = set()  # inputs received since start, restart or reset
        self._absent: set[str] = set()  # inputs that timed out and sent nothing since
        self.skipped_states = 0  # lockstep: states the sim stepped past without us
        self._first_state_wall: float | None = None  # first state since (re)start: wall time
        self._last_state_ns: int | None = None
        self._jump_to: int | None = None  # a state more than a second ahead, held in doubt
        self._last_reason = ""

    # ---- inputs ------------------------------------------------------------------------
    def _on_wrench(self, w: WrenchStamped) -> None:
        f = w.wrench.force
        lim = self.ctrl.cfg.wrench_range_N  # NaN fails it too
        if not (abs(f.x) <= lim and abs(f.y) <= lim and abs(f.z) <= lim):
            self._reject(
                "jr3/wrench.wrench.force",
                f"force ({f.x}, {f.y}, {f.z}) N non-finite or beyond {lim} N: ignored",
            )
            return
        self._last_wrench = value = np.array([f.x, f.y, f.z])
        self._seen.add("/jr3/wrench")
        self._absent.discard("/jr3/wrench")
        if self.lockstep:
            self._wrench[_ns(w.header.stamp)] = value
            self._try_step()

    def _reject(self, field: str, what: str) -> None:
        """Count a rejected input under ``field`` ("<topic>.<field>") and log why (throttled
        per key: :class:`visforce_runtime.rejects.Rejections`)."""
        self.rejected.reject(self.get_logger(), field, what)

    def _on_traj(self, msg: VisualForceTrajectory) -> None:
        """A desired sample. A malformed one (a non-finite value, an unknown phase) is kept as
        a refused sample, so that its step is not waited for and the core holds over it."""
        bad = ""
        for name in ("x_sd", "x_sd_dot", "x_sd_ddot", "lambda_d", "lambda_d_dot"):
            v = getattr(msg, name)
            if not all(map(math.isfinite, v if hasattr(v, "__len__") else (v,))):
                bad = name
                break
        if not bad and msg.phase > VisualForceTrajectory.PHASE_CONSTRAINED:
            bad = "phase"
        if bad:
            self._reject(f"trajectory/desired.{bad}", "malformed sample: the controller holds")
            msg = _Refused(msg.header, f"trajectory/desired.{bad}: malformed")
        self._last_traj = msg
        self._seen.add("/trajectory/desired")
        self._absent.discard("/trajectory/desired")
        if self.lockstep:
            self._traj[_ns(msg.header.stamp)] = msg
            self._try_step()

    def _on_info(self, msg: CameraInfo) -> None:
        if self.lockstep:
            k = _ns(msg.header.stamp)
            last = self._last_state_ns
            if last is not None and not last - NS < k <= last + NS:
                # a frame from the past would be waited for forever; one from the far future
                # would never be due: neither is a frame of this run
                self._reject("camera/camera_info.header.stamp", f"frame t={k / NS:.3f} s ignored")
                return
            bisect.insort(self._expected, k)

    def _on_features(self, msg: ImageFeatures) -> None:
        self._seen.add("/tracker/features")
        self._absent.discard("/tracker/features")
        if self.lockstep:
            self._features[_ns(msg.header.stamp)] = msg
            self._try_step()
        else:
            self._apply_features(msg)

    def _apply_features(self, msg: ImageFeatures) -> None:
        if msg.status == ImageFeatures.TRACKING and len(msg.u) >= 1 and len(msg.v) >= 1:
            u, v = float(msg.u[0]), float(msg.v[0])
            w, h = self.ctrl.cfg.image_size
            if not (math.isfinite(u) and math.isfinite(v) and -0.5 <= u <= w and -0.5 <= v <= h):
                self._reject("tracker/features.u", f"marker ({u}, {v}) px outside the image")
                self.ctrl.lose_vision()
                return
            ok = self.ctrl.vision(_ns(msg.header.stamp) / NS, np.array([u, v]))
            if not ok:
                self._reject(
                    "tracker/features.header.stamp", "frame older than the encoder history"
                )
        else:
            if msg.status not in (ImageFeatures.LOST, ImageFeatures.ERROR):
                self._reject("tracker/features.status", f"status {msg.status} taken as LOST")
            self.ctrl.lose_vision()

    def _on_state(self, js: JointState) -> None:
        if len(js.position) != 2 or not all(map(math.isfinite, js.position)):
            self._reject(
                "joint_states.position",
                f"need 2 finite positions, got {list(js.position)}; not answered (the sim's "
                "watchdog applies its safe torque)",
            )
            return
        if js.name and list(js.name) != self._joint_names:
            self._reject(
                "joint_states.name", f"joints {list(js.name)}, expected {self._joint_names}"
            )
            return
        if self.lockstep:
            k = _ns(js.header.stamp)
            last = self._last_state_ns
            if last is not None and k + NS <= last:
                # time went back a second or more: the sim restarted; so does the controller
                self.get_logger().info(
                    f"/joint_states: time went back to {k / NS:.3f} s; the controller restarts"
                )
                self.ctrl.reset()
                self._reset_buffers()
            elif (
                last is not None
                and k > last + NS
                and self._jump_to is not None
                and 0 < k - self._jump_to <= NS
            ):
                # a second state after a jump of more than a second: the clock did jump (or
                # one stray old stamp restarted us and the run goes on): restart from here
                self.get_logger().info(
                    f"/joint_states: time jumped to {k / NS:.3f} s; the controller restarts"
                )
                self.ctrl.reset()
                self._reset_buffers()
            elif last is not None and not last < k <= last + NS:
                # stale, repeated, or a jump of more than a second ahead: not this run's next
                self._jump_to = k if k > last else None
                self._reject(
                    "joint_states.header.stamp",
                    f"stamp {k / NS:.3f} s after {last / NS:.3f} s ignored",
                )
                return
            self._jump_to = None
            self._last_state_ns = k
            self._states[k] = js
            if self._first_state_wall is None:
                self._first_state_wall = time.monotonic()
            self._try_step()
        else:
            self._compute(js, self._last_wrench, self._last_traj)
            late = time.time() - _ns(js.header.stamp) / NS
            self.lateness.append(late)

    # ---- lockstep synchronisation ----------------------------------------------------
    def _try_step(self) -> None:
        if len(self._states) > 1:
            # the sim publishes state k + 1 only after the command for k, so more than one
            # state waiting means it stepped on without us (its watchdog timed out): only the
            # newest can still be answered
            newest = max(self._states)
            stale = [k for k in self._states if k < newest]
            for k in stale:
                del self._states[k]
            self.skipped_states += len(stale)
            self._waiting_since = None
            self.get_logger().warn(
                f"{len(stale)} state(s) before t={newest / NS:.3f} s skipped: the sim stepped "
                f"without the controller ({self.skipped_states} so far)",
                throttle_duration_sec=1.0,
            )
        while self._states:
            k = min(self._states)
            js = self._states[k]
            missing = []
            if k not in self._wrench:
                missing.append("/jr3/wrench")
            if k not in self._traj:
                missing.append("/trajectory/desired")
            horizon = k - int(self.p["vision_delay_s"] * NS)
            due = [s for s in self._expected if s <= horizon]
            if any(s not in self._features for s in due):
                missing.append("/tracker/features")
            if missing:
                now = time.monotonic()
                if self._waiting_since is None:
                    self._waiting_since = now
                patience = self._patience(missing)
                if now - self._waiting_since < patience:
                    return
                if patience > 0.0:
                    self.get_logger().warn(
                        f"step t={k / NS:.3f} s: no {', '.join(missing)} within "
                        f"{patience} s; going ahead without (not waited for again until it "
                        "sends)",
                        throttle_duration_sec=1.0,
                    )
                self._absent.update(missing)
            self._waiting_since = None
            wrench = self._wrench.pop(k, self._last_wrench)
            traj = self._traj.pop(k, self._last_traj)
            del self._states[k]
            for buf in (self._wrench, self._traj):  # drop anything older than this step
                for old in [s for s in buf if s < k]:
                    del buf[old]
            self._compute(js, wrench, traj)
            if self._first_state_wall is not None and self._first_state_wall > 0.0:
                self.get_logger().info(
                    f"first answer (t={k / NS:.3f} s) "
                    f"{1e3 * (time.monotonic() - self._first_state_wall):.1f} ms after the first "
                    "state since start, restart or reset"
                )
                self._first_state_wall = 0.0  # said once
            # frames due now are fused after this step (the encoder history then holds their
            # capture time) and act from the next step on, in capture order
            for s in due:
                msg = self._features.pop(s, None)
                if msg is not None:
                    self._apply_features(msg)
                else:
                    self.ctrl.lose_vision()
            self._expected = [s for s in self._expected if s > horizon]

    def _patience(self, missing: list[str]) -> float:
        """How long to wait for the missing inputs:

        * ``sync_timeout_s`` for an input that has been sending;
        * not at all for one that timed out and has sent nothing since (its node is gone or
          restarting: its next sample is taken as soon as it arrives), or that has no
          publisher;
        * ``first_sample_timeout_s`` for one not received yet since start, restart or reset
          (its sample of this step may have gone out before the subscription matched).
        """
        wait = 0.0
        for topic in missing:
            if topic in self._absent:
                continue
            if topic in self._seen:
                return float(self.p["sync_timeout_s"])
            if self._subs[topic].get_publisher_count() > 0:
                wait = float(self.p["first_sample_timeout_s"])
        return wait

    # ---- the control step ------------------------------------------------------------
    def _compute(self, js: JointState, force: np.ndarray, traj: VisualForceTrajectory | None):
        t0 = time.perf_counter()
        t = _ns(js.header.stamp) / NS
        des = None
        if isinstance(traj, _Refused):
            des = Desired.rejected(traj.reason)
        elif traj is not None and traj.phase != VisualForceTrajectory.PHASE_IDLE:
            if self.lockstep:  # the sample of this very step
                des = Desired.from_sample(traj)
            else:  # the latest sample, carried to this state's time
                s = extrapolate(sample_of(traj), t - _ns(traj.header.stamp) / NS)
                des = Desired.from_sample(s)
        out = self.ctrl.step(t, np.asarray(js.position, float), force, des)
        if out.hold_reason != self._last_reason:
            self._last_reason = out.hold_reason
            if out.hold_reason:
                self.get_logger().warn(f"holding: {out.hold_reason}", throttle_duration_sec=1.0)
        # new messages per publish (in a container with intra-process delivery the subscribers
        # get the very objects), built by visforce_runtime.fastmsg: the state message took
        # ~15 us through its constructor and setters; the core's arrays are new every step
        self.pub_cmd.publish(
            _command(header=_header(stamp=js.header.stamp), name=self._joint_names,
                     effort=out.tau.tolist())
        )  # fmt: skip
        stale = out.phase == 4
        if stale != self._hold:  # the designer stops the task clock while we hold
            self._hold = stale
            self.pub_hold.publish(Bool(data=self._hold))
        self.pub_state.publish(
            _state(
                header=_header(stamp=js.header.stamp),
                phase=out.phase,
                theorem=int(self.p["theorem"]),
                x_s=out.x_s,
                x_s_dot=out.x_s_dot,
                delta_x_s=out.delta_x_s,
                delta_x_s_dot=out.delta_x_s_dot,
                s_s_delta=out.s_s_delta,
                s_vs=out.s_vs,
                lambda_meas=float(out.lambda_meas),
                delta_lambda=float(out.delta_lambda),
                delta_f=float(out.delta_f),
                s_f_delta=float(out.s_f_delta),
                s_vf=float(out.s_vf),
                s_q_hat=out.s_q_hat,
                q_dot_r=out.q_dot_r,
                theta_hat=out.theta_hat.tolist(),
                tau=out.tau,
                tau_saturated=out.saturated.tolist(),
                vision_stale=stale,
                vision_age_s=float(min(out.vision_age_s, 1e9)),
                compute_time_s=time.perf_counter() - t0,
                hold_reason=out.hold_reason,
                rejected_inputs=self.rejected.total + self.ctrl.rejected_desired,
            )
        )

    def _on_reset(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        self.ctrl.reset()
        self._reset_buffers()
        resp.success, resp.message = True, "controller reset (theta_hat = 0, INIT)"
        return resp

    def destroy_node(self) -> None:
        if self.lateness:
            a = np.asarray(self.lateness) * 1e3
            print(
                f"[controller] answer lateness over {a.size} states: p50 "
                f"{np.percentile(a, 50):.3f} ms, p99 {np.percentile(a, 99):.3f} ms, "
                f"misses > 2 ms: {int((a > 2.0).sum())}",
                flush=True,
            )
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(ControllerNode, args)
