"""Unit tests of visforce_control.servo (no ROS): interaction matrices, pose error, homography,
SIPVS stability (Lyapunov function of eq. 34) and the projection of the adaptive estimates."""

from __future__ import annotations

import numpy as np
import pytest

from visforce_bringup.camera_sim import Camera, Target, run
from visforce_control.servo import (
    SIPVS,
    Gains,
    HomographyError,
    estimate_homography,
    estimated_interaction_matrix,
    integrate_body_twist,
    matrix_from_rotvec,
    pixel_interaction_matrix,
    point_interaction_matrix,
    pose_error,
    pose_interaction_matrix,
    rotvec_from_matrix,
)
from visforce_control.servo.geometry import se3_exp

pytestmark = pytest.mark.unit

A = np.array([[400.0, 0.0, 320.0], [0.0, 410.0, 240.0], [0.0, 0.0, 1.0]])


def _move(R, t, zeta, h):
    """Pose after moving with the constant body twist zeta for h seconds (exact)."""
    dR, dp = se3_exp(h * zeta)
    return R @ dR, t + R @ dp


def _scene(rng):
    P_star = np.column_stack([rng.uniform(-0.3, 0.3, 6), rng.uniform(-0.3, 0.3, 6), np.ones(6)])
    r = rng.normal(size=3)
    r *= 0.8 / np.linalg.norm(r)
    return P_star, matrix_from_rotvec(r), rng.uniform(-0.2, 0.2, 3)


def test_interaction_matrix_matches_finite_differences():
    rng = np.random.default_rng(1)
    P_star, R, t = _scene(rng)
    zeta = rng.normal(size=6)
    h = 1e-5

    def proj(R, t):
        P = (P_star - t) @ R
        return P[:, :2] / P[:, 2:], P[:, 2]

    m, Z = proj(R, t)
    L = point_interaction_matrix(m[:, 0], m[:, 1], Z)
    mp, _ = proj(*_move(R, t, zeta, h))
    mm, _ = proj(*_move(R, t, zeta, -h))
    fd = ((mp - mm) / (2 * h)).reshape(-1)
    assert np.max(np.abs(L @ zeta - fd)) < 1e-6
    # the pixel version: p = A m
    px = m @ A[:2, :2].T + A[:2, 2]
    Lp = pixel_interaction_matrix(px[:, 0], px[:, 1], Z, A)
    fd_px = (((mp - mm) / (2 * h)) @ A[:2, :2].T).reshape(-1)
    assert np.max(np.abs(Lp @ zeta - fd_px)) < 1e-6 * 400
    # eq. (18) with theta_hat = theta and alpha_j = z_j*/z_j is exactly L_i
    Lh = estimated_interaction_matrix(m[:, 0], m[:, 1], P_star[:, 2] / Z, 1.0 / P_star[:, 2])
    assert np.allclose(Lh, L, atol=1e-12)
    with pytest.raises(ValueError, match="depths Z must be positive"):
        point_interaction_matrix(m[:, 0], m[:, 1], -Z)


@pytest.mark.parametrize("angle", [0.0, 0.3, 2.5, 3.1])
def test_pose_interaction_matrix_matches_finite_differences(angle):
    rng = np.random.default_rng(2)
    u = rng.normal(size=3)
    u /= np.linalg.norm(u)
    R, t = matrix_from_rotvec(angle * u), rng.normal(size=3)
    zeta = rng.normal(size=6)
    h = 1e-6
    Lp = pose_interaction_matrix(R)
    fd = (pose_error(*_move(R, t, zeta, h)) - pose_error(*_move(R, t, zeta, -h))) / (2 * h)
    assert np.max(np.abs(Lp @ zeta - fd)) < 1e-6


def test_rotvec_convention_and_round_trip():
    rng = np.random.default_rng(3)
    for _ in range(50):
        r = rng.normal(size=3)
        r *= rng.uniform(0, np.pi - 1e-3) / np.linalg.norm(r)
        assert np.allclose(rotvec_from_matrix(matrix_from_rotvec(r)), r, atol=1e-9)
    r = rotvec_from_matrix(matrix_from_rotvec(np.array([0.0, 0.0, -np.pi])))
    assert np.isclose(np.linalg.norm(r), np.pi) and r[2] <= 0  # u_z >= 0 with phi = -pi


def _homography_case(rng):
    n = np.array([0.2, -0.1, 1.0])
    n /= np.linalg.norm(n)
    d = 1.2
    pts = []
    while len(pts) < 5:  # points on the plane n.P = d in front of the goal camera
        xy = rng.uniform(-0.4, 0.4, 2)
        z = (d - n[0] * xy[0] - n[1] * xy[1]) / n[2]
        pts.append([xy[0], xy[1], z])
    P_star = np.array(pts)
    R, t = matrix_from_rotvec(np.array([0.3, -0.4, 0.9])), np.array([0.15, -0.1, -0.2])
    P = (P_star - t) @ R

    def px(Q):
        return (Q[:, :2] / Q[:, 2:]) @ A[:2, :2].T + A[:2, 2]

    return P_star, P, px(P_star), px(P), R, t, n, d


