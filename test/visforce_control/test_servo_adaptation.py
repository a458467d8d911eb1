"""The adaptive laws of SIPVS (Gans et al., eqs. 30 and 31) pinned where d* != 1 and the
rotation is large, so that a flipped sign or R_vc = I in them shows; and every law converges
on a free-flying camera from the paper's experiment pose error (section 6)."""

from __future__ import annotations

import numpy as np
import pytest

from visforce_bringup.camera_sim import Camera, Target, run
from visforce_control.servo import IBVS, PBVS, SIPVS, VS25D, Gains

pytestmark = pytest.mark.unit
A = np.array([[400.0, 0.0, 320.0], [0.0, 410.0, 240.0], [0.0, 0.0, 1.0]])
E6 = np.array([-0.125, -0.10, -0.05, 0.5749 / 2, 0.0859 / 2, 1.0954 / 2])  # half of section 6


def _tilted_target(d: float = 0.6) -> Target:
    """Four points on a plane tilted 20 deg, about d from the goal camera (d* != 1)."""
    h = 0.08
    c, s = np.cos(np.radians(20)), np.sin(np.radians(20))
    pts = np.array([[-h, -h, 0.0], [h, -h, 0.0], [h, h, 0.0], [-h, h, 0.0]])
    R = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    return Target(pts @ R.T + np.array([0.03, -0.02, d]))


def test_sipvs_lyapunov_does_not_increase_with_d_star_06_and_a_large_rotation() -> None:
    cam, tg = Camera(A.copy()), _tilted_target()
    assert abs(tg.d_star - 1.0) > 0.3
    ps = cam.project(tg.points)[0]
    g = Gains(k=0.5, k_xi=4.0, k_v=0.4, gamma_theta=3.0, gamma_d=3.0)
    law = SIPVS(ps, A, g, theta0=np.full(4, 3.0), d_star0=0.3, n_star_hint=tg.normal)
    e0 = np.array([0.05, -0.04, -0.05, 0.2, -0.15, 0.9])
    r = run(law, tg, cam, e0, duration=2.0, dt=1e-3, exact_rates=True, record_every=1)
    assert r.failure is None
    dV = np.diff(r.V)
    assert r.V[-1] < 0.8 * r.V[0], "the run must move"
    assert dV.max() <= 1e-9 * r.V[0], f"V rose by {dV.max():.3g} (V0 {r.V[0]:.3g})"


@pytest.mark.parametrize(
    "law",
    ["pbvs", "ibvs_true", "ibvs_adaptive", "vs25d", "sipvs"],
)
def test_every_law_converges_from_the_experiment_pose_error(law: str) -> None:
    cam = Camera(A.copy())
    h = 0.08
    tg = Target(np.array([[-h, -h, 0.6], [h, -h, 0.6], [h, h, 0.6], [-h, h, 0.6]]))
    ps = cam.project(tg.points)[0]
    n = tg.normal
    if law == "pbvs":
        lw = PBVS(ps, A, Gains(k=1.0, k_xi=5.0, k_v=0.5), d_star=tg.d_star, n_star_hint=n)
    elif law == "ibvs_true":
        lw = IBVS(ps, A, Gains(k=1.0, k_xi=5.0, k_v=0.5), depth="true")
    elif law == "ibvs_adaptive":
        lw = IBVS(ps, A, Gains(k=1.0, k_xi=5.0, k_v=0.5, gamma_theta=1.0), depth="adaptive",
                  theta0=np.full(4, 1.0), n_star_hint=n)  # fmt: skip
    elif law == "vs25d":
        lw = VS25D(ps, A, Gains(k=1.0, k_xi=5.0, k_v=0.5), z_ref_star=0.6, n_star_hint=n)
    else:
        g = Gains(k=0.6, k_xi=5.0, k_v=0.8, gamma_theta=1.0, gamma_d=1.0)
        lw = SIPVS(ps, A, g, theta0=np.full(4, 1.0), d_star0=0.3, n_star_hint=n)
    r = run(lw, tg, cam, E6, duration=15.0, dt=2e-3, record_every=50)
    assert r.failure is None, r.failure
    assert r.e_i_px[-1] < 0.5, (law, r.e_i_px[-1])
    assert np.linalg.norm(r.e_p[-1, :3]) < 1e-3 and np.degrees(np.linalg.norm(r.e_p[-1, 3:])) < 0.1


