"""Unit tests of the ROS-free simulator core (visforce_sim): model, camera, plant, sensors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from visforce_models.camera import CameraParams, project
from visforce_models.model import build_pinocchio_model, model_path
from visforce_sim.camera import CameraRenderer
from visforce_sim.contact_check import slide
from visforce_sim.lugre import LuGre, LuGreParams
from visforce_sim.sensors import JR3, Encoders, JR3Params
from visforce_sim.station import ContactParams, Station, StationConfig
from visforce_sim.watchdog import Watchdog, WatchdogConfig, WatchdogState

pytestmark = pytest.mark.unit

L1, L2 = 0.4, 0.3


def ik(x: float, y: float, elbow: float = 1.0) -> np.ndarray:
    """Joint angles putting the tip centre at base-frame (x, y); elbow sign of q2."""
    c2 = (x * x + y * y - L1 * L1 - L2 * L2) / (2 * L1 * L2)
    q2 = elbow * math.acos(max(-1.0, min(1.0, c2)))
    q1 = math.atan2(y, x) - math.atan2(L2 * math.sin(q2), L1 + L2 * math.cos(q2))
    return np.array([q1, q2])


def quiet_config(**kw) -> StationConfig:
    """Noise, bias and LuGre off unless overridden."""
    d = {
        "jr3": {"noise_enabled": False, "bias_enabled": False},
        "lugre": {"enabled": False},
    }
    d.update(kw)
    return StationConfig.from_dict(d)


@pytest.fixture(scope="module")
def station() -> Station:
    return Station()


# ------------------------------------------------------------------------------ camera, eq. 7
def test_eq7_numbers_and_wall_line(station: Station) -> None:
    p = CameraParams()
    assert p.alpha_h == pytest.approx(-478.374)
    np.testing.assert_allclose(p.beta_s, [355.132358, 143.057882], atol=1e-6)
    # u = 478.374 y_b + 355.13, v = -478.374 x_b + 143.06
    for xb, yb in [(0.0, 0.0), (0.1, -0.2), (-0.3, 0.25)]:
        u, v = project(p, np.array([xb, yb]))
        assert u == pytest.approx(478.374 * yb + 355.132358, abs=1e-9)
        assert v == pytest.approx(-478.374 * xb + 143.057882, abs=1e-9)
    w = station.wall
    assert w.x_w == pytest.approx((143.057882 - 136.0) / 478.374, abs=1e-9)
    np.testing.assert_allclose(w.normal, [1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(w.tangent, [0.0, 1.0], atol=1e-12)
    # a tip centre on the contact line sits on the image line v = 136 px
    q = ik(w.x_w, -0.19)
    assert station.marker_pixel(q)[1] == pytest.approx(136.0, abs=1e-9)
    # the wall face in the model is at x_w - r_tip
    m = station.model
    g = m.geom("wall").id
    face_x = m.geom_pos[g, 0] + m.geom_size[g, 0]
    assert face_x == pytest.approx(w.x_w - w.r_tip, abs=1e-12)


def test_marker_pixel_equals_pinhole_projection(station: Station) -> None:
    """Over 25 poses the eq. (7) pixel equals the MuJoCo camera's projection (< 1e-6 px)."""
    import mujoco

    rng = np.random.default_rng(3)
    m = station.model
    d = mujoco.MjData(m)
    mid = m.site("marker").id
    worst = 0.0
    for _ in range(25):
        q = rng.uniform([-2.9, -3.0], [2.9, 3.0])
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        px_eq7 = station.marker_pixel(q)
        px_pin = station.camera.project_world(d.site_xpos[mid])
        worst = max(worst, float(np.abs(px_eq7 - px_pin).max()))
    assert worst < 1e-6
    # the camera really is where the model says (pose written at load)
    cid = m.camera("overhead").id
    d.qpos[:] = 0
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.cam_xpos[cid], station.camera.pos, atol=1e-12)
    np.testing.assert_allclose(d.cam_xmat[cid].reshape(3, 3), station.camera.xmat, atol=1e-9)
    assert station.camera.distance == pytest.approx((240 / math.tan(math.radians(22.5))) / 478.374)


