"""The second-order free-flying camera of the paper's section 5, and a closed-loop runner.

State: the pose (R, t) of the camera in the goal camera frame F_c* and its body twist zeta.
Dynamics: zeta_dot = accel (the feedback-linearised robot of eq. 3 with J = I), integrated
exactly for the twist and on SE(3) for the pose (``geometry.integrate_body_twist``).
The target is k >= 4 coplanar points given in F_c*; the camera is a pinhole with calibration
A and a width x height image. Feature noise (sigma in pixels) and a wrong calibration A_hat
for the controller are options.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from visforce_control.servo.geometry import (
    integrate_body_twist,
    l_omega,
    matrix_from_rotvec,
    rotvec_from_matrix,
    skew,
)
from visforce_control.servo.homography import HomographyError
from visforce_control.servo.interaction import point_interaction_matrix
from visforce_control.servo.laws import SIPVS, ServoLaw, Signals
from visforce_control.servo.pose import pose_error

__all__ = ["Camera", "Target", "SimResult", "run", "true_signals"]


@dataclass(frozen=True)
class Camera:
    """Pinhole camera: calibration A (3x3) and image size in pixels."""

    A: np.ndarray
    width: int = 640
    height: int = 480

    def project(self, P_c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Project camera-frame points (k, 3): (pixels (k, 2), normalised (k, 2), depths (k,))."""
        Z = P_c[:, 2]
        m = P_c[:, :2] / Z[:, None]
        A = self.A
        px = np.column_stack(
            [A[0, 0] * m[:, 0] + A[0, 1] * m[:, 1] + A[0, 2], A[1, 1] * m[:, 1] + A[1, 2]]
        )
        return px, m, Z

    def in_view(self, px: np.ndarray, Z: np.ndarray) -> bool:
        return bool(
            np.all(Z > 0)
            and np.all(px[:, 0] >= 0)
            and np.all(px[:, 0] <= self.width)
            and np.all(px[:, 1] >= 0)
            and np.all(px[:, 1] <= self.height)
        )


@dataclass(frozen=True)
class Target:
    """Coplanar points P_j* (k, 3) in the goal camera frame."""

    points: np.ndarray

    def __post_init__(self) -> None:
        P = np.asarray(self.points, dtype=float)
        if P.ndim != 2 or P.shape[1] != 3 or P.shape[0] < 4:
            raise ValueError(f"target points must be (k>=4, 3), got {P.shape}")
        c = P - P.mean(axis=0)
        s = np.linalg.svd(c, compute_uv=False)
        if s[2] > 1e-9 * s[0]:
            raise ValueError("target points must be coplanar")

    @property
    def normal(self) -> np.ndarray:
        """Unit normal n* with n*^T P* = d* > 0."""
        c = self.points - self.points.mean(axis=0)
        n = np.linalg.svd(c)[2][2]
        return n if n @ self.points[0] > 0 else -n

    @property
    def d_star(self) -> float:
        return float(self.normal @ self.points[0])

    @property
    def theta(self) -> np.ndarray:
        """theta_j = 1/z_j*, eq. (17)."""
        return 1.0 / self.points[:, 2]


def true_signals(
    R: np.ndarray, t: np.ndarray, zeta: np.ndarray, target: Target
) -> tuple[Signals, Signals]:
    """Noise-free signals (camera frame, exact) and their exact time derivatives."""
    P = (target.points - t) @ R  # R^T (P* - t), row-wise
    Z = P[:, 2]
    m = P[:, :2] / Z[:, None]
    v, w = zeta[:3], zeta[3:]
    L = point_interaction_matrix(m[:, 0], m[:, 1], Z)
    dm = (L @ zeta).reshape(-1, 2)
    dZ = -v[2] - (w[0] * P[:, 1] - w[1] * P[:, 0])
    alpha = target.points[:, 2] / Z
    d = target.d_star
    r = rotvec_from_matrix(R)
    sig = Signals(m, alpha, Z, t / d, R, r)
    rates = Signals(dm, -alpha * dZ / Z, dZ, (R @ v) / d, R @ skew(w), l_omega(r) @ w)
    return sig, rates