def _drive(law: SIPVS, tg: Target, cam: Camera, zeta: np.ndarray, e0: np.ndarray, T: float):
    """Move the camera open loop with the constant body twist zeta for T s, feeding the law
    the exact pixels at every step; returns the (x_d, e_i) at the start and the end."""
    from visforce_control.servo import integrate_body_twist, matrix_from_rotvec

    R, t = matrix_from_rotvec(e0[3:]), e0[:3].copy()
    dt = 1e-4
    first = last = None
    for _ in range(int(round(T / dt))):
        px = cam.project((tg.points - t) @ R)[0]
        law.compute(px, zeta, dt)
        sig = law.signals(px)
        rec = (sig.x_d.copy(), (sig.points - law.points_star).reshape(-1, 2))
        first = first or rec
        last = rec
        R, t, _ = integrate_body_twist(R, t, zeta, np.zeros(6), dt)
    return first, last


def test_eq_31_d_star_hat_integrates_the_squared_scaled_translation() -> None:
    """With x = d* x_d and x_dot = R v, eq. (31) gives d_hat*_dot = gamma x_d^T R v =
    gamma d*/2 d|x_d|^2/dt exactly: a flipped sign, R_vc = I or x instead of x_d breaks it."""
    cam, tg = Camera(A.copy()), _tilted_target(0.6)
    ps = cam.project(tg.points)[0]
    g = Gains(k=0.5, k_xi=4.0, k_v=0.4, gamma_theta=0.0, gamma_d=2.0)
    law = SIPVS(ps, A, g, theta0=np.full(4, 1.5), d_star0=5.0, n_star_hint=tg.normal)
    e0 = np.array([0.04, -0.03, -0.05, 0.3, -0.2, 0.9])  # a large rotation: R far from I
    zeta = np.array([0.05, -0.08, 0.06, 0.2, 0.1, -0.3])
    d0 = law.d_star_hat
    (xd0, _), (xd1, _) = _drive(law, tg, cam, zeta, e0, 0.5)
    expected = g.gamma_d * tg.d_star / 2.0 * (xd1 @ xd1 - xd0 @ xd0)
    assert abs(expected) > 1e-3, "the excitation must move the estimate"
    assert law.d_star_hat - d0 == pytest.approx(expected, rel=2e-3, abs=1e-6)


def test_eq_30_theta_hat_integrates_the_squared_image_error_under_translation() -> None:
    """Under pure translation the translational image motion of point j is alpha_j theta_j
    L_v v, so eq. (30) gives theta_hat_j_dot = Gamma / theta_j d(|e_j|^2 / 2)/dt: the true
    theta_j = 1/z_j* != 1 enters, and a flipped sign or a wrong alpha_j breaks the identity."""
    cam, tg = Camera(A.copy()), _tilted_target(0.6)
    ps = cam.project(tg.points)[0]
    g = Gains(k=0.5, k_xi=4.0, k_v=0.4, gamma_theta=2.0, gamma_d=0.0)
    law = SIPVS(ps, A, g, theta0=np.full(4, 5.0), d_star0=1.0, n_star_hint=tg.normal)
    th0 = law.theta_hat.copy()
    e0 = np.array([0.04, -0.03, -0.05, 0.0, 0.0, 0.0])
    zeta = np.array([-0.06, 0.05, 0.08, 0.0, 0.0, 0.0])
    (_, e_first), (_, e_last) = _drive(law, tg, cam, zeta, e0, 0.5)
    theta = tg.theta  # 1/z_j* of the goal
    expected = g.gamma_theta / theta * 0.5 * ((e_last**2).sum(axis=1) - (e_first**2).sum(axis=1))
    assert np.all(np.abs(expected) > 1e-4)
    np.testing.assert_allclose(law.theta_hat - th0, expected, rtol=5e-3, atol=1e-7)
