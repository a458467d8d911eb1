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
from dataclasses import dataclass, field, fields

import numpy as np

from .geometry import rotvec_from_matrix
from .homography import HomographyError
from .laws import IBVS, PBVS, SIPVS, VS25D, Gains, ServoLaw

METHODS = ("ibvs", "pbvs", "vs25d", "sipvs")
IBVS_DEPTHS = ("true", "desired", "adaptive")
#: the laws whose image term sums over the points (L^T e_i): ``use_ids`` selects their points
SUMMING = ("ibvs", "sipvs")
N_STAR = (0.0, 0.0, 1.0)  # the goal camera faces the target plane squarely


@dataclass(frozen=True)
class ServoConfig:
    """Everything a servo session needs besides the goal and the calibration.

    Attributes:
        method: ibvs | pbvs | vs25d | sipvs.
        ibvs_depth: true | desired | adaptive (IBVS only).
        k, k_xi, k_v: the law's gain and the backstepping gains of eq. (28); SIPVS needs
            k_v < 1/k (eq. 33).
        gamma_theta, gamma_d: adaptation gains of eqs. (30) and (31).
        d_star: [m] the known depth of the target plane at the goal (perfect-depth baselines).
        theta0, d_star0: SIPVS's (and adaptive IBVS's) initial 1/z_j* [1/m] and d_hat* [m].
        min_points: fewer usable goal points than this -> inactive (zero twist).
        use_ids: IBVS and SIPVS use only these of the goal's points (empty: all of them):
            their image term sums over the points (L^T e_i), so the number of points scales
            it against the pose term and sets the gains. PBVS and 2.5D VS (the homography and
            one reference point) use every tracked goal point.
        homography_all_points: the homography (PBVS, 2.5D VS, SIPVS) is fitted to every
            tracked goal point, not only to ``use_ids``: a better-conditioned pose.
        max_speed_m_s, max_rate_rad_s: bounds on the commanded twist's norms.
        max_gap_s: a gap between frames longer than this restarts the law's memory.
    """

    method: str = "sipvs"
    ibvs_depth: str = "adaptive"
    k: float = 1.2
    k_xi: float = 5.0
    k_v: float = 0.4
    gamma_theta: float = 1.0
    gamma_d: float = 1.0
    d_star: float = 0.6
    theta0: float = 2.0
    d_star0: float = 0.3
    min_points: int = 4
    use_ids: tuple[int, ...] = ()
    homography_all_points: bool = True
    max_speed_m_s: float = 0.5
    max_rate_rad_s: float = 1.5
    max_gap_s: float = 0.25

    RANGES = {
        "k": (1e-3, 100.0),
        "k_xi": (1e-3, 1000.0),
        "k_v": (0.0, 100.0),
        "gamma_theta": (0.0, 1000.0),
        "gamma_d": (0.0, 1000.0),
        "d_star": (1e-3, 100.0),
        "theta0": (1e-3, 1000.0),
        "d_star0": (1e-3, 100.0),
        "min_points": (4, 1000),
        "max_speed_m_s": (1e-3, 10.0),
        "max_rate_rad_s": (1e-3, 20.0),
        "max_gap_s": (1e-3, 10.0),
    }

    def validate(self) -> None:
        """Raise ValueError naming the first bad field."""
        if self.method not in METHODS:
            raise ValueError(f"method: {self.method!r} is not one of {', '.join(METHODS)}")
        if self.ibvs_depth not in IBVS_DEPTHS:
            raise ValueError(
                f"ibvs_depth: {self.ibvs_depth!r} is not one of {', '.join(IBVS_DEPTHS)}"
            )
        for f in fields(self):
            if f.name in self.RANGES:
                lo, hi = self.RANGES[f.name]
                v = getattr(self, f.name)
                if isinstance(v, bool) or not isinstance(v, int | float) or not lo <= v <= hi:
                    raise ValueError(f"{f.name}: {v!r} is outside [{lo}, {hi}]")
                if not math.isfinite(v):
                    raise ValueError(f"{f.name}: {v!r} is not finite")
        if not isinstance(self.use_ids, tuple) or not all(
            isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in self.use_ids
        ):
            raise ValueError(f"use_ids: {self.use_ids!r} is not a tuple of point ids >= 0")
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
