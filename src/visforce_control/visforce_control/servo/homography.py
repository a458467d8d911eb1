"""Euclidean homography from point correspondences and its decomposition, eqs. (8)-(10).

``estimate_homography`` fits G with p_j ~ G p_j* (OpenCV ``findHomography``, direct linear
transform on all points), forms the Euclidean homography H = A^-1 G A = R_h + t_h n*^T
(eq. 10), scales it so that its middle singular value is 1 (then t_h = x/d* exactly), and
decomposes it with OpenCV ``decomposeHomographyMat`` (Malis & Vargas). Of the four
candidates, the physically valid ones have every point in front of both cameras
(n*^T m_j* > 0 and alpha_j > 0); of the two that usually remain, the one consistent with a
known n* or with the previous solution is chosen.

Frames: OpenCV's (R_h, t_h) map the goal camera frame into the current one
(P = R_h P* + d* t_h). The returned ``R``/``x_d`` are the current camera's pose in the goal
frame, as the pose error e_p of eq. (11) uses: R = R_h^T, x_d = -R_h^T t_h.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["HomographyError", "HomographyEstimate", "estimate_homography", "point_alpha"]


class HomographyError(ValueError):
    """Degenerate or physically impossible correspondences (clear message, never a bad pose)."""


@dataclass(frozen=True)
class HomographyEstimate:
    """One decomposed Euclidean homography.

    Attributes:
        G: pixel homography, p_j = alpha_j G p_j*  (eq. 10), scaled like H.
        H: Euclidean homography R_h + t_h n*^T (eq. 9), middle singular value 1.
        R: rotation of the current camera in the goal frame (for e_p, eq. 11).
        x_d: scaled translation x/d* of the current camera origin in the goal frame.
        n_star: unit normal of the target plane in the goal frame (n*^T P* = d*).
        alpha: alpha_j = z_j*/z_j for every point, eq. (9).
        R_h, t_h: OpenCV's goal-to-current rotation and scaled translation.
        n_valid: how many candidate solutions passed the positive-depth test (1 or 2).
        ambiguous: True if two passed and neither n* nor a previous solution was given.
        residual_px: RMS transfer error of p_j ~ G p_j* in pixels.
    """

    G: np.ndarray
    H: np.ndarray
    R: np.ndarray
    x_d: np.ndarray
    n_star: np.ndarray
    alpha: np.ndarray
    R_h: np.ndarray
    t_h: np.ndarray
    n_valid: int
    ambiguous: bool
    residual_px: float


_TRIPLES = ((1, 2, 3), (0, 2, 3), (0, 1, 3), (0, 1, 2))


def _check_points(name: str, p: np.ndarray) -> np.ndarray:
    p = np.asarray(p, dtype=float)
    if p.ndim != 2 or p.shape[1] != 2:
        raise HomographyError(f"{name} must be a (k, 2) array of pixel points, got {p.shape}")
    k = p.shape[0]
    if k < 4:
        raise HomographyError(f"{name}: a homography needs at least 4 points, got {k}")
    if not np.isfinite(p).all():
        raise HomographyError(f"{name} contains non-finite coordinates")
    c = p - p.sum(axis=0) / k
    sxx, syy, sxy = float(c[:, 0] @ c[:, 0]), float(c[:, 1] @ c[:, 1]), float(c[:, 0] @ c[:, 1])
    tr = sxx + syy
    if tr <= 0.0:
        raise HomographyError(f"{name}: all {k} points coincide")
    det = sxx * syy - sxy * sxy  # product of the two principal variances
    if det <= 1e-12 * tr * tr:
        raise HomographyError(f"{name}: all {k} points are collinear")
    if k == 4:
        scale2 = tr / k
        for i, (a, b, d) in enumerate(_TRIPLES):
            u0, u1 = c[b, 0] - c[a, 0], c[b, 1] - c[a, 1]
            w0, w1 = c[d, 0] - c[a, 0], c[d, 1] - c[a, 1]
            if abs(u0 * w1 - u1 * w0) < 2e-6 * scale2:
                raise HomographyError(
                    f"{name}: 3 of the 4 points (all but #{i}) are collinear; "
                    "no 3 of 4 points may be collinear"
                )
    return p


def _polish(G: np.ndarray, p_star: np.ndarray, p: np.ndarray, iters: int = 2) -> np.ndarray:
    """Gauss-Newton on the transfer error in float64, from OpenCV's estimate.

    OpenCV's solver stops at about 1e-5 px; two Gauss-Newton steps on the 8 parameters (G33
    fixed) bring noise-free data to round-off, and leave a least-squares fit of noisy data.
    """
    X, Y = p_star[:, 0], p_star[:, 1]
    k = X.size
    J = np.zeros((2 * k, 8))
    g = G.reshape(-1)[:8].copy()
    for _ in range(iters):
        w = g[6] * X + g[7] * Y + 1.0
        u = (g[0] * X + g[1] * Y + g[2]) / w
        v = (g[3] * X + g[4] * Y + g[5]) / w
        r = np.empty(2 * k)
        r[0::2], r[1::2] = u - p[:, 0], v - p[:, 1]
        J[0::2, 0], J[0::2, 1], J[0::2, 2] = X / w, Y / w, 1.0 / w
        J[1::2, 3], J[1::2, 4], J[1::2, 5] = X / w, Y / w, 1.0 / w
        J[0::2, 6], J[0::2, 7] = -u * X / w, -u * Y / w
        J[1::2, 6], J[1::2, 7] = -v * X / w, -v * Y / w
        step, *_ = np.linalg.lstsq(J, r, rcond=None)
        if not np.all(np.isfinite(step)):
            break
        g -= step
    return np.append(g, 1.0).reshape(3, 3)


def _refine_with_normal(H: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares R_h in SO(3), t_h with H = R_h + t_h n^T for a known unit normal n."""
    P = np.eye(3) - np.outer(n, n)
    U, _, Vt = np.linalg.svd(H @ P)
    D = np.diag([1.0, 1.0, np.linalg.det(U @ Vt)])
    R_h = U @ D @ Vt
    return R_h, (H - R_h) @ n