def test_homography_decomposition_recovers_pose_and_picks_the_right_solution():
    P_star, P, ps, p, R, t, n, d = _homography_case(np.random.default_rng(4))
    est = estimate_homography(ps, p, A, n_star=np.array([0.0, 0.0, 1.0]))
    assert est.n_valid == 2  # two physically valid candidates: the choice matters
    assert np.max(np.abs(est.R - R)) < 1e-6
    assert np.max(np.abs(est.x_d - t / d)) < 1e-6
    assert np.max(np.abs(est.n_star - n)) < 1e-6
    assert np.max(np.abs(est.alpha - P_star[:, 2] / P[:, 2])) < 1e-6
    # consistency with the previous solution picks it too, even with no hint
    again = estimate_homography(ps, p, A, previous=est)
    assert np.max(np.abs(again.R - R)) < 1e-6 and not again.ambiguous
    # and a wrong prior picks the other candidate, which is far from the truth
    import cv2

    _, Rs, _, ns = cv2.decomposeHomographyMat(est.H, np.eye(3))
    other = [
        nn.ravel() for nn in ns if np.all((np.linalg.inv(A) @ np.c_[ps, np.ones(5)].T).T @ nn > 0)
    ]
    wrong = min(other, key=lambda v: v @ n)
    bad = estimate_homography(ps, p, A, n_star=wrong)
    assert np.max(np.abs(bad.R - R)) > 1e-2


def test_homography_small_translation_is_not_zeroed():
    P_star, _, ps, _, _, _, n, d = _homography_case(np.random.default_rng(5))
    R, t = matrix_from_rotvec(np.array([0.01, 0.02, -0.01])), np.array([4e-4, -3e-4, 2e-4])
    P = (P_star - t) @ R
    p = (P[:, :2] / P[:, 2:]) @ A[:2, :2].T + A[:2, 2]
    est = estimate_homography(ps, p, A, n_star=n)
    assert np.max(np.abs(est.x_d - t / d)) < 1e-7
    assert np.max(np.abs(est.R - R)) < 1e-7


def test_homography_degenerate_input_gives_clear_errors():
    P_star, P, ps, p, *_ = _homography_case(np.random.default_rng(6))
    with pytest.raises(HomographyError, match="at least 4 points"):
        estimate_homography(ps[:3], p[:3], A)
    line = np.column_stack([np.linspace(0, 300, 4), np.linspace(10, 100, 4)])
    with pytest.raises(HomographyError, match="collinear"):
        estimate_homography(line, p[:4], A)
    three = ps[:4].copy()
    three[3] = 0.5 * (three[0] + three[1])
    with pytest.raises(HomographyError, match="collinear"):
        estimate_homography(three, p[:4], A)
    # a point behind the current camera (others in front): project through the pinhole anyway
    with pytest.raises(HomographyError, match="behind the camera"):
        estimate_homography(ps, _behind(P_star), A)


def _behind(P_star):
    """Current image of the target from a pose where only the nearest point is behind."""
    z = np.sort(P_star[:, 2])
    t = np.array([0.0, 0.0, 0.5 * (z[0] + z[1])])
    P = P_star - t
    assert (P[:, 2] < 0).sum() == 1
    return (P[:, :2] / P[:, 2:]) @ A[:2, :2].T + A[:2, 2]


def test_integrator_matches_fine_substeps():
    rng = np.random.default_rng(7)
    R, t, z, a = (
        matrix_from_rotvec(rng.normal(size=3)),
        rng.normal(size=3),
        rng.normal(size=6),
        rng.normal(size=6),
    )
    R1, t1, z1 = integrate_body_twist(R, t, z, a, 0.01)
    Rf, tf, zf = R, t, z
    for _ in range(1000):
        Rf, tf, zf = integrate_body_twist(Rf, tf, zf, a, 1e-5)
    assert np.allclose(z1, zf, atol=1e-12)
    assert np.max(np.abs(R1 - Rf)) < 1e-9 and np.max(np.abs(t1 - tf)) < 1e-9


def _sim_setup():
    cam = Camera(A.copy())
    c, h = np.array([-0.2, 0.1, 1.0]), 0.15
    tg = Target(c + np.array([[-h, -h, 0], [h, -h, 0], [h, h, 0], [-h, h, 0]]))
    return cam, tg, cam.project(tg.points)[0]


def test_gain_condition_33_is_checked():
    _, tg, ps = _sim_setup()
    with pytest.raises(ValueError, match=r"k_v < 1/k"):
        SIPVS(ps, A, Gains(k=2.0, k_v=0.6))
    with pytest.raises(ValueError, match="gain k_xi"):
        Gains(k_xi=-1.0)


