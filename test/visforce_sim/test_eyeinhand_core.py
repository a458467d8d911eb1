"""Unit tests of the eye-in-hand station core (visforce_sim.eyeinhand): the TX90 model against
the xacro and Pinocchio, the velocity interface, the ground truth against rendered ArUco
corners, the IK of the paper's two tasks, the process renderer."""

from __future__ import annotations

import math
import time

import mujoco
import numpy as np
import pytest

from visforce_sim.eyeinhand import (
    ACCELERATION_LIMITS,
    CAMERA_NAME,
    JOINT_NAMES,
    VELOCITY_LIMITS,
    EyeInHandConfig,
    EyeInHandStation,
    IKError,
    build_tx90_pinocchio_model,
    matrix_from_rotvec,
    rotvec_from_matrix,
)

pytestmark = pytest.mark.unit

#: Gans et al., section 5 (simulation) and section 6 (experiment): e_p = [x (m), u phi (rad)]
TASKS = {
    "section5": [0.12, -0.27, -0.16, 1.16, -0.54, -2.44],
    "section6": [-0.25, -0.20, -0.10, 0.5749, 0.0859, 1.0954],
}

# staubli_tx90_support/urdf/tx90_macro.xacro: link -> (mass, com, ixx ixy ixz iyy iyz izz)
XACRO_INERTIALS = {
    "base_link": (
        10.733459,
        (0.014288, 0.000001, 0.122264),
        (0.096590, -0.000005, -0.003803, 0.087591, -0.000001, 0.081632),
    ),
    "link_1": (
        16.934564,
        (0.019143, 0.024764, -0.064596),
        (0.222318, 0.016499, 0.023794, 0.208959, 0.031663, 0.157081),
    ),
    "link_2": (
        12.98711,
        (-0.000008, 0.221181, 0.173052),
        (0.425299, 0.000005, -0.000004, 0.452311, -0.002920, 0.054493),
    ),
    "link_3": (
        7.50151,
        (0.000002, 0.065008, 0.003572),
        (0.058902, 0.0, 0.000001, 0.056884, -0.003672, 0.034271),
    ),
    "link_4": (
        4.54015,
        (-0.002488, 0.049988, 0.296156),
        (0.043246, 0.000003, -0.000683, 0.038394, -0.000004, 0.014525),
    ),
    "link_5": (
        0.56876,
        (0.0, 0.049931, 0.222823),
        (0.001084, 0.0, 0.0, 0.001123, 0.000001, 0.000383),
    ),
    "link_6": (
        0.03098,
        (-0.000243, 0.05, -0.006293),
        (0.000012, 0.0, 0.0, 0.000011, 0.0, 0.000022),
    ),
}
# joint -> (origin xyz in the parent link, axis, lower deg, upper deg)
XACRO_JOINTS = {
    "joint_1": ((0, 0, 0.478), (0, 0, 1), -180.0, 180.0),
    "joint_2": ((0.050, 0, 0), (0, 1, 0), -130.0, 147.5),
    "joint_3": ((0, 0.050, 0.425), (0, 1, 0), -145.0, 145.0),
    "joint_4": ((0, 0, 0), (0, 0, 1), -270.0, 270.0),
    "joint_5": ((0, 0, 0.425), (0, 1, 0), -115.0, 140.0),
    "joint_6": ((0, 0, 0.100), (0, 0, 1), -270.0, 270.0),
}


@pytest.fixture(scope="module")
def station() -> EyeInHandStation:
    st = EyeInHandStation()
    yield st
    st.close()


