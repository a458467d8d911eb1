"""Camera twist to joint velocities for an eye-in-hand arm: the core behind the arm node.

The servo laws (Gans et al., SIPVS, and the baselines) command the camera's twist zeta =
(v, omega) in the camera frame; eq. (3) of that paper maps it to the joints through the
camera Jacobian J(q) (zeta = J q_dot). Here J is Pinocchio's frame Jacobian of the camera's
optical frame in its own axes (``LOCAL``), from the robot's description (the MJCF the
simulator runs, loaded by the node: this module never imports the simulator), so the
hand-eye transform is part of the kinematic chain.

``JointMapper.solve(q, zeta)`` returns q_dot:

* damped least squares, q_dot = J^T (J J^T + lambda^2 I)^-1 zeta, with lambda^2 rising from 0
  as the manipulability sqrt(det J J^T) falls below ``manipulability_threshold`` (Nakamura
  and Hanafusa's rule), so the solution stays bounded through singularities; with joints
  frozen (fewer than 6 columns) the same solution in its left form,
  (J^T J + lambda^2 I)^-1 J^T zeta, with the manipulability sqrt(det J^T J);
* joint-limit handling: a joint within ``limit_margin_rad`` of a range end that the solution
  would drive further is frozen (its column removed) and the rest re-solved; the frozen joints
  are reported (``limited``), so the caller can count limit hits;
* joint velocity limits: the whole q_dot is scaled down, keeping its direction, when any joint
  would exceed its limit.

``JointMapper.twist(q, q_dot)`` is the camera twist the joints produce (the measured twist);
after a solve, ``JointMapper.J @ q_dot`` gives it at the solve's q without a second Jacobian.
"""

from __future__ import annotations

import math

import numpy as np

from visforce_runtime.spec import P, specified

#: Damping and joint-limit handling of the camera-twist to joint-velocity map
MAPPER_SPEC = (
    P(
        "manipulability_threshold",
        0.02,
        "damped least squares below this manipulability sqrt(det J J^T)",
        0.0,
        10.0,
    ),
    P("max_damping", 0.05, "DLS damping lambda at zero manipulability", 0.0, 10.0),
    P(
        "limit_margin_rad",
        0.02,
        "freeze: a joint this close to a range end is not driven further",
        0.0,
        1.0,
        unit="rad",
    ),
)


@specified(MAPPER_SPEC)
class MapperConfig:
    """Damping and joint-limit handling: the fields, defaults and ranges are
    :data:`MAPPER_SPEC`."""

    def validate(self) -> None:
        """Raise ValueError naming the first malformed or out-of-range field."""
        for p in self.SPEC:  # the table's types
            p.coerce(getattr(self, p.name))
        self.check_ranges()


