"""Unit tests of the servo session's point selection (no ROS): ``use_ids`` for the summing
laws (IBVS, SIPVS), the homography fitted to every tracked goal point
(``homography_all_points``, ``point_alpha``), and ServoConfig's checks of ``use_ids``."""

from __future__ import annotations

import numpy as np
import pytest

from visforce_bringup.camera_sim import Camera
from visforce_control.servo.geometry import matrix_from_rotvec, rotvec_from_matrix
from visforce_control.servo.homography import HomographyError, estimate_homography, point_alpha
from visforce_control.servo.session import SUMMING, ServoConfig, ServoSession

A = np.array([[400.0, 0.0, 319.5], [0.0, 400.0, 239.5], [0.0, 0.0, 1.0]])
GRID = np.linspace(-0.06, 0.06, 4)
P = np.array([[x, y, 0.6] for x in GRID for y in GRID])  # 16 points, d* = 0.6 m, ids 0..15
IDS = list(range(16))
CAM = Camera(A.copy())
PX_GOAL = CAM.project(P)[0]
#: the current camera in the goal frame (p_goal = R p_current + t)
R_NOW = matrix_from_rotvec(np.array([0.05, -0.08, 0.1]))
T_NOW = np.array([0.03, -0.02, -0.05])
GAINS = {
    "sipvs": dict(k=0.1, k_v=0.0, gamma_d=5.0),
    "pbvs": dict(k=1.0, k_v=0.5),
    "vs25d": dict(k=1.0, k_v=0.5),
    "ibvs": dict(k=1.0, k_v=0.5),
}
USE = (12, 0, 15, 6)  # deliberately unsorted; no 3 of them collinear


def _view(R=R_NOW, t=T_NOW):
    """(pixels (16, 2), depths {id: z}) of the target seen from the camera at (R, t)."""
    px, _, Z = CAM.project((P - t) @ R)
    return px, dict(enumerate(Z))


def _session(method: str, goal_ids=IDS, **cfg) -> ServoSession:
    s = ServoSession(ServoConfig(method=method, **GAINS[method], **cfg), A)
    s.set_goal(goal_ids, PX_GOAL[list(goal_ids)])
    return s


# ------------------------------------------------------------------------------- use_ids
@pytest.mark.unit
@pytest.mark.parametrize("method", ["ibvs", "sipvs"])
def test_summing_laws_use_only_the_use_ids(method: str) -> None:
    assert method in SUMMING
    s = _session(method, use_ids=USE)
    px, z = _view()
    out = s.step(0.0, IDS, px, np.ones(16, bool), np.zeros(6), depths=z)
    assert out.active, out.reason
    assert out.point_ids == sorted(USE)
    assert out.e_i.shape == (2 * len(USE),)
    assert out.theta_hat.shape == (len(USE),)  # adaptive IBVS and SIPVS: one per point


@pytest.mark.unit
@pytest.mark.parametrize("method", ["pbvs", "vs25d"])
def test_homography_laws_ignore_use_ids(method: str) -> None:
    assert method not in SUMMING
    s = _session(method, use_ids=USE)
    px, z = _view()
    out = s.step(0.0, IDS, px, np.ones(16, bool), np.zeros(6), depths=z)
    assert out.active, out.reason
    assert out.point_ids == IDS
    assert out.e_i.shape == (32,)


@pytest.mark.unit
@pytest.mark.parametrize(
    ("method", "cfg"),
    [("ibvs", dict(ibvs_depth="true")), ("sipvs", dict(homography_all_points=False))],
)
def test_use_ids_law_is_the_law_taught_on_those_points(method: str, cfg: dict) -> None:
    """With use_ids the commanded twist is the one of a session taught only those points
    (over a few frames, the commanded twist fed back as the measured one)."""
    a = _session(method, use_ids=USE, **cfg)
    sub = sorted(USE)
    b = _session(method, goal_ids=sub, **cfg)
    zeta_a = zeta_b = np.zeros(6)
    for k in range(4):
        px, z = _view(t=T_NOW * (1.0 - 0.05 * k))
        oa = a.step(0.033 * k, IDS, px, np.ones(16, bool), zeta_a, depths=z)
        ob = b.step(0.033 * k, sub, px[sub], np.ones(4, bool), zeta_b, depths=z)
        assert oa.active and ob.active, (oa.reason, ob.reason)
        assert oa.point_ids == ob.point_ids == sub
        assert np.linalg.norm(oa.twist) > 1e-4  # a real command, not a zero one
        np.testing.assert_allclose(oa.twist, ob.twist, rtol=0, atol=1e-12)
        zeta_a, zeta_b = oa.twist, ob.twist