def _random_q(st: EyeInHandStation, rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(st.q_min, st.q_max)


# ------------------------------------------------------------------------------ the model
def test_model_is_the_xacro(station: EyeInHandStation) -> None:
    """Masses, COMs, full inertias, joint origins, axes, ranges and velocity limits."""
    m = station.model
    for name, (mass, com, (ixx, ixy, ixz, iyy, iyz, izz)) in XACRO_INERTIALS.items():
        b = m.body(name).id
        assert m.body_mass[b] == pytest.approx(mass, abs=1e-12), name
        np.testing.assert_allclose(m.body_ipos[b], com, atol=1e-12, err_msg=name)
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, m.body_iquat[b])
        R = R.reshape(3, 3)
        inertia = R @ np.diag(m.body_inertia[b]) @ R.T
        want = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        np.testing.assert_allclose(inertia, want, atol=1e-10, err_msg=name)
    for i, (name, (xyz, axis, lo, hi)) in enumerate(XACRO_JOINTS.items()):
        assert JOINT_NAMES[i] == name and m.joint(i).name == name
        b = m.jnt_bodyid[i]
        np.testing.assert_allclose(m.body_pos[b], xyz, atol=1e-15)
        np.testing.assert_allclose(m.body_quat[b], [1, 0, 0, 0], atol=1e-15)
        np.testing.assert_allclose(m.jnt_axis[i], axis, atol=1e-15)
        np.testing.assert_allclose(m.jnt_pos[i], 0.0, atol=1e-15)
        np.testing.assert_allclose(m.jnt_range[i], np.radians([lo, hi]), atol=1e-15)
    deg = [400, 400, 430, 540, 475, 760]
    np.testing.assert_allclose(VELOCITY_LIMITS, np.radians(deg), rtol=1e-15)
    np.testing.assert_allclose(station.v_max, VELOCITY_LIMITS)
    np.testing.assert_allclose(station.a_max, ACCELERATION_LIMITS)
    assert m.opt.timestep == station.cfg.dt == 0.001


