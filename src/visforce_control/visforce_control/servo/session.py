"""One visual-servo run on tracked points: the core behind the servo node (no ROS).

Gans et al., "SIPVS", and its baselines (IBVS, PBVS, 2.5D VS) as :mod:`.laws` implements them,
driven by a point tracker's output instead of a simulated camera:

* the goal is *taught*: the tracked points of a goal image (ids and pixels), or a file;
* each camera frame gives ids, pixels and a per-point status; the law runs on the goal
  points that are tracked (at least ``min_points``; with fewer the session is inactive and
  commands a zero twist, and says why);
* when the set of usable points changes the law is rebuilt on the new set, carrying over
  the adaptive estimates by point id (theta_hat_j = 1/z_j*, d_hat*) and the commanded twist;
* the law gives the camera acceleration of eq. (28) (second order, J = I); the session
  integrates it over the frame period into the commanded camera twist (v, omega) in the
  camera frame, starting from the measured twist when the law becomes active, and bounds it
  (``max_speed_m_s``, ``max_rate_rad_s``);
* depths for the laws that need them (the paper's comparison gives the baselines perfect
  depth): PBVS and 2.5D VS take the known d*; IBVS takes, by ``ibvs_depth``, the true depths
  (``step(depths=...)``, in simulation from the ground truth), the goal depths z_j* = d*
  (the goal camera faces the target plane squarely: n* = (0, 0, 1)), or adapts them (eq. 30
  without the pose terms, as section 6 uses).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from visforce_runtime.spec import P, specified

from .geometry import rotvec_from_matrix
from .homography import HomographyError
from .laws import IBVS, PBVS, SIPVS, VS25D, Gains, ServoLaw

METHODS = ("ibvs", "pbvs", "vs25d", "sipvs")
IBVS_DEPTHS = ("true", "desired", "adaptive")
#: the laws whose image term sums over the points (L^T e_i): ``use_ids`` selects their points
SUMMING = ("ibvs", "sipvs")
N_STAR = (0.0, 0.0, 1.0)  # the goal camera faces the target plane squarely


#: Everything a servo session needs besides the goal and the calibration
SERVO_SPEC = (
    P("method", "sipvs", "the law: ibvs, pbvs, vs25d or sipvs", choices=METHODS),
    P(
        "ibvs_depth",
        "adaptive",
        "IBVS depths: true (the simulator's), desired (z* = d_star) or adaptive (eq. 30)",
        choices=IBVS_DEPTHS,
    ),
    P("k", 1.2, "the law's gain (k of eq. 24, lambda of the baselines)", 1e-3, 100.0, unit="1/s"),
    P("k_xi", 5.0, "backstepping gain k_xi of eq. (28)", 1e-3, 1000.0, unit="1/s"),
    P(
        "k_v",
        0.4,
        "backstepping gain k_v of eq. (28); SIPVS: k_v < 1/k, eq. (33)",
        0.0,
        100.0,
        unit="s",
    ),
    P(
        "gamma_theta",
        1.0,
        "adaptation gain Gamma of eq. (30) (IBVS: ibvs_depth adaptive)",
        0.0,
        1000.0,
    ),
    P("gamma_d", 1.0, "adaptation gain gamma of eq. (31)", 0.0, 1000.0),
    P("d_star", 0.6, "known goal depth d* for PBVS, 2.5D VS, IBVS desired", 1e-3, 100.0, unit="m"),
    P(
        "theta0",
        2.0,
        "initial estimates theta_j = 1/z_j* (SIPVS, adaptive IBVS)",
        1e-3,
        1000.0,
        unit="1/m",
    ),
    P("d_star0", 0.3, "initial estimate d_hat* (SIPVS)", 1e-3, 100.0, unit="m"),
    P("min_points", 4, "fewer usable goal points than this: inactive (zero twist)", 4, 1000),
    P(
        "use_ids",
        (),
        "IBVS and SIPVS use only these goal points (empty: all); the image term sums over "
        "them (L^T e_i), so their number sets the gains. PBVS and 2.5D VS use every tracked "
        "goal point",
    ),
    P(
        "homography_all_points",
        True,
        "fit the homography (PBVS, 2.5D VS, SIPVS) to every tracked goal point, not only "
        "use_ids: a better-conditioned pose",
    ),
    P("max_speed_m_s", 0.5, "bound on the commanded |v|", 1e-3, 10.0, unit="m/s"),
    P("max_rate_rad_s", 1.5, "bound on the commanded |omega|", 1e-3, 20.0, unit="rad/s"),
    P(
        "max_gap_s",
        0.25,
        "a gap between frames longer than this restarts the law's memory",
        1e-3,
        10.0,
        unit="s",
    ),
)


@specified(SERVO_SPEC)
class ServoConfig:
    """Everything a servo session needs besides the goal and the calibration: the fields,
    defaults, ranges and units are :data:`SERVO_SPEC` (``RANGES`` comes from it)."""

    def validate(self) -> None:
        """Raise ValueError naming the first bad field."""
        if not isinstance(self.use_ids, tuple) or not all(
            isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in self.use_ids
        ):
            raise ValueError(f"use_ids: {self.use_ids!r} is not a tuple of point ids >= 0")
        for p in self.SPEC:  # the table's types
            p.coerce(getattr(self, p.name))
        self.check_ranges()
        if self.use_ids and len(set(self.use_ids)) < self.min_points:
            raise ValueError(
                f"use_ids: {len(set(self.use_ids))} points, fewer than min_points = "
                f"{self.min_points}"
            )
        if self.method == "sipvs" and not self.k_v * self.k < 1.0:
            raise ValueError(f"k_v: {self.k_v} violates eq. (33), k_v < 1/k = {1 / self.k:.4g}")

    def gains(self) -> Gains:
        return Gains(
            k=self.k,
            k_xi=self.k_xi,
            k_v=self.k_v,
            gamma_theta=self.gamma_theta,
            gamma_d=self.gamma_d,
        )


@dataclass
class ServoOutput:
    """One step (one camera frame) of the session."""

    active: bool
    reason: str = ""
    twist: np.ndarray = field(default_factory=lambda: np.zeros(6))  # commanded (v, omega)
    twist_dot: np.ndarray = field(default_factory=lambda: np.zeros(6))  # eq. (28)
    point_ids: list[int] = field(default_factory=list)
    e_i: np.ndarray = field(default_factory=lambda: np.zeros(0))  # normalised image error
    e_p: np.ndarray = field(default_factory=lambda: np.full(6, np.nan))  # (x/d*, u phi)
    d_star_hat: float = math.nan
    theta_hat: np.ndarray = field(default_factory=lambda: np.zeros(0))


class ServoSession:
    """A servo run: teach a goal, then one :meth:`step` per camera frame (see module doc).

    Args:
        config: the law and its gains (validated).
        A: (3, 3) camera calibration (pinhole K).
    """

    def __init__(self, config: ServoConfig, A: np.ndarray) -> None:
        config.validate()
        A = np.asarray(A, float)
        if A.shape != (3, 3) or not np.all(np.isfinite(A)) or abs(np.linalg.det(A)) < 1e-12:
            raise ValueError(f"A must be an invertible finite 3x3 calibration, got {A!r}")
        self.cfg = config
        self.A = A
        self.goal: dict[int, np.ndarray] = {}
        self.reset()

    def reset(self) -> None:
        """Forget the run (estimates, law, twist); keep the goal."""
        self._law: ServoLaw | None = None
        self._law_ids: tuple[int, ...] = ()
        self._theta: dict[int, float] = {}
        self._d_hat = self.cfg.d_star0
        self._twist = np.zeros(6)
        self._t_prev: float | None = None
        self._ref_id: int | None = None

    def set_config(self, config: ServoConfig) -> None:
        """A new law or gains, from the next frame on (the estimates carry over)."""
        config.validate()
        if config.method != self.cfg.method or config.ibvs_depth != self.cfg.ibvs_depth:
            self._law, self._law_ids = None, ()
        elif self._law is not None:
            self._law.gains = config.gains()
        self.cfg = config

    def set_goal(self, ids, pixels) -> None:
        """Teach the goal: the tracked points of a goal image (at least ``min_points``)."""
        ids = [int(i) for i in ids]
        px = np.asarray(pixels, float).reshape(-1, 2)
        if len(ids) != px.shape[0] or len(set(ids)) != len(ids):
            raise ValueError(f"goal: {len(ids)} distinct ids needed for {px.shape[0]} points")
        good = [i for i, p in zip(ids, px, strict=True) if np.all(np.isfinite(p))]
        if len(good) < self.cfg.min_points:
            raise ValueError(
                f"goal: {len(good)} tracked points, at least {self.cfg.min_points} needed"
            )
        self.goal = {i: p.copy() for i, p in zip(ids, px, strict=True) if np.all(np.isfinite(p))}
        self.reset()

    # ------------------------------------------------------------------------------------
    def _build(self, ids: tuple[int, ...]) -> ServoLaw:
        c, g = self.cfg, self.cfg.gains()
        p_star = np.array([self.goal[i] for i in ids])
        n = np.asarray(N_STAR)
        if c.method == "sipvs":
            theta0 = [self._theta.get(i, c.theta0) for i in ids]
            return SIPVS(p_star, self.A, g, theta0=theta0, d_star0=self._d_hat, n_star_hint=n)
        if c.method == "pbvs":
            return PBVS(p_star, self.A, g, d_star=c.d_star, n_star_hint=n)
        if c.method == "vs25d":
            if self._ref_id not in ids:  # the controlled point: the highest in the goal image
                self._ref_id = min(ids, key=lambda i: self.goal[i][1])
            return VS25D(
                p_star, self.A, g, z_ref_star=c.d_star, ref=ids.index(self._ref_id),
                n_star_hint=n,
            )  # fmt: skip
        depth = "adaptive" if c.ibvs_depth == "adaptive" else "true"
        theta0 = [self._theta.get(i, c.theta0) for i in ids]
        return IBVS(p_star, self.A, g, depth=depth, theta0=theta0, n_star_hint=n)

    def _keep_estimates(self) -> None:
        law = self._law
        if law is None:
            return
        th = getattr(law, "theta_hat", None)
        if th is not None and (self.cfg.method == "sipvs" or self.cfg.ibvs_depth == "adaptive"):
            self._theta.update({i: float(v) for i, v in zip(self._law_ids, th, strict=True)})
        if isinstance(law, SIPVS):
            self._d_hat = float(law.d_star_hat)

    def _inactive(self, reason: str, ids: list[int]) -> ServoOutput:
        self._keep_estimates()
        self._law, self._law_ids, self._t_prev = None, (), None
        self._twist = np.zeros(6)
        return ServoOutput(False, reason, point_ids=ids, d_star_hat=self._d_hat)

    def step(
        self,
        t: float,
        ids,
        pixels,
        tracked,
        twist_measured,
        depths: dict[int, float] | None = None,
    ) -> ServoOutput:
        """One camera frame: ids, pixels (N, 2), tracked (N,) flags, at capture time ``t``
        [s], with the camera's measured twist (v, omega) in the camera frame then.

        ``depths`` (id -> z_j [m]) only for IBVS with ``ibvs_depth: true``."""
        if not self.goal:
            return self._inactive("no goal taught", [])
        ids = [int(i) for i in ids]
        px = np.asarray(pixels, float).reshape(-1, 2)
        ok = np.asarray(tracked, bool).reshape(-1)
        zeta = np.asarray(twist_measured, float).reshape(6)
        if len(ids) != px.shape[0] or ok.shape[0] != px.shape[0]:
            return self._inactive(
                f"malformed features: {len(ids)} ids, {px.shape[0]} points, {ok.shape[0]} flags",
                [],
            )
        if not (math.isfinite(t) and np.all(np.isfinite(zeta))):
            return self._inactive("non-finite time or measured twist", [])
        seen = {i: p for i, p, g in zip(ids, px, ok, strict=True) if g and np.all(np.isfinite(p))}
        select = self.cfg.use_ids and self.cfg.method in SUMMING
        wanted = [i for i in self.goal if not select or i in self.cfg.use_ids]
        use = tuple(sorted(i for i in wanted if i in seen))
        if len(use) < self.cfg.min_points:
            return self._inactive(
                f"{len(use)} of the goal's {len(wanted)} points tracked, at least "
                f"{self.cfg.min_points} needed: holding the arm",
                list(use),
            )
        c = self.cfg
        z = None
        if c.method == "ibvs" and c.ibvs_depth != "adaptive":
            if c.ibvs_depth == "desired":
                z = np.full(len(use), c.d_star)
            elif depths is None or not all(i in depths for i in use):
                return self._inactive("ibvs_depth true: no true depths for the points", [])
            else:
                z = np.array([float(depths[i]) for i in use])
        if self._law is None or use != self._law_ids:
            if self._law is None:
                self._twist = zeta.copy()  # bumpless: from the motion the arm has
            self._keep_estimates()
            try:
                self._law = self._build(use)
            except ValueError as exc:
                return self._inactive(f"law: {exc}", list(use))
            self._law_ids = use
            self._t_prev = None
        dt = c.max_gap_s if self._t_prev is None else t - self._t_prev
        if not 0.0 < dt <= c.max_gap_s:  # a first frame, or a gap: no derivative memory
            self._law.reset()
            dt = min(max(dt, 1e-3), c.max_gap_s)
        p = np.array([seen[i] for i in use])
        h_from = None
        if c.homography_all_points and self._law.needs_homography:
            every = sorted(i for i in self.goal if i in seen)
            if len(every) > len(use):
                h_from = (
                    np.array([self.goal[i] for i in every]),
                    np.array([seen[i] for i in every]),
                )
        try:
            accel = self._law.compute(p, zeta, dt, depths=z, homography_from=h_from)
        except (HomographyError, np.linalg.LinAlgError, ValueError) as exc:
            return self._inactive(f"law: {exc}", list(use))
        if not np.all(np.isfinite(accel)):
            return self._inactive("law: non-finite acceleration", list(use))
        self._t_prev = t
        twist = self._twist + dt * accel
        for sl, lim in ((slice(0, 3), c.max_speed_m_s), (slice(3, 6), c.max_rate_rad_s)):
            n = float(np.linalg.norm(twist[sl]))
            if n > lim:
                twist[sl] *= lim / n
        self._twist = twist
        law = self._law
        e_i = (law._normalise(p) - law.points_star).reshape(-1)
        h = law.homography
        e_p = (
            np.concatenate([h.x_d, rotvec_from_matrix(h.R)])
            if h is not None
            else np.full(6, np.nan)
        )
        theta = getattr(law, "theta_hat", None)
        d_hat = float(law.d_star_hat) if isinstance(law, SIPVS) else math.nan
        return ServoOutput(
            True,
            "",
            twist.copy(),
            accel.copy(),
            list(use),
            e_i,
            e_p,
            d_hat,
            np.asarray(theta, float).copy() if theta is not None else np.zeros(0),
        )
