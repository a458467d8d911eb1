"""The four visual-servo laws behind one interface, each extended to second order by the
backstepping of eq. (28).

Every law is a small object built once (goal features, calibration, gains) and then called
once per control period::

    law = SIPVS(p_star_px, A_hat, Gains(k=..., k_xi=..., k_v=...), theta0=..., d_star0=...)
    accel = law.compute(pixels, twist, dt)        # camera acceleration (v_dot, omega_dot)

``pixels`` are the k measured points (k x 2, pixels, same order as the goal points); ``twist``
is the measured camera twist (v, omega) in the camera frame (assumed measurable, section 2.1);
the result is the commanded camera acceleration u_ddot of eq. (28) with J = I (a free-flying,
feedback-linearised camera, eq. 3). For a robot, map it with J^+ and add -J_dot q_dot.

Second-order extension (eq. 28), the same for all laws: with zeta_d the law's desired twist,
zeta_tilde = zeta - zeta_d (eq. 23) and c the law's cross term (L^T e),

    accel = zeta_d_dot - (k_xi + k_v) zeta_tilde - 2 k_v zeta_d - c.

zeta_d_dot is either the backward difference of zeta_d (``rates=None``: what a node does, as
section 4.1 suggests), or, when the caller knows the time derivatives of the measured signals
(``rates=Signals``, e.g. a noise-free simulation), the exact chain-rule derivative evaluated by
a central difference of zeta_d along (signals, estimates) -> (signals + h rates, estimates +
h estimate rates), accurate to O(h^2).

Laws (desired twists):
* IBVS: zeta_d = -k L_i^+ e_i with true depths, or adaptive depths 1/z_j = alpha_j theta_hat_j
  updated by eq. (30) with the pose terms removed.
* PBVS: zeta_d = -k L_p^-1 e_p = (-k R^T x, -k u phi), x = d* x_d from the homography.
* 2.5D VS (Malis, Chaumette & Boudet 1999): e = (x - x*, y - y*, log(Z/Z*), u phi) of one
  reference point, zeta_d = -k L_25^-1 e.
* SIPVS: zeta_d = -k L_hat_i^T e_i - k L_p^T Delta_hat e_pd (eq. 24), theta_hat by eq. (30),
  d_hat* by eq. (31), both kept above positive floors by projection; requires k_v < 1/k (33).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .geometry import l_omega, rotvec_from_matrix
from .homography import HomographyEstimate, estimate_homography, point_alpha
from .interaction import estimated_interaction_matrix, point_interaction_matrix

__all__ = [
    "Gains",
    "Signals",
    "ServoLaw",
    "IBVS",
    "PBVS",
    "VS25D",
    "SIPVS",
    "check_gain_condition",
]


def _finite_positive(name: str, value: float, allow_zero: bool = False) -> float:
    v = float(value)
    if not math.isfinite(v) or v < 0.0 or (v == 0.0 and not allow_zero):
        kind = "non-negative" if allow_zero else "positive"
        raise ValueError(f"gain {name} must be a finite {kind} number, got {value!r}")
    return v


@dataclass(frozen=True)
class Gains:
    """Gains shared by the four laws.

    k: the law's gain (lambda of the baselines, k of eq. 24). k_xi, k_v: backstepping gains
    of eq. (28). gamma_theta: Gamma = gamma_theta I of eq. (30). gamma_d: gamma of eq. (31).
    theta_min, d_min: positive floors of the projection that keeps theta_hat_j and d_hat* > 0.
    """

    k: float = 1.0
    k_xi: float = 5.0
    k_v: float = 0.0
    gamma_theta: float = 1.0
    gamma_d: float = 1.0
    theta_min: float = 1e-2
    d_min: float = 1e-2

    def __post_init__(self) -> None:
        _finite_positive("k", self.k)
        _finite_positive("k_xi", self.k_xi)
        _finite_positive("k_v", self.k_v, allow_zero=True)
        _finite_positive("gamma_theta", self.gamma_theta, allow_zero=True)
        _finite_positive("gamma_d", self.gamma_d, allow_zero=True)
        _finite_positive("theta_min", self.theta_min)
        _finite_positive("d_min", self.d_min)


def check_gain_condition(gains: Gains) -> None:
    """Raise ValueError unless k_v < 1/k, the gain condition of eq. (33)."""
    if not gains.k_v * gains.k < 1.0:
        raise ValueError(
            f"gain condition (33) k_v < 1/k violated: k_v = {gains.k_v}, 1/k = {1.0 / gains.k}"
        )


@dataclass
class Signals:
    """The measured signals a desired twist depends on (and, as ``rates``, their derivatives).

    points: (k, 2) normalised image coordinates; alpha: (k,) z_j*/z_j; depths: (k,) true
    depths or None; x_d: scaled translation x/d*; R: current-in-goal rotation (its rate is
    R [omega]x); r: its rotation vector u phi.
    """

    points: np.ndarray
    alpha: np.ndarray | None = None
    depths: np.ndarray | None = None
    x_d: np.ndarray | None = None
    R: np.ndarray | None = None
    r: np.ndarray | None = None

    def shifted(self, rates: Signals, h: float) -> Signals:
        """First-order move along rates: self + h * rates (fields absent in either stay)."""

        def mv(a: np.ndarray | None, b: np.ndarray | None) -> np.ndarray | None:
            return a if a is None or b is None else a + h * b

        return Signals(
            mv(self.points, rates.points),
            mv(self.alpha, rates.alpha),
            mv(self.depths, rates.depths),
            mv(self.x_d, rates.x_d),
            mv(self.R, rates.R),
            mv(self.r, rates.r),
        )


@dataclass
class _Step:
    zeta_d: np.ndarray
    cross: np.ndarray
    extra: dict = field(default_factory=dict)


class ServoLaw:
    """Common machinery: feature normalisation, homography tracking, eq. (28) backstepping.

    Subclasses implement ``_desired(signals, estimates) -> _Step`` (pure) and optionally
    ``_estimate_rates``/``_estimates`` for adaptive parameters.
    """

    name = "servo"
    needs_homography = True

    def __init__(
        self,
        p_star: np.ndarray,
        A: np.ndarray,
        gains: Gains,
        n_star_hint: np.ndarray | None = None,
        derivative_step: float = 1e-5,
    ) -> None:
        p_star = np.asarray(p_star, dtype=float)
        if p_star.ndim != 2 or p_star.shape[1] != 2 or p_star.shape[0] < 4:
            raise ValueError(f"p_star must be (k>=4, 2) goal pixel points, got {p_star.shape}")
        A = np.asarray(A, dtype=float)
        if A.shape != (3, 3) or abs(np.linalg.det(A)) < 1e-12:
            raise ValueError(f"A must be an invertible 3x3 calibration matrix, got {A!r}")
        if not isinstance(gains, Gains):
            raise TypeError(f"gains must be a Gains, got {type(gains).__name__}")
        self.p_star = p_star
        self.A = A
        self._Ainv = np.linalg.inv(A)
        self.k_points = p_star.shape[0]
        self.points_star = self._normalise(p_star)
        self.gains = gains
        self.n_star_hint = None if n_star_hint is None else np.asarray(n_star_hint, float)
        self._h = float(derivative_step)
        self.homography: HomographyEstimate | None = None
        self.reset()

    # ---------------------------------------------------------------- state
    def reset(self) -> None:
        """Forget the previous step (derivative memory, homography); keep the estimates."""
        self._prev_zeta_d: np.ndarray | None = None
        self.homography = None
        self.zeta_d = np.zeros(6)
        self.zeta_d_dot = np.zeros(6)
        self.cross = np.zeros(6)
        self.last: _Step | None = None

    def _normalise(self, px: np.ndarray) -> np.ndarray:
        Ai = self._Ainv
        return np.column_stack(
            [Ai[0, 0] * px[:, 0] + Ai[0, 1] * px[:, 1] + Ai[0, 2], Ai[1, 1] * px[:, 1] + Ai[1, 2]]
        )

    def signals(
        self,
        pixels: np.ndarray,
        depths: np.ndarray | None = None,
        homography_from: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> Signals:
        """Normalise the measured pixels and, if the law needs it, decompose the homography:
        from the law's own points, or from ``homography_from`` = (goal pixels, pixels) of a
        larger set of points of the same plane (then alpha_j = z_j*/z_j of the law's points
        follow from that homography, eq. 9)."""
        px = np.asarray(pixels, dtype=float)
        if px.shape != self.p_star.shape:
            raise ValueError(f"pixels must have shape {self.p_star.shape}, got {px.shape}")
        if not np.all(np.isfinite(px)):
            raise ValueError("pixels contain non-finite values")
        sig = Signals(points=self._normalise(px))
        if depths is not None:
            sig.depths = np.asarray(depths, dtype=float).reshape(self.k_points)
        if self.needs_homography:
            src, dst = (self.p_star, px) if homography_from is None else homography_from
            h = estimate_homography(
                src, dst, self.A, n_star=self.n_star_hint, previous=self.homography
            )
            self.homography = h
            alpha = h.alpha if homography_from is None else point_alpha(h, self.p_star, self.A)
            sig.alpha, sig.x_d, sig.R = alpha, h.x_d, h.R
            sig.r = rotvec_from_matrix(h.R)
        return sig

    # ---------------------------------------------------------- estimates
    def _estimates(self) -> tuple[np.ndarray, ...]:
        return ()

    def _set_estimates(self, est: tuple[np.ndarray, ...]) -> None:  # pragma: no cover
        pass

    def _estimate_rates(self, step: _Step, sig: Signals, zeta: np.ndarray) -> tuple:
        return ()

    def _desired(self, sig: Signals, est: tuple) -> _Step:  # pragma: no cover - abstract
        raise NotImplementedError

    # -------------------------------------------------------------- compute
    def compute(
        self,
        pixels: np.ndarray,
        twist: np.ndarray,
        dt: float,
        *,
        depths: np.ndarray | None = None,
        rates: Signals | None = None,
        homography_from: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> np.ndarray:
        """One control step: the camera acceleration of eq. (28) (J = I), then adapt.

        Args:
            pixels: (k, 2) measured pixel points, in the goal points' order.
            twist: measured camera twist (v, omega), camera frame.
            dt: control period in seconds (> 0), used for the adaptive update and the
                backward difference of zeta_d.
            depths: true point depths, for the perfect-depth baselines.
            rates: time derivatives of the signals (see ``Signals``); if given, zeta_d_dot is
                the exact chain-rule derivative instead of a backward difference.
            homography_from: (goal pixels, pixels) of more points of the target plane to fit
                the homography to (see :meth:`signals`).
        """
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        zeta = np.asarray(twist, dtype=float).reshape(6)
        sig = self.signals(pixels, depths, homography_from)
        est = self._estimates()
        step = self._desired(sig, est)
        est_rates = self._estimate_rates(step, sig, zeta)
        if rates is not None:
            h = self._h
            est_p = tuple(e + h * r for e, r in zip(est, est_rates, strict=True))
            est_m = tuple(e - h * r for e, r in zip(est, est_rates, strict=True))
            zp = self._desired(sig.shifted(rates, h), est_p).zeta_d
            zm = self._desired(sig.shifted(rates, -h), est_m).zeta_d
            zeta_d_dot = (zp - zm) / (2.0 * h)
        elif self._prev_zeta_d is None:
            zeta_d_dot = np.zeros(6)
        else:
            zeta_d_dot = (step.zeta_d - self._prev_zeta_d) / dt
        g = self.gains
        zeta_tilde = zeta - step.zeta_d  # eq. (23)
        accel = (
            zeta_d_dot - (g.k_xi + g.k_v) * zeta_tilde - 2.0 * g.k_v * step.zeta_d - step.cross
        )  # eq. (28), J = I
        if est:
            self._set_estimates(tuple(e + dt * r for e, r in zip(est, est_rates, strict=True)))
        self._prev_zeta_d = step.zeta_d
        self.zeta_d, self.zeta_d_dot, self.cross, self.last = (
            step.zeta_d,
            zeta_d_dot,
            step.cross,
            step,
        )
        return accel


def _image_error(sig: Signals, points_star: np.ndarray) -> np.ndarray:
    return (sig.points - points_star).reshape(-1)


class IBVS(ServoLaw):
    """Image-based VS: zeta_d = -k L^+ e_i (eq. 15/16), second order by eq. (28).

    depth="true": L_i from the true depths passed to ``compute`` (the paper's comparison).
    depth="adaptive": 1/z_j = alpha_j theta_hat_j with alpha_j from the homography and
    theta_hat_dot = Gamma e_iM L_iM zeta (eq. 30 without the pose terms), projected >= floor.
    """

    name = "IBVS"

    def __init__(self, p_star, A, gains, depth: str = "true", theta0=None, **kw) -> None:
        if depth not in ("true", "adaptive"):
            raise ValueError(f"depth must be 'true' or 'adaptive', got {depth!r}")
        self.depth = depth
        self.needs_homography = depth == "adaptive"
        k = np.asarray(p_star).shape[0]
        self.theta_hat = np.full(k, 1.0) if theta0 is None else np.array(theta0, float).reshape(k)
        super().__init__(p_star, A, gains, **kw)
        self._L = np.empty((2 * self.k_points, 6))

    def _estimates(self):
        return (self.theta_hat,) if self.depth == "adaptive" else ()

    def _set_estimates(self, est):
        self.theta_hat = np.maximum(est[0], self.gains.theta_min)

    def _desired(self, sig, est):
        x, y = sig.points[:, 0], sig.points[:, 1]
        e_i = _image_error(sig, self.points_star)
        if self.depth == "true":
            if sig.depths is None:
                raise ValueError("IBVS(depth='true') needs depths= in compute()")
            L = point_interaction_matrix(x, y, sig.depths)
        else:
            L = estimated_interaction_matrix(x, y, sig.alpha, est[0])
        LtL = L.T @ L
        Lte = L.T @ e_i
        zeta_d = -self.gains.k * np.linalg.solve(LtL, Lte)  # -k L^+ e_i
        return _Step(zeta_d, Lte, {"e_i": e_i, "L": L})

    def _estimate_rates(self, step, sig, zeta):
        if self.depth != "adaptive":
            return ()
        return (_theta_rate(self, step.extra["e_i"], sig, zeta),)


def _theta_rate(law: ServoLaw, e_i: np.ndarray, sig: Signals, zeta: np.ndarray) -> np.ndarray:
    """theta_hat_dot = Gamma e_iM L_iM zeta (eq. 30), with the projection theta_hat >= floor."""
    x, y, a = sig.points[:, 0], sig.points[:, 1], sig.alpha
    v = zeta[:3]
    rate = (
        law.gains.gamma_theta
        * a
        * (e_i[0::2] * (-v[0] + x * v[2]) + e_i[1::2] * (-v[1] + y * v[2]))
    )
    at_floor = (law.theta_hat <= law.gains.theta_min) & (rate < 0.0)
    return np.where(at_floor, 0.0, rate)


class PBVS(ServoLaw):
    """Position-based VS on the homography: zeta_d = -k L_p^-1 e_p with e_p = (d* x_d, u phi).

    L_p^-1 e_p = (R^T x, u phi) because L_omega u phi = u phi. d* is known (perfect depth),
    given at construction.
    """

    name = "PBVS"

    def __init__(self, p_star, A, gains, d_star: float, **kw) -> None:
        self.d_star = _finite_positive("d_star", d_star)
        super().__init__(p_star, A, gains, **kw)

    def _desired(self, sig, est):
        x = self.d_star * sig.x_d
        k = self.gains.k
        zeta_d = np.concatenate([-k * (sig.R.T @ x), -k * sig.r])
        cross = np.concatenate([sig.R.T @ x, l_omega(sig.r).T @ sig.r])  # L_p^T e_p
        return _Step(zeta_d, cross)


class VS25D(ServoLaw):
    """2.5D visual servoing (Malis, Chaumette & Boudet 1999) with perfect depth.

    Features of reference point j: e = (x_j - x_j*, y_j - y_j*, log(Z_j/Z_j*), u phi), with
    d e/dt = L_25 zeta, L_25 = [[L_v, L_vw], [0, L_omega]]; zeta_d = -k L_25^-1 e, so
    omega_d = -k u phi and v_d = -L_v^-1 (k e_v + L_vw omega_d). Z_j* is known; Z_j/Z_j* =
    1/alpha_j from the homography.
    """

    name = "2.5D"

    def __init__(self, p_star, A, gains, z_ref_star: float, ref: int = 0, **kw) -> None:
        self.z_ref_star = _finite_positive("z_ref_star", z_ref_star)
        k = np.asarray(p_star).shape[0]
        if not 0 <= int(ref) < k:
            raise ValueError(f"ref must index one of the {k} points, got {ref}")
        self.ref = int(ref)
        super().__init__(p_star, A, gains, **kw)

    def _desired(self, sig, est):
        j = self.ref
        x, y = sig.points[j]
        xs, ys = self.points_star[j]
        Z = self.z_ref_star / sig.alpha[j]
        e_v = np.array([x - xs, y - ys, -math.log(sig.alpha[j])])
        Lv = np.array([[-1.0, 0.0, x], [0.0, -1.0, y], [0.0, 0.0, -1.0]]) / Z
        Lvw = np.array([[x * y, -(1.0 + x * x), y], [1.0 + y * y, -x * y, -x], [-y, x, 0.0]])
        k = self.gains.k
        w = -k * sig.r
        v = -np.linalg.solve(Lv, k * e_v + Lvw @ w)
        Lw = l_omega(sig.r)
        cross = np.concatenate([Lv.T @ e_v, Lvw.T @ e_v + Lw.T @ sig.r])  # L_25^T e
        return _Step(np.concatenate([v, w]), cross, {"e": np.concatenate([e_v, sig.r])})


class SIPVS(ServoLaw):
    """Simultaneous image/pose VS with adaptive depth (Gans et al., section 4).

    zeta_d = -k L_hat_i^T e_i - k L_p^T Delta_hat e_pd                       eq. (24)
    accel  = zeta_d_dot - (k_xi + k_v) zeta_tilde + (2 k_v k - 1) s           eqs. (28), (32)
             with s = L_hat_i^T e_i + L_p^T Delta_hat e_pd
    theta_hat_dot = Gamma e_iM L_iM zeta                                      eq. (30)
    d_hat*_dot    = gamma x_d^T R v                                           eq. (31)

    (30) and (31) are the paper's laws with zeta_tilde - k L_hat^T e_i - k L_p^T Delta e_pd
    = zeta, the measured twist, and R_vc -> R (see ``pose.py``). Both are projected onto
    theta_hat_j >= theta_min > 0 and d_hat* >= d_min > 0, which can only lower V (34) when
    the true values lie above the floors. The gain condition (33), k_v < 1/k, is checked.
    """

    name = "SIPVS"

    def __init__(self, p_star, A, gains, theta0=None, d_star0: float = 1.0, **kw) -> None:
        check_gain_condition(gains)
        k = np.asarray(p_star).shape[0]
        self.theta_hat = np.full(k, 1.0) if theta0 is None else np.array(theta0, float).reshape(k)
        if not np.all(self.theta_hat > 0):
            raise ValueError(f"theta0 must be positive (1/z_j*), got {self.theta_hat}")
        self.d_star_hat = _finite_positive("d_star0", d_star0)
        super().__init__(p_star, A, gains, **kw)
        self._L = np.empty((2 * self.k_points, 6))
        self._Lp = np.zeros((6, 6))

    def _estimates(self):
        return (self.theta_hat, np.array([self.d_star_hat]))

    def _set_estimates(self, est):
        self.theta_hat = np.maximum(est[0], self.gains.theta_min)
        self.d_star_hat = max(float(est[1][0]), self.gains.d_min)

    def _desired(self, sig, est):
        theta_hat, d_hat = est[0], float(est[1][0])
        x, y = sig.points[:, 0], sig.points[:, 1]
        e_i = _image_error(sig, self.points_star)
        L = estimated_interaction_matrix(x, y, sig.alpha, theta_hat)  # eq. (18)
        pose_term = np.empty(6)
        pose_term[:3] = sig.R.T @ (d_hat * sig.x_d)  # L_p^T Delta_hat e_pd, eq. (13)
        pose_term[3:] = l_omega(sig.r).T @ sig.r
        s = L.T @ e_i + pose_term
        return _Step(-self.gains.k * s, s, {"e_i": e_i})  # eq. (24)

    def _estimate_rates(self, step, sig, zeta):
        g = self.gains
        th = _theta_rate(self, step.extra["e_i"], sig, zeta)  # eq. (30)
        dr = g.gamma_d * float(sig.x_d @ (sig.R @ zeta[:3]))  # eq. (31)
        if self.d_star_hat <= g.d_min and dr < 0.0:
            dr = 0.0
        return (th, np.array([dr]))

    def lyapunov(
        self,
        e_i: np.ndarray,
        e_p: np.ndarray,
        zeta_tilde: np.ndarray,
        theta: np.ndarray,
        d_star: float,
        theta_hat: np.ndarray | None = None,
        d_star_hat: float | None = None,
    ) -> float:
        """V of eq. (34), with the true theta and d* (simulation only).

        V = 1/2 |e_i|^2 + 1/2 |e_p|^2 + 1/2 |zeta_tilde|^2 + 1/2 theta_tilde^T Gamma^-1
        theta_tilde + 1/(2 gamma) d_tilde*^2, evaluated at the given estimates (default: the
        current ones). (The paper prints 1/gamma for the last term; with
        eq. (31) as printed the factor that cancels the cross term is 1/(2 gamma).)
        """
        g = self.gains
        th = self.theta_hat if theta_hat is None else np.asarray(theta_hat)
        dh = self.d_star_hat if d_star_hat is None else float(d_star_hat)
        tt = np.asarray(theta) - th
        dd = float(d_star) - dh
        V = 0.5 * (e_i @ e_i + e_p @ e_p + zeta_tilde @ zeta_tilde)
        if g.gamma_theta > 0:
            V += 0.5 * float(tt @ tt) / g.gamma_theta
        if g.gamma_d > 0:
            V += 0.5 * dd * dd / g.gamma_d
        return float(V)
