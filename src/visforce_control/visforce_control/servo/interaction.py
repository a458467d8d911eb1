"""Image interaction matrices of point features: eq. (16), its pixel form and the estimated
matrix L_hat_i of eq. (18) with the adaptive inverse depths theta_j = 1/z_j* of eq. (17).

Sign convention. Eq. (16) as printed is the negative of the classical interaction matrix
(Espiau et al. 1992; Chaumette & Hutchinson 2006), i.e. it is written for the velocity of the
scene relative to the camera. Here the twist is the camera's own velocity (v, omega) in the
camera frame, the convention in which the paper's pose matrix L_p of eq. (13) is right, so
every entry of eq. (16) changes sign:

    L_ij = [[-1/z, 0, u/z, u v, -(1 + u^2), v], [0, -1/z, v/z, 1 + v^2, -u v, -u]].

The control laws are unaffected: they only need d e_i/dt = L_i zeta, eq. (15), to hold.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "point_interaction_matrix",
    "pixel_interaction_matrix",
    "estimated_interaction_matrix",
    "depth_regressor",
    "error_matrix",
]


def _as_points(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x = np.asarray(x, dtype=float).reshape(-1)
    y = np.asarray(y, dtype=float).reshape(-1)
    if x.shape != y.shape:
        raise ValueError(f"x and y must have the same length, got {x.size} and {y.size}")
    return x, y


def _fill(out: np.ndarray, x: np.ndarray, y: np.ndarray, inv_z: np.ndarray) -> np.ndarray:
    """Write eq. (16) (camera-twist sign) for all points into out (2k x 6), in place."""
    xy = x * y
    out[0::2, 0] = -inv_z
    out[0::2, 1] = 0.0
    out[0::2, 2] = x * inv_z
    out[0::2, 3] = xy
    out[0::2, 4] = -(1.0 + x * x)
    out[0::2, 5] = y
    out[1::2, 0] = 0.0
    out[1::2, 1] = -inv_z
    out[1::2, 2] = y * inv_z
    out[1::2, 3] = 1.0 + y * y
    out[1::2, 4] = -xy
    out[1::2, 5] = -x
    return out


def point_interaction_matrix(
    x: np.ndarray, y: np.ndarray, Z: np.ndarray, out: np.ndarray | None = None
) -> np.ndarray:
    """The 2k x 6 image interaction matrix L_i of eq. (16), stacked point by point.

    Args:
        x, y: normalised image coordinates (u_j, v_j) of the k points, eq. (6).
        Z: depths z_j > 0 of the points in the current camera frame.
        out: optional preallocated (2k, 6) array, filled in place (no allocation).

    Returns L_i with d/dt [u_1, v_1, ..., u_k, v_k] = L_i (v, omega) for the camera twist.
    """
    x, y = _as_points(x, y)
    Z = np.asarray(Z, dtype=float).reshape(-1)
    if Z.shape != x.shape:
        raise ValueError(f"Z must have one depth per point ({x.size}), got {Z.size}")
    if not np.all(Z > 0.0):
        raise ValueError(f"depths Z must be positive (point in front of the camera), got {Z}")
    if out is None:
        out = np.empty((2 * x.size, 6))
    return _fill(out, x, y, 1.0 / Z)


def pixel_interaction_matrix(
    px: np.ndarray, py: np.ndarray, Z: np.ndarray, A: np.ndarray
) -> np.ndarray:
    """The interaction matrix of pixel coordinates p = A m, eq. (7): L_pix = A_2x2 L_i.

    Args:
        px, py: pixel coordinates of the k points.
        Z: their depths.
        A: the 3x3 upper-triangular calibration matrix.
    """
    A = np.asarray(A, dtype=float)
    if A.shape != (3, 3) or abs(np.linalg.det(A)) < 1e-12:
        raise ValueError(f"A must be an invertible 3x3 calibration matrix, got {A!r}")
    px, py = _as_points(px, py)
    m = np.linalg.solve(A, np.vstack([px, py, np.ones_like(px)]))
    L = point_interaction_matrix(m[0], m[1], Z)
    A2 = A[:2, :2]
    out = np.empty_like(L)
    out[0::2] = A2[0, 0] * L[0::2] + A2[0, 1] * L[1::2]
    out[1::2] = A2[1, 0] * L[0::2] + A2[1, 1] * L[1::2]
    return out


def estimated_interaction_matrix(
    x: np.ndarray,
    y: np.ndarray,
    alpha: np.ndarray,
    theta_hat: np.ndarray,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """The estimated interaction matrix L_hat_i of eq. (18): 1/z_j replaced by alpha_j theta_hat_j.

    alpha_j = z_j*/z_j comes from the homography, eqs. (8)-(9); theta_hat_j estimates
    theta_j = 1/z_j*, eq. (17). With theta_hat = theta this is exactly L_i.
    """
    x, y = _as_points(x, y)
    if out is None:
        out = np.empty((2 * x.size, 6))
    return _fill(out, x, y, np.asarray(alpha, dtype=float) * np.asarray(theta_hat, dtype=float))


def depth_regressor(
    x: np.ndarray, y: np.ndarray, alpha: np.ndarray, out: np.ndarray | None = None
) -> np.ndarray:
    """L_iM of eq. (21): dL_i/dtheta, so that L_tilde_i = Theta_tilde_M L_iM.

    Row pair j is [[-a, 0, u a, 0, 0, 0], [0, -a, v a, 0, 0, 0]] with a = alpha_j (camera-twist
    sign, see the module docstring).
    """
    x, y = _as_points(x, y)
    a = np.asarray(alpha, dtype=float).reshape(-1)
    if out is None:
        out = np.zeros((2 * x.size, 6))
    out[0::2, 0] = -a
    out[0::2, 2] = x * a
    out[1::2, 1] = -a
    out[1::2, 2] = y * a
    return out


def error_matrix(e_i: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """e_iM of section 3.2: the k x 2k matrix with e_i^T Theta_tilde_M = theta_tilde^T e_iM."""
    e_i = np.asarray(e_i, dtype=float).reshape(-1)
    k = e_i.size // 2
    if out is None:
        out = np.zeros((k, 2 * k))
    idx = np.arange(k)
    out[idx, 2 * idx] = e_i[0::2]
    out[idx, 2 * idx + 1] = e_i[1::2]
    return out