@pytest.mark.timeout(60)
def test_sipvs_lyapunov_function_never_increases():
    cam, tg, ps = _sim_setup()
    g = Gains(k=1.0, k_xi=4.0, k_v=0.4, gamma_theta=2.0, gamma_d=2.0)
    law = SIPVS(ps, A, g, theta0=np.full(4, 0.6), d_star0=0.5, n_star_hint=tg.normal)
    e0 = np.array([0.08, -0.1, -0.1, 0.3, -0.2, -0.8])
    r = run(law, tg, cam, e0, duration=3.0, dt=1e-3, exact_rates=True, record_every=1)
    assert r.failure is None
    V = r.V
    dV = np.diff(V)
    assert V[-1] < 0.5 * V[0]  # it did move
    assert dV.max() <= 1e-9 * V[0], f"V increased by {dV.max():.3g} (V0 = {V[0]:.3g})"
    # the same law with the gain condition broken through the back door does increase V
    g_bad = Gains(k=1.0, k_xi=0.05, k_v=3.0, gamma_theta=2.0, gamma_d=2.0)
    bad = SIPVS.__new__(SIPVS)
    bad.theta_hat, bad.d_star_hat = np.full(4, 0.6), 0.5
    super(SIPVS, bad).__init__(ps, A, g_bad, n_star_hint=tg.normal)
    bad._L, bad._Lp = np.empty((8, 6)), np.zeros((6, 6))
    rb = run(bad, tg, cam, e0, duration=1.0, dt=1e-3, exact_rates=True, record_every=1)
    assert np.diff(rb.V).max() > 1e-6 * rb.V[0]


def test_projection_keeps_estimates_positive_under_adversarial_excitation():
    _, tg, ps = _sim_setup()
    g = Gains(k=1.0, k_xi=4.0, k_v=0.4, gamma_theta=50.0, gamma_d=50.0, theta_min=0.05, d_min=0.05)
    law = SIPVS(ps, A, g, theta0=np.full(4, 1.0), d_star0=1.0, n_star_hint=tg.normal)
    rng = np.random.default_rng(8)
    dt = 0.05
    raw_theta_min, raw_d_min = np.inf, np.inf
    seen_theta_min, seen_d_min = np.inf, np.inf
    for i in range(300):
        R = matrix_from_rotvec(rng.normal(scale=0.3, size=3))
        t = rng.normal(scale=0.15, size=3)
        P = (tg.points - t) @ R
        px = (P[:, :2] / P[:, 2:]) @ A[:2, :2].T + A[:2, 2]
        sig = law.signals(px)  # the homography the law will see, to aim the excitation
        m, a, e = sig.points, sig.alpha, sig.points - law.points_star
        if i % 2:  # drive d_hat* down: its rate is gamma x_d^T R v, eq. (31)
            v = -50.0 * (sig.R.T @ sig.x_d) / (np.linalg.norm(sig.x_d) + 1e-12)
        else:  # drive the sum of the theta_hat_j rates (eq. 30) down
            grad = np.c_[-a * e[:, 0], -a * e[:, 1], a * (e * m).sum(1)].sum(0)
            v = -50.0 * grad / (np.linalg.norm(grad) + 1e-12)
        zeta = np.r_[v, rng.normal(size=3)]
        th_rate = (
            g.gamma_theta
            * a
            * (e[:, 0] * (-v[0] + m[:, 0] * v[2]) + e[:, 1] * (-v[1] + m[:, 1] * v[2]))
        )
        raw_theta_min = min(raw_theta_min, float((law.theta_hat + dt * th_rate).min()))
        raw_d_min = min(raw_d_min, law.d_star_hat + dt * g.gamma_d * float(sig.x_d @ (sig.R @ v)))
        law.compute(px, zeta, dt)
        assert np.all(law.theta_hat >= g.theta_min) and law.d_star_hat >= g.d_min
        seen_theta_min = min(seen_theta_min, float(law.theta_hat.min()))
        seen_d_min = min(seen_d_min, law.d_star_hat)
    # the excitation was strong enough: unprojected steps would have gone negative
    assert raw_theta_min < 0 and raw_d_min < 0
    assert seen_theta_min == pytest.approx(g.theta_min) and seen_d_min == pytest.approx(g.d_min)


def test_laws_validate_input():
    from visforce_bringup.servo_bench import scene

    laws, px, Z = scene()
    for law in laws:
        with pytest.raises(ValueError, match="pixels must have shape"):
            law.compute(px[:3], np.zeros(6), 1e-3, depths=Z)
        with pytest.raises(ValueError, match="dt must be"):
            law.compute(px, np.zeros(6), 0.0, depths=Z)
        a = law.compute(px, np.zeros(6), 1e-3, depths=Z)
        assert a.shape == (6,) and np.all(np.isfinite(a))