@pytest.mark.timeout(60)
def test_rendered_marker_centroid_within_half_pixel(station: Station) -> None:
    import time

    import cv2

    renderer = CameraRenderer(station)
    try:
        errs, times = [], []
        # poses across the task region (u 230..299 px on the wall) and elsewhere in view
        targets = [
            (0.09, -0.26),
            (0.0148, -0.262),
            (0.0148, -0.118),
            (0.05, -0.19),
            (0.2, 0.1),
            (-0.2, 0.3),
        ]
        for xb, yb in targets:
            q = ik(xb, yb)
            t0 = time.perf_counter()
            img = renderer.render(q)
            times.append(time.perf_counter() - t0)
            assert img.shape == (480, 640, 3) and img.dtype == np.uint8
            hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)
            mask = cv2.inRange(hsv, (0, 150, 120), (8, 255, 255)) | cv2.inRange(
                hsv, (172, 150, 120), (180, 255, 255)
            )
            mom = cv2.moments(mask, binaryImage=True)
            assert mom["m00"] > 5, f"marker not visible at {(xb, yb)}"
            c = np.array([mom["m10"] / mom["m00"], mom["m01"] / mom["m00"]])
            errs.append(float(np.linalg.norm(c - station.marker_pixel(q))))
        print(
            f"centroid error px: max {max(errs):.3f} mean {np.mean(errs):.3f}; "
            f"render ms (after first): {1e3 * np.median(times[1:]):.1f}"
        )
        assert max(errs) < 0.5
        info = renderer.camera_info
        assert info["width"] == 640 and info["height"] == 480
        assert info["k"][2] == pytest.approx(319.5) and info["k"][5] == pytest.approx(239.5)
    finally:
        renderer.close()


