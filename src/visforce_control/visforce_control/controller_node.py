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
            The rules: :class:`visforce_control.lockstep_sync.StepSynchroniser`.
  realtime  answers every state as it arrives, with the latest wrench, the latest trajectory
            sample carried to the state's time by a second-order hold (so the designer may
            publish slower than 1 kHz), and the latest features (a frame is fused at its
            capture time from the encoder history, so its latency is compensated); it reports
            the lateness of each answer. In the sim's process (a container) the sim's loop
            calls it directly instead (:meth:`ControllerNode.rt_answer`, registered with
            :func:`visforce_runtime.rtloop.register_answerer`): the state and the wrench come
            as arguments, the torques go back as the result, and the command and state
            messages leave through the loop's non-blocking hand-off. Features, parameter sets
            and ``controller/reset`` then reach the core at the start of the loop's next step
            (its mailbox), never in the middle of one.
All gains are parameters with ranges, live-tunable (``visforce param set /controller K_d
"[25.0, 2.0]"``); structural ones (theorem, estimate error) restart the controller core.
"""

from __future__ import annotations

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
from visforce_control.lockstep_sync import BACK, IGNORED, OK, StepSynchroniser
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
from visforce_runtime.rtloop import (
    LatenessHistogram,
    Mailbox,
    PublishHandoff,
    register_answerer,
    unregister_answerer,
)

_header = builder(Header)
_command, _state = builder(JointEffortCommand), builder(VisualForceControllerState)

NS = 1_000_000_000
WRENCH, DESIRED, FEATURES = "/jr3/wrench", "/trajectory/desired", "/tracker/features"
STRUCTURAL = {"theorem", "estimate_error", "estimate_signs", "dt", "velocity_cutoff_hz"}


#: the node's own parameters, then every field of the core's config, one table
#: (:data:`visforce_control.constrained_control.CONTROLLER_SPEC`)
PARAMS = [
    P(
        "clock_mode",
        "lockstep",
        "lockstep: answer state k once all its inputs are in (deterministic); realtime: "
        "answer every state as it arrives, with the latest inputs",
        choices=("lockstep", "realtime"),
    ),
    P(
        "vision_delay_s",
        0.030,
        "lockstep: a frame is used this long after capture",
        0.0,
        1.0,
        unit="s",
    ),
    P("sync_timeout_s", 2.0, "lockstep: wall wait for a missing input", 0.01, 60.0, unit="s"),
    P(
        "first_sample_timeout_s",
        0.2,
        "lockstep: wall wait for an input not received yet since start, restart or reset "
        "(its first sample may have gone out before the subscription matched)",
        0.0,
        60.0,
        unit="s",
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
    P(
        "state_every",
        1,
        "publish controller/state every this many steps (1: every step; more cuts the 1 kHz "
        "topic for a graph of many processes, at the cost of the bag's detail)",
        1,
        1000,
    ),
    *ControllerConfig.params(),
]
CONFIG_KEYS = frozenset(p.name for p in ControllerConfig.SPEC)  # the core's, live-tunable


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
        self._steps = 0  # control steps since start (state_every)
        self.pub_hold.publish(Bool(data=False))
        self.create_service(Trigger, "controller/reset", self._on_reset)
        self._joint_names = list(self.p["joint_names"])
        self.sync = StepSynchroniser(  # lockstep: when a state is answered
            (WRENCH, DESIRED),
            FEATURES,
            has_publisher=lambda topic: self._subs[topic].get_publisher_count() > 0,
        )
        self._reset_buffers()
        self.lateness = LatenessHistogram()  # realtime, by message: state stamp to answer
        # realtime in the sim's process: the sim's loop calls rt_answer (rt_attach)
        self._loop: Mailbox | None = None
        self._handoff: PublishHandoff | None = None
        self._js_topic = self.resolve_topic_name("joint_states")
        if not self.lockstep:
            register_answerer(self._js_topic, self)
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
        """The core's config from the declared values (``values`` over them), validated: the
        one conversion of parameter values into a config (``make compare`` reads
        config/controller.yaml through it too)."""
        return ControllerConfig.from_params({**self.p, **(values or {})}, strict=False)

    def _on_change(self, changed: dict[str, Any]) -> str | None:
        if {"clock_mode", "joint_names"} & changed.keys():
            return "clock_mode and joint_names take effect only at start"
        gains = {k: v for k, v in changed.items() if k in CONFIG_KEYS}
        if not gains:
            return None
        try:
            cfg = self._config(gains)
        except (ValueError, TypeError) as exc:
            return str(exc)
        if STRUCTURAL & gains.keys():

            def apply() -> None:
                self.ctrl = VisualForceController(cfg, self.ctrl.Y_dyn)
                self.get_logger().info(f"restarted the controller core for {sorted(gains)}")

        else:

            def apply() -> None:
                self.ctrl.set_gains(**{k: getattr(cfg, k) for k in gains})

        self._in_loop(apply)
        return None

    def _in_loop(self, fn: Any) -> None:
        """Run ``fn`` on the core now, or, while a realtime loop answers through us, at the
        start of its next step."""
        if self._loop is not None:
            self._loop.post(fn)
        else:
            fn()

    # ---- the direct answer (visforce_runtime.rtloop.Answerer) --------------------------
    def rt_attach(self, mailbox: Mailbox | None, handoff: PublishHandoff | None) -> bool:
        """A realtime loop of this process answers its states through :meth:`rt_answer`
        (None, None: it stopped; back to messages). Declined in lockstep."""
        if self.lockstep:
            return False
        self._loop, self._handoff = mailbox, handoff
        return True

    def rt_answer(self, js: JointState, wrench: np.ndarray | None) -> list[float] | None:
        """Answer the state ``js`` with ``wrench`` (the sim's, of the same step), in the
        loop's thread; returns the torques, or None for an input that fails its entry check
        (the sim's watchdog then acts, as for a missing answer)."""
        if wrench is not None:
            lim = self.ctrl.cfg.wrench_range_N
            if abs(wrench[0]) <= lim and abs(wrench[1]) <= lim and abs(wrench[2]) <= lim:
                self._last_wrench = wrench
            else:
                self._reject("jr3/wrench.wrench.force", f"force {wrench} N: ignored")
        if not self._state_ok(js):
            return None
        return self._compute(js, self._last_wrench, self._last_traj)

    def _publish(self, pub: Any, msg: Any) -> None:
        if self._handoff is None:
            pub.publish(msg)
        elif not self._handoff.publish(pub, msg):
            self.get_logger().error(
                f"{pub.topic_name}: the publish hand-off is full; message dropped",
                throttle_duration_sec=1.0,
            )

    def _reset_buffers(self) -> None:
        self.sync.reset()
        self._reset_latest()

    def _reset_latest(self) -> None:
        """The latest inputs (a restart of the lockstep run forgets them too)."""
        self._last_wrench = np.zeros(3)
        self._last_traj: VisualForceTrajectory | _Refused | None = None
        self._last_reason = ""

    # the synchroniser's bookkeeping, under the names the fault tests read
    @property
    def skipped_states(self) -> int:
        """Lockstep: states the sim stepped past without us (since start, restart or reset)."""
        return self.sync.skipped

    @property
    def _expected(self) -> list[int]:
        return self.sync.announced

    @property
    def _features(self) -> dict[int, ImageFeatures]:
        return self.sync.results

    @property
    def _last_state_ns(self) -> int | None:
        return self.sync.last_state_ns

    # ---- inputs ------------------------------------------------------------------------
    def _on_wrench(self, w: WrenchStamped) -> None:
        if self._loop is not None:
            return  # the sim's loop hands us its wrench (rt_answer); this is the bag's copy
        f = w.wrench.force
        lim = self.ctrl.cfg.wrench_range_N  # NaN fails it too
        if not (abs(f.x) <= lim and abs(f.y) <= lim and abs(f.z) <= lim):
            self._reject(
                "jr3/wrench.wrench.force",
                f"force ({f.x}, {f.y}, {f.z}) N non-finite or beyond {lim} N: ignored",
            )
            return
        self._last_wrench = value = np.array([f.x, f.y, f.z])
        if self.lockstep:
            k = _ns(w.header.stamp)
            if not self.sync.sample(WRENCH, k, value):
                self._reject("jr3/wrench.header.stamp", f"t={k / NS:.3f} s is not of this run")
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
        if self.lockstep:
            k = _ns(msg.header.stamp)
            if not self.sync.sample(DESIRED, k, msg):
                field = "trajectory/desired.header.stamp"
                self._reject(field, f"t={k / NS:.3f} s is not of this run")
            self._try_step()

    def _on_info(self, msg: CameraInfo) -> None:
        if self.lockstep:
            k = _ns(msg.header.stamp)
            if not self.sync.announce(k):  # a second or more from the run: not of this run
                self._reject("camera/camera_info.header.stamp", f"frame t={k / NS:.3f} s ignored")

    def _on_features(self, msg: ImageFeatures) -> None:
        if self.lockstep:
            k = _ns(msg.header.stamp)
            if not self.sync.result(k, msg):
                self._reject(
                    "tracker/features.header.stamp", f"t={k / NS:.3f} s is not of this run"
                )
            self._try_step()
        else:
            self._in_loop(lambda: self._apply_features(msg))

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

    def _state_ok(self, js: JointState) -> bool:
        if len(js.position) != 2 or not all(map(math.isfinite, js.position)):
            self._reject(
                "joint_states.position",
                f"need 2 finite positions, got {list(js.position)}; not answered (the sim's "
                "watchdog applies its safe torque)",
            )
            return False
        if js.name and list(js.name) != self._joint_names:
            self._reject(
                "joint_states.name", f"joints {list(js.name)}, expected {self._joint_names}"
            )
            return False
        return True

    def _on_state(self, js: JointState) -> None:
        if self._loop is not None:
            return  # answered in the sim's loop (rt_answer); this is the bag's copy
        if not self._state_ok(js):
            return
        if self.lockstep:
            k = _ns(js.header.stamp)
            verdict = self.sync.state(k, js, time.monotonic())
            if verdict == IGNORED:  # stale, repeated, or a jump of more than a second ahead
                self._reject(
                    "joint_states.header.stamp",
                    f"stamp {k / NS:.3f} s after {self.sync.last_state_ns / NS:.3f} s ignored",
                )
                return
            if verdict != OK:  # the sim restarted (or the clock jumped); so does the controller
                what = "went back" if verdict == BACK else "jumped"
                self.get_logger().info(
                    f"/joint_states: time {what} to {k / NS:.3f} s; the controller restarts"
                )
                self.ctrl.reset()
                self._reset_latest()
            self._try_step()
        else:
            self._compute(js, self._last_wrench, self._last_traj)
            self.lateness.add(time.time_ns() - _ns(js.header.stamp))

    # ---- lockstep synchronisation ----------------------------------------------------
    def _try_step(self) -> None:
        p, sync = self.p, self.sync
        sync.configure(
            int(p["vision_delay_s"] * NS),
            float(p["sync_timeout_s"]),
            float(p["first_sample_timeout_s"]),
        )
        skipped = sync.skip_stale()
        if skipped:
            self.get_logger().warn(
                f"{skipped} state(s) before t={sync.last_state_ns / NS:.3f} s skipped: the sim "
                f"stepped without the controller ({sync.skipped} so far)",
                throttle_duration_sec=1.0,
            )
        while (step := sync.next_step(time.monotonic())) is not None:
            k = step.stamp_ns
            if step.waited_s > 0.0:
                self.get_logger().warn(
                    f"step t={k / NS:.3f} s: no {', '.join(step.missing)} within "
                    f"{step.waited_s} s; going ahead without (not waited for again until it "
                    "sends)",
                    throttle_duration_sec=1.0,
                )
            wrench, traj = step.inputs[WRENCH], step.inputs[DESIRED]
            self._compute(
                step.state,
                self._last_wrench if wrench is None else wrench,
                self._last_traj if traj is None else traj,
            )
            if step.first_state_wall is not None:
                self.get_logger().info(
                    f"first answer (t={k / NS:.3f} s) "
                    f"{1e3 * (time.monotonic() - step.first_state_wall):.1f} ms after the first "
                    "state since start, restart or reset"
                )
            # frames due now are fused after this step (the encoder history then holds their
            # capture time) and act from the next step on, in capture order
            for _, msg in step.frames:
                if msg is not None:
                    self._apply_features(msg)
                else:
                    self.ctrl.lose_vision()

    # ---- the control step ------------------------------------------------------------
    def _compute(
        self, js: JointState, force: np.ndarray, traj: VisualForceTrajectory | _Refused | None
    ) -> list[float]:
        """One control step answering ``js``: publishes the command and the state; returns
        the torques."""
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
        # get the very objects), built by visforce_runtime.fastmsg, far cheaper than the
        # message's constructor and setters; the core's arrays are new every step
        tau = out.tau.tolist()
        self._publish(
            self.pub_cmd,
            _command(header=_header(stamp=js.header.stamp), name=self._joint_names, effort=tau),
        )
        stale = out.phase == 4
        if stale != self._hold:  # the designer stops the task clock while we hold
            self._hold = stale
            self._publish(self.pub_hold, Bool(data=self._hold))
        self._steps += 1
        if self._steps % self.p["state_every"]:
            return tau
        stamp, compute_s = js.header.stamp, time.perf_counter() - t0
        rejected = self.rejected.total + self.ctrl.rejected_desired
        if self._handoff is None:
            self.pub_state.publish(self._state_msg(out, stamp, compute_s, rejected))
        else:  # built by the executor thread, off the loop (out's arrays are this step's own)
            self._handoff.publish_built(
                self.pub_state, lambda: self._state_msg(out, stamp, compute_s, rejected)
            )
        return tau

    def _state_msg(
        self, out: Any, stamp: Any, compute_s: float, rejected: int
    ) -> VisualForceControllerState:
        """The controller/state message of one step (every internal signal of ``out``)."""
        stale = out.phase == 4
        return _state(
            header=_header(stamp=stamp),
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
            compute_time_s=compute_s,
            hold_reason=out.hold_reason,
            rejected_inputs=rejected,
        )

    def _on_reset(self, _req: Trigger.Request, resp: Trigger.Response) -> Trigger.Response:
        def reset() -> None:
            self.ctrl.reset()
            self._reset_buffers()

        try:
            if self._loop is not None:  # at the loop's next step start
                self._loop.call(reset, timeout_s=2.0)
            else:
                reset()
        except TimeoutError as exc:
            resp.success, resp.message = False, f"controller/reset: {exc}"
            return resp
        resp.success, resp.message = True, "controller reset (theta_hat = 0, INIT)"
        return resp

    def destroy_node(self) -> None:
        unregister_answerer(self._js_topic, self)
        if self.lateness.count:
            lat = self.lateness.summary()
            print(
                f"[controller] answer lateness over {lat['steps']} states: p50 "
                f"{lat['p50_ms']:.3f} ms, p99 {lat['p99_ms']:.3f} ms, "
                f"misses > 2 ms: {self.lateness.count_over(2_000_000)}",
                flush=True,
            )
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(ControllerNode, args)