def estimate_homography(
    p_star: np.ndarray,
    p: np.ndarray,
    A: np.ndarray,
    n_star: np.ndarray | None = None,
    previous: HomographyEstimate | None = None,
    small_translation: float = 0.02,
) -> HomographyEstimate:
    """Homography p_j ~ G p_j* and its physically valid decomposition (eqs. 8-10).

    Args:
        p_star: (k, 2) pixel points in the goal image, k >= 4, no 3 of 4 collinear.
        p: (k, 2) pixel points in the current image, same order.
        A: 3x3 calibration matrix (the controller's estimate, when studying calibration error).
        n_star: known plane normal in the goal frame, to choose between the two valid
            decompositions (the one with the largest n . n_star).
        previous: the previous estimate; when n_star is not given, the solution whose
            normal is closest to previous.n_star is chosen (n* is constant).
        small_translation: below this |x/d*| the decomposition's normal is ill-conditioned
            (OpenCV even returns x = 0), so (R, x/d*) are re-solved from H with the known
            normal: t_h = (H - R_h) n, R_h = Procrustes(H (I - n n^T)).

    Raises:
        HomographyError: fewer than 4 points, collinear points, non-finite input, a point
            behind a camera (mixed signs of the projective scale), or no valid decomposition.
    """
    p_star = _check_points("p_star", p_star)
    p = _check_points("p", p)
    if p.shape != p_star.shape:
        raise HomographyError(f"p {p.shape} and p_star {p_star.shape} must have the same shape")
    A = np.asarray(A, dtype=float)
    if A.shape != (3, 3) or abs(np.linalg.det(A)) < 1e-12:
        raise HomographyError(f"A must be an invertible 3x3 calibration matrix, got {A!r}")
    G, _ = cv2.findHomography(p_star, p, 0)
    if G is None or not np.all(np.isfinite(G)):
        raise HomographyError("findHomography failed: the correspondences are degenerate")
    G = _polish(G / G[2, 2] if abs(G[2, 2]) > 1e-12 else G, p_star, p)
    Ainv = np.linalg.inv(A)
    H = Ainv @ G @ A
    sv = np.linalg.svd(H, compute_uv=False)
    if sv[2] < 1e-9 * sv[0]:
        raise HomographyError("the homography is singular: degenerate correspondences")
    H = H / sv[1]
    m_star = (Ainv @ np.vstack([p_star.T, np.ones(p.shape[0])])).T  # (k, 3) normalised
    w = m_star @ H[2]  # third row of H m_j*: z_j / z_j* up to the common sign
    if np.all(w < 0):
        H, w = -H, -w
    if not np.all(w > 0):
        bad = [int(j) for j in np.flatnonzero(w <= 0)]
        raise HomographyError(
            f"point(s) {bad} are behind the camera (the projective scale changes sign)"
        )
    G = A @ H @ Ainv
    proj = (G @ np.vstack([p_star.T, np.ones(p.shape[0])])).T
    residual = float(np.sqrt(np.mean(np.sum((proj[:, :2] / proj[:, 2:] - p) ** 2, axis=1))))
    alpha = 1.0 / w
    n_sol, Rs, ts, ns = cv2.decomposeHomographyMat(H, np.eye(3))
    ref = n_star if n_star is not None else (previous.n_star if previous is not None else None)
    valid = []
    for i in range(n_sol):
        n, t = ns[i].reshape(3), ts[i].reshape(3)
        nn = float(np.linalg.norm(n))
        if nn < 1e-9 or float(np.linalg.norm(t)) < 1e-12:
            # pure rotation (x = 0): OpenCV returns n = t = 0; the normal is unobservable,
            # keep the reference (or previous) one, which does not affect x_d = 0.
            n = np.array([0.0, 0.0, 1.0]) if ref is None else np.asarray(ref, float).reshape(3)
            valid.append((Rs[i], np.zeros(3), n / np.linalg.norm(n)))
        elif np.all(m_star @ n > 0):  # every point in front of the goal camera
            valid.append((Rs[i], t, n / nn))
    if not valid:
        raise HomographyError("no decomposition puts every point in front of both cameras")
    if ref is not None:
        ref = np.asarray(ref, dtype=float).reshape(3)
        best = max(valid, key=lambda s: float(s[2] @ ref))
    else:  # no prior: the plane facing the goal camera most squarely
        best = max(valid, key=lambda s: float(s[2][2]))
    R_h, t_h, n = best
    if float(np.linalg.norm(t_h)) < small_translation and (ref is not None or n_sol == 1):
        # OpenCV zeroes small translations (and the normal is ill-conditioned there): with n*
        # known (hint or previous solution) solve H = R_h + t_h n^T exactly instead.
        R_h, t_h = _refine_with_normal(H, n)
    return HomographyEstimate(
        G=G,
        H=H,
        R=R_h.T.copy(),
        x_d=-(R_h.T @ t_h),
        n_star=n,
        alpha=alpha,
        R_h=R_h,
        t_h=t_h,
        n_valid=len(valid),
        ambiguous=len(valid) > 1 and ref is None,
        residual_px=residual,
    )


def point_alpha(h: HomographyEstimate, p_star: np.ndarray, A: np.ndarray) -> np.ndarray:
    """alpha_j = z_j*/z_j (eq. 9) of goal points ``p_star`` (k, 2) [px] of the same plane,
    from an estimate fitted to other points: 1 / (third row of H m_j*), H scaled as in
    :func:`estimate_homography`.

    Raises:
        HomographyError: malformed or non-finite points, or a point behind the current camera.
    """
    p_star = np.asarray(p_star, dtype=float)  # any points of the plane: H is given
    if p_star.ndim != 2 or p_star.shape[1] != 2 or len(p_star) == 0:
        raise HomographyError(f"p_star must be a (k, 2) array of pixel points, got {p_star.shape}")
    if not np.isfinite(p_star).all():
        raise HomographyError("p_star contains non-finite coordinates")
    m_star = (np.linalg.inv(np.asarray(A, float)) @ np.vstack([p_star.T, np.ones(len(p_star))])).T
    w = m_star @ h.H[2]
    if not np.all(w > 0):
        bad = [int(j) for j in np.flatnonzero(~(w > 0))]
        raise HomographyError(f"point(s) {bad} are behind the camera")
    return 1.0 / w