@dataclass
class SimResult:
    """Time series of one closed-loop run (row i at time t[i])."""

    method: str
    t: np.ndarray
    pixels: np.ndarray  # (n, k, 2) true projections
    e_i_px: np.ndarray  # (n,) ||e_i|| in pixels
    e_p: np.ndarray  # (n, 6) true pose error (x, u phi)
    position: np.ndarray  # (n, 3) camera origin in F_c*
    d_star_hat: np.ndarray  # (n,) (nan for laws without it)
    V: np.ndarray  # (n,) eq. (34) for SIPVS (nan otherwise)
    left_fov: bool
    failure: str | None
    camera: Camera
    p_star: np.ndarray
    d_star: float
    meta: dict = field(default_factory=dict)


def run(
    law: ServoLaw,
    target: Target,
    camera: Camera,
    e_p0: np.ndarray,
    duration: float = 15.0,
    dt: float = 1e-3,
    noise_px: float = 0.0,
    exact_rates: bool = False,
    record_every: int = 10,
    seed: int = 0,
) -> SimResult:
    """Run ``law`` on the free-flying camera from the initial pose error e_p0 = (x, u phi).

    The camera starts at rest. Baselines get the true depths (``depths=``); SIPVS gets only
    pixels. ``exact_rates`` passes the noise-free signal derivatives to the law (exact
    zeta_d_dot); otherwise the law differences zeta_d. A HomographyError or a point behind
    the camera stops the run and is reported in ``failure``.
    """
    e_p0 = np.asarray(e_p0, dtype=float).reshape(6)
    R, t, zeta = matrix_from_rotvec(e_p0[3:]), e_p0[:3].copy(), np.zeros(6)
    rng = np.random.default_rng(seed)
    n = int(round(duration / dt))
    rec = []
    left, failure = False, None
    p_star = camera.project(target.points)[0]
    theta = target.theta
    d = target.d_star
    for i in range(n + 1):
        P = (target.points - t) @ R
        px, _, Z = camera.project(P)
        if not camera.in_view(px, Z):
            left = True
        if np.any(Z <= 0):
            failure = f"a point went behind the camera at t = {i * dt:.3f} s"
        meas = px + rng.normal(0.0, noise_px, px.shape) if noise_px > 0 else px
        rates = true_signals(R, t, zeta, target)[1] if exact_rates else None
        V = math.nan
        is_sipvs = isinstance(law, SIPVS)
        if is_sipvs:
            th0, d0 = law.theta_hat.copy(), law.d_star_hat
        if failure is None:
            try:
                accel = law.compute(meas, zeta, dt, depths=Z, rates=rates)
            except (HomographyError, np.linalg.LinAlgError) as exc:
                failure = f"{type(exc).__name__} at t = {i * dt:.3f} s: {exc}"
        if is_sipvs and failure is None and i % record_every == 0:
            m = P[:, :2] / Z[:, None]
            e_i = (m - law.points_star).reshape(-1)
            V = law.lyapunov(e_i, pose_error(R, t), zeta - law.zeta_d, theta, d, th0, d0)
        if i % record_every == 0 or failure is not None:
            rec.append(
                (
                    i * dt,
                    px,
                    float(np.linalg.norm(px - p_star)),
                    pose_error(R, t),
                    float(getattr(law, "d_star_hat", math.nan)),
                    V,
                )
            )
        if failure is not None or i == n:
            break
        R, t, zeta = integrate_body_twist(R, t, zeta, accel, dt)
    return SimResult(
        method=law.name,
        t=np.array([r[0] for r in rec]),
        pixels=np.array([r[1] for r in rec]),
        e_i_px=np.array([r[2] for r in rec]),
        e_p=np.array([r[3] for r in rec]),
        position=np.array([r[3][:3] for r in rec]),
        d_star_hat=np.array([r[4] for r in rec], dtype=float),
        V=np.array([r[5] for r in rec], dtype=float),
        left_fov=left,
        failure=failure,
        camera=camera,
        p_star=p_star,
        d_star=d,
    )
