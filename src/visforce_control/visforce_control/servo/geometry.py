"""Rotation and rigid-motion helpers: skew matrices, the angle/axis convention of eq. (11),
L_omega of eq. (13) and the exact SE(3) exponential used by the free-flying camera.

Conventions used throughout :mod:`visforce_control.servo`:

* A twist ``zeta = (v, omega)`` is the camera's own linear and angular velocity expressed in
  the current camera frame (the "body" twist), as in eq. (1) with R_vc = I.
* ``R`` and ``t`` without qualification are the pose of the current camera frame F_c in the
  goal camera frame F_c*: a point with coordinates P in F_c has coordinates R P + t in F_c*.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "skew",
    "rotvec_from_matrix",
    "matrix_from_rotvec",
    "l_omega",
    "se3_exp",
    "integrate_body_twist",
]

_SMALL = 1e-6


def skew(w: np.ndarray) -> np.ndarray:
    """The 3x3 skew-symmetric matrix [w]x with [w]x p = w x p."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]], dtype=float)


def matrix_from_rotvec(r: np.ndarray) -> np.ndarray:
    """Rodrigues' formula: the rotation matrix exp([r]x) of the rotation vector r = u*phi."""
    phi = math.sqrt(float(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]))
    K = skew(r)
    if phi < _SMALL:
        a, b = 1.0 - phi * phi / 6.0, 0.5 - phi * phi / 24.0
    else:
        a, b = math.sin(phi) / phi, (1.0 - math.cos(phi)) / (phi * phi)
    return np.eye(3) + a * K + b * (K @ K)


def rotvec_from_matrix(R: np.ndarray) -> np.ndarray:
    """The vector u*phi of eq. (11) for a rotation matrix R.

    The paper's convention is phi in [-pi, pi) with u projecting non-negatively on the optical
    axis (u_z >= 0). The product u*phi is unchanged by the simultaneous flip (u, phi) ->
    (-u, -phi), so it is the ordinary rotation vector of norm <= pi; at exactly phi = pi the
    representative with u_z >= 0 and phi = -pi is returned, as the convention asks.
    """
    R = np.asarray(R, dtype=float)
    c = max(-1.0, min(1.0, 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)))
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    s = 0.5 * math.sqrt(float(w @ w))
    phi = math.atan2(s, c)
    if phi < _SMALL:
        return 0.5 * w * (1.0 + phi * phi / 6.0)
    if math.pi - phi > 1e-4:
        return w * (phi / (2.0 * s))
    # near pi: axis from the symmetric part, sign from the small antisymmetric part
    B = 0.5 * (R + R.T) - c * np.eye(3)
    u = B[np.argmax(np.diag(B))].copy()
    u /= np.linalg.norm(u)
    if u @ w < 0.0:
        u = -u
    if math.pi - phi < 1e-9:  # phi = pi: the convention's representative is phi = -pi, u_z >= 0
        return -math.pi * (u if u[2] >= 0.0 else -u)
    return u * phi


def _beta(phi: float) -> float:
    """(1 - sinc(phi)/sinc^2(phi/2)) / phi^2, the coefficient of [r]x^2 in L_omega."""
    if phi < 1e-3:
        p2 = phi * phi
        return 1.0 / 12.0 + p2 / 720.0 + p2 * p2 / 30240.0
    return (1.0 - 0.5 * phi / math.tan(0.5 * phi)) / (phi * phi)


def l_omega(r: np.ndarray) -> np.ndarray:
    """L_omega of eq. (13): d(u*phi)/dt = L_omega(u*phi) omega, for omega in the camera frame.

    Here u*phi is the rotation vector of R = current-in-goal rotation, R_dot = R [omega]x, so

        L_omega = I + (phi/2)[u]x + (1 - sinc(phi)/sinc^2(phi/2)) [u]x^2,

    the paper's (Malis et al. 1999) expression with u -> -u, i.e. its transpose: the paper's
    sign holds for the inverse rotation (goal-in-current) with the opposite twist sign, the
    convention of its eq. (16). Both satisfy L_omega u phi = u phi. Written with
    [r]x = phi [u]x so that it is smooth at phi = 0; singular only at |phi| = 2 pi.
    """
    phi = math.sqrt(float(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]))
    K = skew(r)
    return np.eye(3) + 0.5 * K + _beta(phi) * (K @ K)


def _so3_left_jacobian(r: np.ndarray, K: np.ndarray, phi: float) -> np.ndarray:
    if phi < _SMALL:
        b, c = 0.5 - phi * phi / 24.0, 1.0 / 6.0 - phi * phi / 120.0
    else:
        b = (1.0 - math.cos(phi)) / (phi * phi)
        c = (phi - math.sin(phi)) / (phi**3)
    return np.eye(3) + b * K + c * (K @ K)


def se3_exp(xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form exponential of the twist xi = (rho, r) in se(3): returns (R, p).

    exp([[r]x, rho], [0, 0]) = [[exp([r]x), J_l(r) rho], [0, 1]].
    """
    rho, r = xi[:3], xi[3:]
    phi = math.sqrt(float(r @ r))
    K = skew(r)
    if phi < _SMALL:
        a, b = 1.0 - phi * phi / 6.0, 0.5 - phi * phi / 24.0
    else:
        a, b = math.sin(phi) / phi, (1.0 - math.cos(phi)) / (phi * phi)
    KK = K @ K
    R = np.eye(3) + a * K + b * KK
    return R, _so3_left_jacobian(r, K, phi) @ rho


def _ad(xi: np.ndarray) -> np.ndarray:
    """The se(3) Lie bracket as a matrix: [xi, eta] = ad(xi) eta, for xi = (v, w)."""
    out = np.zeros((6, 6))
    out[:3, :3] = skew(xi[3:])
    out[:3, 3:] = skew(xi[:3])
    out[3:, 3:] = out[:3, :3]
    return out


def integrate_body_twist(
    R: np.ndarray, t: np.ndarray, zeta: np.ndarray, accel: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One step of the double integrator zeta_dot = accel on SE(3), T_dot = T [zeta]^.

    The twist is integrated exactly (constant acceleration over the step). The pose uses the
    SE(3) exponential of the fourth-order Magnus expansion of the linearly varying twist,
    Omega = dt*zeta + dt^2/2*accel + dt^3/12*[zeta, accel], whose local error is O(dt^5);
    for a constant twist (accel = 0) the step is exact.

    Returns the new (R, t, zeta).
    """
    omega = dt * zeta + (0.5 * dt * dt) * accel + (dt**3 / 12.0) * (_ad(zeta) @ accel)
    dR, dp = se3_exp(omega)
    t_new = t + R @ dp
    R_new = R @ dR
    # keep R orthonormal against round-off over long runs
    u, _, vt = np.linalg.svd(R_new)
    return u @ vt, t_new, zeta + dt * accel