def test_camera_frame_and_intrinsics(station: EyeInHandStation) -> None:
    """Optical frame = flange + 0.05 m along z, axes of the flange; the MuJoCo camera is it
    rotated 180 deg about x; K and CameraInfo; goal, d*, target points."""
    R_fc, p_fc = station.hand_eye()
    np.testing.assert_allclose(R_fc, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(p_fc, [0, 0, 0.05], atol=1e-15)
    m, d = station.model, mujoco.MjData(station.model)
    d.qpos[:] = np.random.default_rng(1).uniform(station.q_min, station.q_max)
    mujoco.mj_kinematics(m, d)
    mujoco.mj_camlight(m, d)
    R_wc, p_wc = station.camera_pose(d.qpos)
    cid = m.camera(CAMERA_NAME).id
    np.testing.assert_allclose(d.cam_xpos[cid], p_wc, atol=1e-14)
    np.testing.assert_allclose(
        d.cam_xmat[cid].reshape(3, 3), R_wc @ np.diag([1.0, -1.0, -1.0]), atol=1e-14
    )
    assert m.cam_fovy[cid] == pytest.approx(2 * math.degrees(math.atan(240 / 400)), abs=1e-12)
    info = station.camera_info
    assert info["width"] == 640 and info["height"] == 480 and info["d"] == [0.0] * 5
    np.testing.assert_allclose(info["k"], [400, 0, 319.5, 0, 400, 239.5, 0, 0, 1])
    # goal: straight down, d* = 0.6 m along its axis, default q at the goal
    R_wg, p_wg = station.goal_pose()
    np.testing.assert_allclose(R_wg[:, 2], [0, 0, -1], atol=1e-15)
    assert station.d_star == pytest.approx(0.6, abs=1e-12)
    ids, P = station.target_points()
    np.testing.assert_array_equal(ids, np.arange(16))
    np.testing.assert_allclose((P - p_wg) @ R_wg[:, 2], 0.6, atol=1e-12)  # plane at depth d*
    st = EyeInHandStation()
    g = st.ground_truth()
    assert np.abs(g.pose_error).max() < 1e-12  # the default initial_q is the goal
    np.testing.assert_allclose(st.goal_configuration(), st.cfg.initial_q, atol=1e-9)
    assert g.in_view.all()
    # each marker is a square of the layout's side, corners clockwise as printed
    for mk in range(4):
        c = P[4 * mk : 4 * mk + 4]
        sides = np.linalg.norm(np.roll(c, -1, axis=0) - c, axis=1)
        np.testing.assert_allclose(sides, st.layout.marker_side, atol=1e-12)


def test_mujoco_and_pinocchio_agree(station: EyeInHandStation) -> None:
    """Forward kinematics and 6-D Jacobians of the flange and the optical frame, 1e-9."""
    import pinocchio as pin

    pm = build_tx90_pinocchio_model(station.cfg)
    pd = pm.createData()
    np.testing.assert_allclose(pm.gravity.linear, [0, 0, -9.81])
    np.testing.assert_allclose(pm.lowerPositionLimit, station.q_min, atol=1e-15)
    np.testing.assert_allclose(pm.upperPositionLimit, station.q_max, atol=1e-15)
    m = station.model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(7)
    jacp, jacr = np.zeros((3, 6)), np.zeros((3, 6))
    for _ in range(20):
        q = _random_q(station, rng)
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        pin.framesForwardKinematics(pm, pd, q)
        pin.computeJointJacobians(pm, pd, q)
        for site in ("flange", "camera_optical"):
            sid = m.site(site).id
            fid = pm.getFrameId(site)
            oMf = pd.oMf[fid]
            np.testing.assert_allclose(oMf.translation, d.site_xpos[sid], atol=1e-9)
            np.testing.assert_allclose(oMf.rotation, d.site_xmat[sid].reshape(3, 3), atol=1e-9)
            mujoco.mj_jacSite(m, d, jacp, jacr, sid)
            J = pin.getFrameJacobian(pm, pd, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            np.testing.assert_allclose(J, np.vstack([jacp, jacr]), atol=1e-9)


# ------------------------------------------------------------------------------ the drive
def test_velocity_beyond_the_limit_is_clipped() -> None:
    st = EyeInHandStation(EyeInHandConfig.from_dict({"acceleration_limits": [1000.0] * 6}))
    sign = np.array([1, -1, 1, -1, -1, 1])
    for _ in range(15):  # 9.4 rad/s at 1000 rad/s^2: 10 steps
        st.step(sign * 100.0)
    g = st.ground_truth()
    np.testing.assert_allclose(g.qd_ref, sign * st.v_max, rtol=1e-12)
    np.testing.assert_allclose(g.q_dot, sign * st.v_max, rtol=1e-9)
    assert not g.at_joint_limit.any()


def test_acceleration_limit_shapes_a_step(station: EyeInHandStation) -> None:
    st = station
    st.reset()
    q0 = st.joint_state()[0]
    cmd = np.array([1.0, -1.0, 0.5, 2.0, -2.0, 3.0])
    a, dt = st.a_max, st.cfg.dt
    qd_prev = np.zeros(6)
    for k in range(1, 401):
        st.step(cmd)
        q, qd = st.joint_state()
        want = np.sign(cmd) * np.minimum(np.abs(cmd), a * dt * k)  # ramp at 10 rad/s^2
        np.testing.assert_allclose(qd, want, atol=1e-9)
        assert np.all(np.abs(qd - qd_prev) <= a * dt + 1e-9)
        qd_prev = qd
    # the position is the integral of the ramp (semi-implicit Euler: sum of the velocities)
    n_ramp = np.abs(cmd) / (a * dt)
    k = 400
    dist = a * dt * dt * n_ramp * (n_ramp + 1) / 2 + np.abs(cmd) * dt * (k - n_ramp)
    np.testing.assert_allclose(q - q0, np.sign(cmd) * dist, atol=1e-9)
    # a step back to zero is shaped the same way
    st.step(np.zeros(6))
    np.testing.assert_allclose(st.joint_state()[1], cmd - np.sign(cmd) * a * dt, atol=1e-9)
    st.reset()


def test_joint_commanded_into_its_range_end_stops_there_and_stays(
    station: EyeInHandStation,
) -> None:
    st = station
    st.reset()
    dt = st.cfg.dt
    cmd = np.zeros(6)
    cmd[4] = 4.0  # joint 5 from 69.6 deg towards its +140 deg end
    v_prev, reached = 0.0, None
    for k in range(1500):
        st.step(cmd)
        g = st.ground_truth()
        assert abs(g.qd_ref[4] - v_prev) <= st.a_max[4] * dt * (1 + 1e-9)  # braking obeys a
        v_prev = g.qd_ref[4]
        assert g.q[4] <= st.q_max[4] + 1e-9
        if reached is None and g.at_joint_limit[4]:
            reached = k
    assert reached is not None and reached < 1000
    g = st.ground_truth()
    assert g.q[4] == pytest.approx(st.q_max[4], abs=1e-9)
    np.testing.assert_array_equal(g.at_joint_limit, [False, False, False, False, True, False])
    assert abs(g.q_dot[4]) < 1e-9
    # the stop holds: 0.5 s more commanding into it at the velocity limit
    cmd[4] = 100.0
    for _ in range(500):
        st.step(cmd)
        q, qd = st.joint_state()
        assert st.q_max[4] - 1e-6 <= q[4] <= st.q_max[4] + 1e-9
    assert st.ground_truth().at_joint_limit[4]
    # and it leaves the limit when told to
    cmd[4] = -1.0
    for _ in range(200):
        st.step(cmd)
    assert not st.ground_truth().at_joint_limit[4]
    st.reset()


@pytest.mark.parametrize(
    "cmd, words",
    [
        ([0.0, 0.0, math.nan, 0.0, 0.0, 0.0], "finite"),
        ([0.0, 0.0, 0.0, math.inf, 0.0, 0.0], "finite"),
        ([0.0] * 5, "6 joint velocities"),
        ([0.0] * 7, "6 joint velocities"),
        (np.zeros((2, 6)), "6 joint velocities"),
        ("fast", "qd_cmd"),
    ],
)
def test_bad_commands_raise(station: EyeInHandStation, cmd, words: str) -> None:
    station.reset()
    with pytest.raises(ValueError, match=words):
        station.step(cmd)
    assert station.k == 0  # nothing happened


def test_config_from_dict_names_the_field() -> None:
    cfg = EyeInHandConfig.from_dict(
        {"target.size": 0.3, "target.marker_size": 0.1, "camera": {"focal_px": 500}, "dt": 0.002}
    )
    assert cfg.target.size == 0.3 and cfg.camera.focal_px == 500.0 and cfg.dt == 0.002
    assert EyeInHandConfig.from_dict(cfg.to_dict()) == cfg
    for bad, words in (
        ({"nope": 1}, "unknown key 'nope'"),
        ({"target.nope": 1}, "target.nope"),
        ({"initial_q": [0.0] * 5}, "initial_q must have 6"),
        ({"velocity_limits": [0.0] * 6}, "velocity_limits"),
        ({"acceleration_limits": [-1.0] * 6}, "acceleration_limits"),
        ({"target.marker_size": 0.5}, "target.marker_size"),
        ({"camera.width": 10}, "camera.width"),
        ({"goal_position": [0.45, 0.0, -0.5]}, "goal_position"),
        ({"render": 1}, "render must be a bool"),
    ):
        with pytest.raises(ValueError, match=words):
            EyeInHandConfig.from_dict(bad)
    with pytest.raises(ValueError, match="outside the joint ranges"):
        EyeInHandStation().reset([4.0, 0, 0, 0, 0, 0])


# ------------------------------------------------------------------------------ kinematics
def test_rotvec_round_trip() -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        r = rng.normal(size=3)
        r *= rng.uniform(0.0, math.pi - 1e-3) / np.linalg.norm(r)
        np.testing.assert_allclose(rotvec_from_matrix(matrix_from_rotvec(r)), r, atol=1e-12)


@pytest.mark.parametrize("task", list(TASKS))
def test_ik_reaches_the_paper_tasks_with_the_target_in_view(
    station: EyeInHandStation, task: str
) -> None:
    e_p = np.array(TASKS[task])
    t0 = time.perf_counter()
    q = station.ik_from_error(e_p)
    dt_ik = time.perf_counter() - t0
    assert np.all(q >= station.q_min) and np.all(q <= station.q_max)
    station.reset(q)
    g = station.ground_truth()
    np.testing.assert_allclose(g.pose_error, e_p, atol=1e-9)
    # the convention: p_goal = R p_current + t, checked on the target's points
    R, t = g.camera_in_goal
    R_wg, p_wg = station.goal_pose()
    R_wc, p_wc = station.camera_pose()
    P_w = station.target_points()[1]
    P_c, P_g = (P_w - p_wc) @ R_wc, (P_w - p_wg) @ R_wg
    np.testing.assert_allclose(P_c @ R.T + t, P_g, atol=1e-12)
    np.testing.assert_allclose(g.depths, P_c[:, 2], atol=1e-15)
    assert g.in_view.sum() == 16, f"{task}: {g.in_view.sum()} of 16 points in view"
    margin = np.degrees(np.minimum(q - station.q_min, station.q_max - q)).min()
    qd = np.degrees(q).round(1)
    print(f"{task}: q = {qd} deg, {margin:.1f} deg from a range end, ik {dt_ik:.3f} s")
    station.reset()


def test_ik_raises_for_an_unreachable_pose(station: EyeInHandStation) -> None:
    R, p = station.goal_pose()
    with pytest.raises(IKError):
        station.ik(R, p + [1.5, 0.0, 0.0], q_seed=station.cfg.initial_q)


# ------------------------------------------------------------------------------ rendering
def _detect(img: np.ndarray) -> dict[int, np.ndarray]:
    import cv2

    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    detector = cv2.aruco.ArucoDetector(dictionary, params)
    corners, ids, _ = detector.detectMarkers(cv2.cvtColor(img, cv2.COLOR_RGB2GRAY))
    if ids is None:
        return {}
    return {int(i): c.reshape(4, 2) for i, c in zip(ids.ravel(), corners, strict=True)}


@pytest.mark.timeout(60)
def test_true_pixels_match_the_rendered_aruco_corners(station: EyeInHandStation) -> None:
    """At the goal and at both tasks' starts: camera convention, texture layout, id order."""
    worst, times = 0.0, []
    for e_p in ([0.0] * 6, TASKS["section5"], TASKS["section6"]):
        q = station.ik_from_error(e_p)
        station.reset(q)
        g = station.ground_truth()
        img = station.render()
        t0 = time.perf_counter()
        img = station.render()
        times.append(time.perf_counter() - t0)
        assert img.shape == (480, 640, 3) and img.dtype == np.uint8
        found = _detect(img)
        assert sorted(found) == [0, 1, 2, 3], f"e_p {e_p}: markers {sorted(found)}"
        for mk, c in found.items():
            err = np.linalg.norm(c - g.pixels[4 * mk : 4 * mk + 4], axis=1)
            worst = max(worst, float(err.max()))
    print(f"worst corner error {worst:.3f} px; render {1e3 * np.median(times):.1f} ms/frame")
    assert worst < 0.5
    station.reset()


@pytest.mark.timeout(60)
def test_process_renderer_builds_the_eyeinhand_station(station: EyeInHandStation) -> None:
    from visforce_sim.render_process import ProcessRenderer

    with pytest.raises(ValueError, match="unknown station"):
        ProcessRenderer(station.cfg.to_dict(), station="nope")
    r = ProcessRenderer(station.cfg.to_dict(), station="eyeinhand")
    try:
        q = station.ik_from_error(TASKS["section6"])
        frame = r.submit(q).result(timeout=10.0)
        assert frame.shape == (480, 640, 3)
        local = station.render(q)
        assert np.abs(frame.astype(int) - local.astype(int)).mean() < 0.5
        assert sorted(_detect(frame)) == [0, 1, 2, 3]
    finally:
        r.close()
    with pytest.raises(RuntimeError, match="failed to start"):
        ProcessRenderer({"dt": -1.0}, station="eyeinhand")