@pytest.mark.unit
def test_losing_a_use_ids_point_holds_sipvs_and_it_resumes() -> None:
    """One of the four use_ids points lost: inactive (zero twist) with the count in the
    reason although 15 goal points are tracked; back: active again on the four. A lost point
    outside use_ids changes nothing."""
    s = _session("sipvs", use_ids=USE)
    px, _ = _view()
    ok = np.ones(16, bool)
    out = s.step(0.0, IDS, px, ok, np.zeros(6))
    assert out.active and out.point_ids == sorted(USE)
    other = ok.copy()
    other[3] = False  # not in use_ids
    out = s.step(0.033, IDS, px, other, out.twist)
    assert out.active and out.point_ids == sorted(USE)
    lost = ok.copy()
    lost[6] = False
    held = s.step(0.066, IDS, px, lost, out.twist)
    assert not held.active
    assert "3 of the goal's 4 points tracked" in held.reason
    assert "at least 4 needed" in held.reason
    np.testing.assert_array_equal(held.twist, np.zeros(6))
    assert held.point_ids == [0, 12, 15]
    back = s.step(0.1, IDS, px, ok, np.zeros(6))
    assert back.active and back.point_ids == sorted(USE)


# --------------------------------------------------------------------------- point_alpha
def _tilted_scene():
    """16 goal points of a tilted plane (not facing the goal camera), seen from a moved
    camera: goal pixels, current pixels, true alpha_j = z_j*/z_j."""
    rng = np.random.default_rng(5)
    n = np.array([0.2, -0.3, 1.0])
    n /= np.linalg.norm(n)
    u = np.cross(n, [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    ab = rng.uniform(-0.1, 0.1, (16, 2))
    Ps = np.array([0.0, 0.0, 0.7]) + ab[:, :1] * u + ab[:, 1:] * v  # the plane n^T P* = 0.7 n_z
    p_star = CAM.project(Ps)[0]
    Pc = (Ps - T_NOW) @ R_NOW
    p = CAM.project(Pc)[0]
    return Ps, p_star, p, Ps[:, 2] / Pc[:, 2]


@pytest.mark.unit
@pytest.mark.parametrize("subset", [[1, 6, 11, 12], [0, 2, 3, 7, 9, 14], list(range(16))])
def test_point_alpha_from_a_superset_homography_equals_the_direct_fit(subset) -> None:
    _, p_star, p, alpha_true = _tilted_scene()
    h_all = estimate_homography(p_star, p, A)
    direct = estimate_homography(p_star[subset], p[subset], A).alpha
    from_all = point_alpha(h_all, p_star[subset], A)
    np.testing.assert_allclose(from_all, direct, rtol=1e-9)
    np.testing.assert_allclose(from_all, alpha_true[subset], rtol=1e-9)
    assert np.ptp(alpha_true[subset]) > 0.01  # the alphas do differ between points


@pytest.mark.unit
def test_point_alpha_of_collinear_points_from_a_superset_homography() -> None:
    """alpha_j only needs H, not a homography of the points themselves: any points of the
    plane, collinear or not, have one (here the grid's diagonal, ids 0, 5, 10, 15)."""
    px, z = _view()
    h_all = estimate_homography(PX_GOAL, px, A)
    diag = [0, 5, 10, 15]
    np.testing.assert_allclose(
        point_alpha(h_all, PX_GOAL[diag], A), 0.6 / np.array([z[i] for i in diag]), rtol=1e-9
    )


@pytest.mark.unit
def test_point_alpha_rejects_a_point_behind_the_current_camera() -> None:
    """A goal point of the same plane that the current camera (rotated 60 deg) has behind
    it: its alpha would be negative."""
    R = matrix_from_rotvec(np.array([0.0, np.radians(60.0), 0.0]))
    t = np.array([0.01, 0.0, 0.02])
    Pc = (P - t) @ R
    assert np.all(Pc[:, 2] > 0)
    h = estimate_homography(PX_GOAL, CAM.project(Pc)[0], A)
    far = np.array([[-1.0, 0.0, 0.6], [-1.2, 0.1, 0.6], [-1.0, 0.2, 0.6], [-1.3, -0.1, 0.6]])
    assert np.all(((far - t) @ R)[:, 2] < 0)  # behind the current camera
    with pytest.raises(HomographyError, match="behind the camera"):
        point_alpha(h, CAM.project(far)[0], A)


# ---------------------------------------------------------------- homography_all_points
def _truth(R=R_NOW, t=T_NOW) -> np.ndarray:
    return np.concatenate([t / 0.6, rotvec_from_matrix(R)])  # (x / d*, u phi)


@pytest.mark.unit
@pytest.mark.parametrize("all_points", [True, False])
def test_session_pose_error_is_exact_without_noise(all_points: bool) -> None:
    s = _session("sipvs", use_ids=(5, 6, 9, 10), homography_all_points=all_points)
    px, _ = _view()
    out = s.step(0.0, IDS, px, np.ones(16, bool), np.zeros(6))
    assert out.active, out.reason
    np.testing.assert_allclose(out.e_p, _truth(), rtol=0, atol=1e-9)


@pytest.mark.unit
@pytest.mark.parametrize("method", ["sipvs", "ibvs"])
def test_all_points_homography_drives_the_same_law_without_noise(method: str) -> None:
    """Noise-free, the homography of all 16 points is that of the 4 use_ids points, so the
    law on them (alpha_j of *its* points, eq. 9, in L_hat) commands the same twist."""
    a = _session(method, use_ids=USE, homography_all_points=True)
    b = _session(method, use_ids=USE, homography_all_points=False)
    zeta = np.zeros(6)
    for k in range(3):
        px, _ = _view(t=T_NOW * (1.0 - 0.05 * k))
        oa = a.step(0.033 * k, IDS, px, np.ones(16, bool), zeta)
        ob = b.step(0.033 * k, IDS, px, np.ones(16, bool), zeta)
        assert oa.active and ob.active, (oa.reason, ob.reason)
        assert np.linalg.norm(ob.twist) > 1e-4
        np.testing.assert_allclose(oa.twist, ob.twist, rtol=1e-7, atol=1e-10)
        np.testing.assert_allclose(oa.theta_hat, ob.theta_hat, rtol=1e-7)
        zeta = ob.twist


@pytest.mark.unit
def test_homography_from_all_points_is_closer_to_the_truth_under_noise() -> None:
    """0.5 px noise, SIPVS on the 4 inner points (a 27 px square): the pose error e_p from
    the homography of all 16 tracked points is on average several times closer to the truth
    than from the 4 (fixed seed; 60 frames)."""
    px, _ = _view()
    err = {}
    for all_points in (True, False):
        s = _session("sipvs", use_ids=(5, 6, 9, 10), homography_all_points=all_points)
        rng = np.random.default_rng(3)
        e = []
        for k in range(60):
            noisy = px + rng.normal(0.0, 0.5, px.shape)
            out = s.step(0.033 * k, IDS, noisy, np.ones(16, bool), np.zeros(6))
            assert out.active, out.reason
            assert out.point_ids == [5, 6, 9, 10]
            e.append(np.linalg.norm(out.e_p - _truth()))
        err[all_points] = float(np.mean(e))
    assert err[True] < 0.3 * err[False], err


# --------------------------------------------------------------------------- validation
@pytest.mark.unit
@pytest.mark.parametrize(
    ("use_ids", "match"),
    [
        ((-1, 1, 2, 3), "point ids >= 0"),
        ((True, 2, 3, 4, 5), "point ids >= 0"),  # a bool is no id (5 distinct values)
        ((0, 1, 2, 3.0), "point ids >= 0"),
        ([0, 1, 2, 3], "not a tuple"),
        ((0, 1, 2), "3 points, fewer than min_points = 4"),
        ((0, 1, 2, 2), "3 points, fewer than min_points = 4"),  # 3 distinct ids
    ],
)
def test_config_rejects_bad_use_ids(use_ids, match: str) -> None:
    cfg = ServoConfig(use_ids=use_ids)
    with pytest.raises(ValueError, match=f"use_ids: .*{match}"):
        cfg.validate()
    with pytest.raises(ValueError, match="use_ids"):
        ServoSession(cfg, A)


@pytest.mark.unit
def test_config_accepts_good_use_ids() -> None:
    ServoConfig(use_ids=()).validate()
    ServoConfig(use_ids=(3, 1, 2, 0)).validate()
    ServoConfig(use_ids=(0, 1, 2, 3, 4), min_points=5).validate()
    with pytest.raises(ValueError, match="fewer than min_points = 5"):
        ServoConfig(use_ids=(0, 1, 2, 3, 3), min_points=5).validate()