class JointMapper:
    """Maps camera twists to joint velocities (see the module doc).

    Args:
        model: a Pinocchio model of the arm.
        frame: the name of the camera's optical frame in it.
        velocity_limit: (n,) [rad/s] per joint.
        config: damping and limit handling.
    """

    def __init__(self, model, frame: str, velocity_limit, config: MapperConfig | None = None):
        import pinocchio as pin

        self._pin = pin
        self.model = model
        self.data = model.createData()
        if not model.existFrame(frame):
            names = [f.name for f in model.frames]
            raise ValueError(f"frame {frame!r} is not in the model (frames: {names})")
        self.frame = model.getFrameId(frame)
        self.n = model.nv
        self.v_max = np.asarray(velocity_limit, float).reshape(self.n)
        if not np.all(np.isfinite(self.v_max) & (self.v_max > 0)):
            raise ValueError(f"velocity_limit must be {self.n} finite numbers > 0")
        self.lower = np.asarray(model.lowerPositionLimit, float).copy()
        self.upper = np.asarray(model.upperPositionLimit, float).copy()
        self.cfg = config or MapperConfig()
        self.cfg.validate()
        self.limited = np.zeros(self.n, bool)  # joints frozen at a limit by the last solve
        self.J = np.zeros((6, self.n))  # the camera Jacobian of the last solve

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """(6, n) camera Jacobian in the camera frame: (v, omega) = J q_dot."""
        pin = self._pin
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        return pin.getFrameJacobian(self.model, self.data, self.frame, pin.LOCAL).copy()

    def twist(self, q: np.ndarray, q_dot: np.ndarray) -> np.ndarray:
        """The camera twist (v, omega) in the camera frame the joint velocities produce."""
        return self.jacobian(np.asarray(q, float)) @ np.asarray(q_dot, float)

    def solve(self, q: np.ndarray, zeta: np.ndarray) -> np.ndarray:
        """Joint velocities for the camera twist ``zeta`` at ``q`` (see the module doc)."""
        q = np.asarray(q, float).reshape(self.n)
        zeta = np.asarray(zeta, float).reshape(6)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(zeta))):
            raise ValueError("solve: q and zeta must be finite")
        J = self.J = self.jacobian(q)
        c = self.cfg
        frozen = np.zeros(self.n, bool)
        q_dot = np.zeros(self.n)
        for _ in range(self.n):
            Jf = J[:, ~frozen]
            k = Jf.shape[1]
            # k >= 6 columns: J^T (J J^T + lambda^2 I)^-1 zeta; fewer (joints frozen): the
            # same damped least squares in its left form, (J^T J + lambda^2 I)^-1 J^T zeta,
            # whose Gram matrix is k x k and regular when the k columns are independent
            gram = Jf @ Jf.T if k >= 6 else Jf.T @ Jf
            w = math.sqrt(max(np.linalg.det(gram), 0.0))
            lam2 = 0.0
            if w < c.manipulability_threshold:
                lam2 = c.max_damping**2 * (1.0 - (w / c.manipulability_threshold) ** 2)
            damped = gram + lam2 * np.eye(gram.shape[0])
            if k >= 6:
                sol = Jf.T @ np.linalg.solve(damped, zeta)
            else:
                sol = np.linalg.solve(damped, Jf.T @ zeta)
            q_dot = np.zeros(self.n)
            q_dot[~frozen] = sol
            push = ((q >= self.upper - c.limit_margin_rad) & (q_dot > 0)) | (
                (q <= self.lower + c.limit_margin_rad) & (q_dot < 0)
            )
            if not np.any(push & ~frozen):
                break
            frozen |= push
            if frozen.all():
                q_dot = np.zeros(self.n)
                break
        self.limited = frozen
        if not np.all(np.isfinite(q_dot)):
            raise ValueError(f"solve: non-finite solution {q_dot.tolist()}")
        scale = float(np.max(np.abs(q_dot) / self.v_max))
        if scale > 1.0:
            q_dot /= scale
        return q_dot


class StampGuard:
    """Orders the stamps of one input stream of a run (no ROS, no clock of its own).

    ``check(k)`` says what a sample stamped ``k`` [ns] is to the run:

    * ``"ok"``: the first sample, a repeat of the last stamp, or a step forward by less than
      ``jump_ns`` (the run goes on; ``last`` becomes ``k``);
    * ``"stale"``: older than the last one by less than ``jump_ns`` (out of order, old), and
    * ``"jump"``: farther than ``jump_ns`` from the last one, either way: either garbage or the
      first sample of a new run (a restarted source, which starts again from 0 however short
      the old run was). Either is kept as a candidate, not taken;
    * ``"restart"``: it continues the candidate of the jump just before (a step forward from it
      by less than ``jump_ns``; a repeat does not, a burst of one bad message is no run): the
      source restarted; ``start`` is the stamp of the new run's first sample, ``last`` becomes
      ``k``.

    A run is so never left for one bad stamp, however far it points, and a source that really
    restarted is followed from its second sample on.
    """

    def __init__(self, jump_ns: int) -> None:
        self.jump_ns = int(jump_ns)
        self.last: int | None = None  # the run's last stamp
        self.start: int | None = None  # the run's first stamp
        self._candidate: int | None = None  # the stamp of the last jump

    def reset(self) -> None:
        self.last = self.start = self._candidate = None

    def check(self, k: int) -> str:
        k = int(k)
        if self.last is None:
            self.last = self.start = k
            return "ok"
        d = k - self.last
        if 0 <= d < self.jump_ns:
            self.last, self._candidate = k, None
            return "ok"
        c = self._candidate
        if c is not None and 0 < k - c < self.jump_ns:
            self.start, self.last, self._candidate = c, k, None
            return "restart"
        self._candidate = k
        return "stale" if -self.jump_ns < d < 0 else "jump"