# ------------------------------------------------------------------------------ Pinocchio
def test_pinocchio_matches_mujoco(station: Station) -> None:
    import mujoco
    import pinocchio as pin

    pm = build_pinocchio_model(model_path())
    pd = pm.createData()
    m = station.model
    d = mujoco.MjData(m)
    fid = pm.getFrameId("tip", pin.FrameType.OP_FRAME)
    rng = np.random.default_rng(7)
    for q in [np.zeros(2), *rng.uniform([-2.9, -3.0], [2.9, 3.0], (8, 2))]:
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        M_mj = np.zeros((2, 2))
        mujoco.mj_fullM(m, d, M_mj)
        M_pin = pin.crba(pm, pd, q)
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
        np.testing.assert_allclose(M_pin, M_mj, atol=1e-9, rtol=0)
        pin.framesForwardKinematics(pm, pd, q)
        tip = station.tip_position(q)
        np.testing.assert_allclose(pd.oMf[fid].translation, tip, atol=1e-9)
        c1, s1, c12, s12 = math.cos(q[0]), math.sin(q[0]), math.cos(q.sum()), math.sin(q.sum())
        np.testing.assert_allclose(tip[:2], [L1 * c1 + L2 * c12, L1 * s1 + L2 * s12], atol=1e-12)
        J = station.tip_jacobian(q)
        J_ref = np.array([[-L1 * s1 - L2 * s12, -L2 * s12], [L1 * c1 + L2 * c12, L2 * c12]])
        np.testing.assert_allclose(J, J_ref, atol=1e-12)
        J_pin = pin.computeFrameJacobian(pm, pd, q, fid, pin.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(J_pin[:2], J_ref, atol=1e-12)
        # horizontal arm: no gravity torque
        assert np.abs(pin.computeGeneralizedGravity(pm, pd, q)).max() < 1e-12
    assert pm.gravity.linear[2] == pytest.approx(9.81)  # base z points down


# ------------------------------------------------------------------------------ contact
def _zero_jr3(st: Station, n: int = 50) -> np.ndarray:
    acc = np.zeros(6)
    for _ in range(n):
        st.step(np.zeros(2))
        f, t = st.wrench()
        acc += np.concatenate([f, t])
    return acc / n


def _normal_reading(st: Station, bias: np.ndarray) -> float:
    f, _ = st.wrench()
    f_b = st.sensor_rotation() @ (f - bias[:3])
    n = np.array([*st.wall.normal, 0.0])
    return float(-n @ f_b)  # push the probe exerts on the wall, along -n


@pytest.mark.timeout(60)
@pytest.mark.parametrize("lugre", [False, True])
def test_open_loop_push_reads_5N(lugre: bool) -> None:
    cfg = StationConfig.from_dict(
        {"jr3": {"noise_enabled": False, "bias_enabled": True}, "lugre": {"enabled": lugre}}
    )
    st = Station(cfg, seed=5)
    w = st.wall
    # 20 um from the wall: with LuGre on, a longer approach would leave the bristles preloaded
    # and joint friction would carry part of the open-loop push (physically right, but then
    # the wall sees less than 5 N)
    st.reset(q0=ik(w.x_w + 2e-5, -0.19))
    bias = _zero_jr3(st)  # JR3 zeroed at rest before contact (bias + probe weight)
    assert not st.ground_truth().in_contact
    n = np.array(w.normal)
    F_n = []
    for k in range(900):  # ramp the push 0 -> 5 N over 0.2 s, then hold
        F = -min(1.0, k / 200) * 5.0 * n
        q, _, _ = st.joint_state()
        st.step(st.tip_jacobian(q).T @ F)
        if k >= 800:
            F_n.append(_normal_reading(st, bias))
    gt = st.ground_truth()
    reading = float(np.mean(F_n))
    print(
        f"lugre={lugre}: JR3 normal {reading:.4f} N, true normal {gt.normal_force:.4f} N, "
        f"penetration {gt.penetration * 1e6:.1f} um"
    )
    assert gt.in_contact
    assert reading == pytest.approx(5.0, abs=0.2)
    assert reading == pytest.approx(gt.normal_force, abs=0.05)
    assert gt.normal_force == pytest.approx(5.0, abs=0.2)
    assert 0 < gt.penetration < 1e-4
    assert gt.marker_pixel[1] == pytest.approx(136.0, abs=0.05)
    assert gt.contact_force[0] == pytest.approx(gt.normal_force, rel=0.05)  # wall pushes +n


@pytest.mark.timeout(60)
def test_sliding_2cm_s_keeps_contact() -> None:
    st = Station(quiet_config(lugre={"enabled": True}), seed=1)
    w = st.wall
    n, t = np.array(w.normal), np.array(w.tangent)
    y0 = -0.24
    st.reset(q0=ik(w.x_w + 0.0005, y0))
    Kp, Kd, v_max, t_ramp = 3000.0, 150.0, 0.02, 0.3
    touched = None
    lost = 0
    s_ref, v_ref = y0, 0.0
    v_meas = []
    for k in range(1800):
        time_s = k * 1e-3
        F_push = min(1.0, k / 200) * 5.0
        if time_s > 0.4:  # ramp the sliding speed up (a velocity step throws the tip off)
            v_ref = v_max * min(1.0, (time_s - 0.4) / t_ramp)
            s_ref += v_ref * 1e-3
        gt = st.ground_truth()
        J = st.tip_jacobian(gt.q)
        xd = J @ gt.q_dot
        F = -F_push * n + t * (Kp * (s_ref - t @ gt.tip[:2]) + Kd * (v_ref - t @ xd))
        st.step(J.T @ F)
        gt = st.ground_truth()
        if touched is None and gt.in_contact:
            touched = k
        elif touched is not None and not gt.in_contact:
            lost += 1
        if time_s > 0.4 + t_ramp + 0.2:
            v_t = t @ (st.tip_jacobian(gt.q) @ gt.q_dot)
            v_meas.append(v_t)
            # sliding: Coulomb mu N (elliptic cone) plus viscous b_t v, opposing the motion
            expected = 0.15 * gt.normal_force + 2.0 * v_t
            assert gt.tangential_force == pytest.approx(expected, rel=0.05)
            assert gt.contact_force[1] < 0
            assert 3.0 < gt.normal_force < 8.0
    assert touched is not None and touched < 300
    assert lost == 0, f"contact lost on {lost} steps after touchdown"
    assert np.mean(v_meas) == pytest.approx(0.02, rel=0.05)


@pytest.mark.timeout(60)
@pytest.mark.parametrize("force_N, speed", [(0.3, 0.04), (0.5, 0.04), (1.0, 0.08)])
def test_light_sliding_contact_holds(force_N: float, speed: float) -> None:
    # the task's contact point, an ideal force controller: MuJoCo's own friction cone lifts
    # the tip off here for 96-247 steps of 1500 (contact_check); the applied Coulomb must not
    r = slide("applied", force_N, speed)
    assert r.lost_steps == 0
    assert r.friction_ratio == pytest.approx(0.15, rel=0.01)
    assert r.force_std_N < 0.2


def test_contact_params_reject_bad_coulomb() -> None:
    with pytest.raises(ValueError, match="contact.coulomb"):
        StationConfig.from_dict({"contact": {"coulomb": "pyramidal"}})
    with pytest.raises(ValueError, match="contact.v_slip"):
        StationConfig.from_dict({"contact": {"v_slip": 0.0}})


# ------------------------------------------------------------------------------ LuGre
@pytest.mark.parametrize("v", [0.004, 0.01, 0.02, 0.05, 0.2, 1.0, 3.0])
def test_lugre_steady_state(v: float) -> None:
    p = LuGreParams()
    lg = LuGre(p)
    dt = 1e-3
    for sign in (1.0, -1.0):
        lg.reset()
        vel = np.array([sign * v, sign * v])
        for _ in range(4000):
            F = lg.step(vel, dt)
        expected = [
            sign * (p.Fc[i] + (p.Fs[i] - p.Fc[i]) * math.exp(-((v / p.qd_s[i]) ** 2)))
            + p.sigma2[i] * sign * v
            for i in range(2)
        ]
        np.testing.assert_allclose(F, expected, rtol=0.01)
        np.testing.assert_allclose(lg.steady_state(vel), expected, rtol=1e-12)


def test_lugre_presliding_is_a_spring() -> None:
    p = LuGreParams()
    lg = LuGre(p)
    dt, f_hz = 1e-3, 0.2
    A = 0.05 * np.array(p.Fs) / np.array(p.sigma0)  # 5 % of breakaway displacement
    w = 2 * math.pi * f_hz
    steps = int(round(1 / f_hz / dt))  # one full cycle
    err = np.zeros(2)
    for k in range(steps):
        tk = k * dt
        qd = A * w * math.cos(w * (tk + dt / 2))  # exact mean velocity over the step
        F = lg.step(qd, dt)
        q = A * math.sin(w * (tk + dt))
        err = np.maximum(err, np.abs(F - np.array(p.sigma0) * q))
    sigma0_A = np.array(p.sigma0) * A
    assert np.all(err < 0.1 * sigma0_A), (err, sigma0_A)
    assert np.all(np.abs(lg.friction) < 0.1 * sigma0_A)  # back at q = 0: F ~ 0
    assert np.all(np.abs(lg.z) < 0.1 * A)


def test_lugre_disabled_and_validation() -> None:
    lg = LuGre(LuGreParams(enabled=False))
    assert np.all(lg.step(np.array([1.0, -1.0]), 1e-3) == 0)
    with pytest.raises(ValueError, match="lugre.Fs"):
        LuGre(LuGreParams(Fs=(0.1, 0.12)))
    with pytest.raises(ValueError, match="lugre.sigma0"):
        LuGre(LuGreParams(sigma0=(200.0, -1.0)))


@pytest.mark.timeout(60)
def test_lugre_in_station_holds_below_breakaway() -> None:
    st = Station(quiet_config(lugre={"enabled": True}))
    q0 = st.ground_truth().q
    p = st.cfg.lugre
    Fs, s0 = np.array(p.Fs), np.array(p.sigma0)
    tau = 0.5 * Fs
    for k in range(2000):  # ramp to half the breakaway torque in 0.3 s, hold
        st.step(tau * min(1.0, k / 300))
    q_hold = st.ground_truth().q
    for _ in range(1000):
        st.step(tau)
    gt = st.ground_truth()
    # pre-sliding only: displacement of the order F_s / sigma0, settled, no creep
    assert np.all(np.abs(gt.q - q0) < 2 * Fs / s0), gt.q - q0
    assert np.all(np.abs(gt.q - q_hold) < 1e-4), gt.q - q_hold
    assert np.all(np.abs(gt.q_dot) < 1e-3)
    np.testing.assert_allclose(gt.lugre_friction, tau, rtol=0.02)  # friction carries tau
    st.reset()
    for _ in range(300):
        st.step(2.0 * Fs)
    assert np.all(np.abs(st.ground_truth().q - q0) > 0.005)  # above breakaway it slides


# ------------------------------------------------------------------------------ sensors
def test_encoder_quantisation(station: Station) -> None:
    enc = Encoders(8192)
    assert enc.delta == pytest.approx(2 * math.pi / 8192)
    q = np.random.default_rng(0).uniform(-3, 3, (1000, 2))
    qm = enc.quantise(q)
    counts = qm / enc.delta
    np.testing.assert_allclose(counts, np.rint(counts), atol=1e-9)
    assert np.abs(qm - q).max() <= enc.delta / 2 + 1e-15
    st = Station(quiet_config())
    for _ in range(20):
        st.step(np.array([0.5, 0.2]))
    q_prev = st.joint_state()[0]
    st.step(np.array([0.5, 0.2]))
    q_enc, qd_enc, eff = st.joint_state()
    np.testing.assert_array_equal(q_enc, enc.quantise(st.ground_truth().q))
    np.testing.assert_allclose(qd_enc, (q_enc - q_prev) / 1e-3)
    np.testing.assert_array_equal(eff, [0.5, 0.2])


def test_jr3_noise_bias_saturation_filter() -> None:
    jr3 = JR3(JR3Params())
    jr3.reset(np.random.default_rng(11))
    assert np.all(np.abs(jr3.bias[:3]) <= 1.0) and np.all(np.abs(jr3.bias[3:]) <= 0.05)
    samples = np.array([jr3.measure(np.zeros(6)).copy() for _ in range(20000)])
    std = samples.std(axis=0)
    np.testing.assert_allclose(std[:3], 0.05, rtol=0.05)
    np.testing.assert_allclose(std[3:], 0.0025, rtol=0.05)
    np.testing.assert_allclose(samples.mean(axis=0), jr3.bias, atol=4 * 0.05 / math.sqrt(20000))
    biases = []
    for seed in range(200):
        jr3.reset(np.random.default_rng(seed))
        biases.append(jr3.bias.copy())
    biases = np.array(biases)
    assert np.abs(biases[:, :3]).max() <= 1.0 and np.abs(biases[:, :3]).max() > 0.9
    assert np.abs(biases[:, 3:]).max() <= 0.05
    quiet = JR3(JR3Params(noise_enabled=False, bias_enabled=False))
    quiet.reset(np.random.default_rng(0))
    out = quiet.measure(np.array([500.0, -250.0, 10.0, 20.0, -1.0, -30.0]))
    np.testing.assert_array_equal(out, [200.0, -200.0, 10.0, 12.0, -1.0, -12.0])
    np.testing.assert_array_equal(quiet.saturated, [True, True, False, True, False, True])
    filt = JR3(JR3Params(bias_enabled=False, filter_cutoff_hz=20.0))
    filt.reset(np.random.default_rng(0))
    const = np.array([3.0, -2.0, 1.0, 0.1, 0.2, 0.3])
    ys = np.array([filt.measure(const).copy() for _ in range(5000)])
    np.testing.assert_allclose(ys.mean(axis=0), const, atol=0.01)
    assert np.all(ys[1000:, :3].std(axis=0) < 0.05 / 3)  # 20 Hz of a 500 Hz band
    with pytest.raises(ValueError, match="jr3.filter_cutoff_hz"):
        JR3(JR3Params(filter_cutoff_hz=600.0))


def test_station_wrench_noise_and_reproducible_bias() -> None:
    st = Station(StationConfig(), seed=3)
    b1 = st.jr3.bias.copy()
    st.step(np.zeros(2))
    assert st.wrench()[0].shape == (3,) and st.wrench()[1].shape == (3,)
    st.reset(seed=4)
    assert not np.array_equal(st.jr3.bias, b1)
    st.reset(seed=3)
    np.testing.assert_array_equal(st.jr3.bias, b1)
    readings = []
    for _ in range(2000):
        st.step(np.zeros(2))
        readings.append(st.wrench()[0])
    std = np.array(readings).std(axis=0)
    np.testing.assert_allclose(std, 0.05, rtol=0.1)


# ------------------------------------------------------------------------------ saturation
def test_torque_saturation_reported() -> None:
    st = Station(quiet_config())
    st.step(np.array([10.0, -1.0]))
    gt = st.ground_truth()
    np.testing.assert_array_equal(gt.tau_applied, [7.16, -1.0])
    np.testing.assert_array_equal(gt.saturated, [True, False])
    st.step(np.array([0.0, -5.0]))
    gt = st.ground_truth()
    np.testing.assert_array_equal(gt.tau_applied, [0.0, -3.82])
    np.testing.assert_array_equal(gt.saturated, [False, True])
    np.testing.assert_array_equal(st.joint_state()[2], [0.0, -3.82])
    for bad in ([np.nan, 0.0], [0.0, np.inf], [1.0, 2.0, 3.0], [1.0]):
        with pytest.raises(ValueError, match="tau"):
            st.step(np.array(bad))


# ------------------------------------------------------------------------------ watchdog
def test_watchdog() -> None:
    wd = Watchdog(WatchdogConfig(timeout=0.005, damping=(2.0, 0.5)))
    qd = np.array([1.0, -2.0])
    np.testing.assert_allclose(wd.torque(0.0, qd), [-2.0, 1.0])  # no command yet: safe
    assert wd.command(["joint1", "joint2"], [0.3, -0.2], 0.0)
    np.testing.assert_allclose(wd.torque(0.001, qd), [0.3, -0.2])
    assert wd.state == WatchdogState.OK
    cases = [
        (["joint1", "joint2"], [math.nan, 0.0], "effort[0]"),
        (["joint1", "joint2"], [0.0, math.inf], "effort[1]"),
        (["joint1", "joint2"], [0.0], "effort"),
        (["joint1"], [0.0], "name"),
        (["joint2", "joint1"], [0.0, 0.0], "misordered"),
        (["joint1", "elbow"], [0.0, 0.0], "unknown joint"),
        (["joint1", "joint2"], ["a", 0.0], "effort"),
    ]
    for i, (names, eff, word) in enumerate(cases, start=1):
        assert not wd.command(names, eff, 0.002)
        assert word in wd.last_reason, wd.last_reason
        assert wd.state == WatchdogState.REJECTED
        assert wd.rejected_commands == i
        np.testing.assert_allclose(wd.torque(0.002, qd), [-2.0, 1.0])
    assert wd.command(["joint1", "joint2"], [0.1, 0.1], 0.003)
    assert wd.state == WatchdogState.OK
    np.testing.assert_allclose(wd.torque(0.004, qd), [0.1, 0.1])
    np.testing.assert_allclose(wd.torque(0.0081, qd), [-2.0, 1.0])  # > 5 ms old
    assert wd.state == WatchdogState.TIMEOUT and wd.timeouts == 1
    wd.torque(0.02, qd)
    assert wd.timeouts == 1  # one timeout per outage
    np.testing.assert_allclose(wd.safe_torque(np.array([10.0, 10.0])), [-7.16, -3.82])
    assert wd.command(["joint1", "joint2"], [0.0, 0.0], 0.03) and wd.state == WatchdogState.OK
    with pytest.raises(ValueError, match="watchdog.damping"):
        Watchdog(WatchdogConfig(damping=(1.0,)))
    # caller-timed use: check() + timeout()
    wd2 = Watchdog(("joint1", "joint2"), damping=[1.0, 1.0])
    ok, tau = wd2.check(["joint1", "joint2"], [0.2, 0.1], qd)
    assert ok and wd2.state == Watchdog.OK
    np.testing.assert_allclose(tau, [0.2, 0.1])
    ok, tau = wd2.check(["joint1", "joint2"], [0.2], qd)
    assert not ok and wd2.state == Watchdog.REJECTED and wd2.rejected == 1
    assert "effort" in wd2.reason
    np.testing.assert_allclose(tau, [-1.0, 2.0])
    wd2.timeout()
    assert wd2.state == Watchdog.TIMEOUT and wd2.timeouts == 1


def test_watchdog_times_the_silence_from_the_unanswered_state() -> None:
    """With states reported (the realtime sim), the timeout runs from the first state no
    command has followed: the sim's own lateness is not the controller's silence."""
    wd = Watchdog(WatchdogConfig(timeout=0.005))
    qd, names = np.zeros(2), ["joint1", "joint2"]
    wd.state_sent(0.000)
    assert wd.command(names, [0.3, -0.2], 0.0007)
    # the sim stalls 6 ms after the answer: no state sent, so nothing is overdue
    np.testing.assert_allclose(wd.torque(0.0067, qd), [0.3, -0.2])
    assert wd.state == WatchdogState.OK and wd.timeouts == 0
    wd.state_sent(0.0068)  # this one is never answered
    wd.state_sent(0.0078)  # (a later state does not restart the clock)
    np.testing.assert_allclose(wd.torque(0.0117, qd), [0.3, -0.2])  # 4.9 ms: still OK
    np.testing.assert_allclose(wd.torque(0.0119, qd), [0.0, 0.0])  # 5.1 ms: safe torque
    assert wd.state == WatchdogState.TIMEOUT and wd.timeouts == 1
    assert "answering the state sent 0.0051 s ago" in wd.last_reason
    assert wd.command(names, [0.1, 0.1], 0.012) and wd.state == WatchdogState.OK


# ------------------------------------------------------------------------------ determinism
def _run(seed: int) -> tuple[np.ndarray, np.ndarray]:
    st = Station(StationConfig(), seed=seed)
    w = st.wall
    st.reset(q0=ik(w.x_w + 0.002, -0.2))
    states, wrenches = [], []
    for k in range(400):
        q, qd, _ = st.joint_state()
        tau = st.tip_jacobian(q).T @ np.array([-4.0, 2.0 * math.sin(k / 40)]) - 0.5 * qd
        st.step(tau)
        states.append(np.concatenate(st.joint_state()))
        wrenches.append(np.concatenate(st.wrench()))
    assert st.ground_truth().in_contact
    return np.array(states), np.array(wrenches)


def test_determinism() -> None:
    s1, w1 = _run(9)
    s2, w2 = _run(9)
    np.testing.assert_array_equal(s1, s2)
    np.testing.assert_array_equal(w1, w2)
    _, w3 = _run(10)
    assert not np.array_equal(w1, w3)


# ------------------------------------------------------------------------------ config
def test_config_from_dict_and_errors() -> None:
    cfg = StationConfig.from_dict(
        {"initial_q": [0.1, 2.0], "jr3": {"filter_cutoff_hz": 50}, "contact": {"b_t": 1}}
    )
    assert cfg.initial_q == (0.1, 2.0) and cfg.jr3.filter_cutoff_hz == 50.0
    assert cfg.contact == ContactParams(b_t=1.0)
    assert StationConfig.from_dict(cfg.to_dict()) == cfg
    flat = StationConfig.from_dict({"jr3.noise_enabled": False, "contact.b_t": 3.0})
    assert flat.jr3.noise_enabled is False and flat.contact.b_t == 3.0
    bad = [
        ({"nope": 1}, "'nope'"),
        ({"jr3": {"force_noise_sd": 0.1}}, "jr3.force_noise_sd"),
        ({"jr3": {"force_noise_std": -0.1}}, "jr3.force_noise_std"),
        ({"lugre": {"enabled": 1}}, "lugre.enabled"),
        ({"initial_q": [0.1]}, "initial_q"),
        ({"dt": 0.004}, "n_substeps"),
        ({"tau_limit": [7.16, "x"]}, "tau_limit"),
        ({"camera": {"fovy_deg": 500}}, "camera.fovy_deg"),
        ({"contact": 3}, "contact"),
        ({"jr3.nope": 3}, "jr3.nope"),
        ({"jr3.noise_enabled": True, "jr3": {"noise_enabled": False}}, "twice"),
    ]
    for d, word in bad:
        with pytest.raises(ValueError, match=word.replace(".", r"\.")):
            StationConfig.from_dict(d)
    st = Station(quiet_config())
    with pytest.raises(ValueError, match="q0"):
        st.reset(q0=[0.0, 3.2])
    with pytest.raises(ValueError, match="q0"):
        st.reset(q0=[0.0, math.nan])


# ------------------------------------------------------------------------------ performance
@pytest.mark.timeout(60)
def test_step_cost() -> None:
    import time

    st = Station(StationConfig())
    w = st.wall
    st.reset(q0=ik(w.x_w + 0.0005, -0.19))
    J = st.tip_jacobian(st.ground_truth().q)
    tau = J.T @ np.array([-5.0, 0.0])
    for _ in range(300):  # into contact
        st.step(tau)
    assert st.ground_truth().in_contact
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(2000):
            st.step(tau)
            st.joint_state()
            st.wrench()
        best = min(best, (time.perf_counter() - t0) / 2000)
    print(f"step + joint_state + wrench in contact: {best * 1e6:.1f} us")
    assert best < 150e-6  # target 60 us on an idle core; generous for a loaded CI machine


def test_payload_is_a_point_mass_at_the_tip() -> None:
    """payload_kg adds m r^2 about joint 1 and m l2^2 about joint 2 (r: the tip's distance from
    joint 1), in the plant only."""
    import mujoco

    m_p = 0.5
    bare, loaded = Station(StationConfig()), Station(StationConfig(payload_kg=m_p))
    M0, M1 = np.zeros((2, 2)), np.zeros((2, 2))
    mujoco.mj_fullM(bare.model, bare.data, M0)
    mujoco.mj_fullM(loaded.model, loaded.data, M1)
    tip = bare.tip_position(bare.data.qpos)
    assert M1[0, 0] - M0[0, 0] == pytest.approx(m_p * (tip[0] ** 2 + tip[1] ** 2), rel=1e-9)
    assert M1[1, 1] - M0[1, 1] == pytest.approx(m_p * 0.3**2, rel=1e-9)
    assert loaded.model.body_mass.sum() == pytest.approx(bare.model.body_mass.sum() + m_p)
    with pytest.raises(ValueError, match="payload_kg"):
        StationConfig(payload_kg=-1.0).validate()


def _depth_in_box(m, d, geom: int, p: np.ndarray) -> float:
    """[m] how deep point p (world) is inside box geom: the distance to its nearest face
    (negative outside)."""
    local = d.geom_xmat[geom].reshape(3, 3).T @ (p - d.geom_xpos[geom])
    return float(np.min(m.geom_size[geom] - np.abs(local)))


@pytest.mark.unit
@pytest.mark.timeout(120)
@pytest.mark.parametrize("q0", [(0.9, 2.2), (-2.0866, 2.3787), (0.0, 1.0), (-1.0, 0.5)])
def test_the_wall_cannot_be_tunnelled_at_any_reachable_speed(q0) -> None:
    """Saturated torques of every sign from four starts, then a chattering push (the sign
    flipped every 2 or 5 steps, as an unstable force loop does): the arm reaches its top
    speeds (~20 rad/s, several m/s at the tip) and strikes the wall every way it can.
    A sphere whose centre passes the collision box's centre plane is pushed out of the far
    side, so the box must be much thicker than anything the tip can reach into it: the
    deepest penetration plus one step of travel at the top tip speed, times 5, stays within
    the box's half thickness less the tip radius (a 30 mm slab fails this), and the tip never
    gets 10 mm deep (a steel wall)."""
    import mujoco

    deepest, fastest_tip, fastest_q = 0.0, 0.0, 0.0
    for signs in ((-1, -1), (-1, 1), (1, -1), (1, 1)):
        for period in (2, 5):
            st = Station(StationConfig.from_dict({"initial_q": list(q0)}), seed=0)
            m, d = st.model, st.data
            wall = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "wall")
            tip = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "tip")
            r_tip = float(m.geom_size[tip, 0])
            tau = np.array(signs, float) * np.array(st.cfg.tau_limit)
            p_prev = d.geom_xpos[tip].copy()
            for k in range(1500):
                flip = k >= 1000 and (k // period) % 2 == 1
                st.step(-tau if flip else tau)
                p = d.geom_xpos[tip]
                deepest = max(deepest, _depth_in_box(m, d, wall, p) + r_tip)
                fastest_tip = max(fastest_tip, float(np.linalg.norm(p - p_prev)) / st.cfg.dt)
                fastest_q = max(fastest_q, float(np.max(np.abs(d.qvel))))
                p_prev = p.copy()
    half_thickness = float(m.geom_size[wall, 0])
    reach = deepest + fastest_tip * st.cfg.dt
    assert fastest_q > 10.0, f"only {fastest_q:.1f} rad/s reached: not the arm's top speed"
    assert deepest < 0.010, f"the tip got {deepest * 1e3:.1f} mm into the wall"
    assert 5.0 * reach < half_thickness - r_tip, (
        f"deepest {deepest * 1e3:.1f} mm + one step at {fastest_tip:.1f} m/s: too close to "
        f"the centre plane of a {2e3 * half_thickness:.0f} mm box"
    )
