"""Unit tests of the adaptive visual/force controller core (no ROS)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from visforce_control.constrained_control import (
    PHASE_CONSTRAINED,
    PHASE_CONTACT,
    PHASE_FREE,
    PHASE_HOLD,
    PHASE_INIT,
    PHASE_STOP,
    ControllerConfig,
    Desired,
    VisualForceController,
)
from visforce_control.regressor import BaseRegressor
from visforce_models.planar import ArmCameraModel

pytestmark = pytest.mark.unit
Q0 = np.array([-2.0866, 2.3787])


@pytest.fixture(scope="module")
def regressor() -> BaseRegressor:
    return BaseRegressor()


def _ctrl(regressor, **kw) -> VisualForceController:
    return VisualForceController(replace(ControllerConfig(), **kw), regressor)


def _des(x, constrained=False, lam=0.0) -> Desired:
    return Desired(np.asarray(x, float), np.zeros(2), np.zeros(2), lam, 0.0, constrained)


def _run_to_free(c: VisualForceController, q=Q0, f=None) -> float:
    """The INIT steps (t < init_time_s) with camera frames; returns the time of the last one:
    the next step is the first of the law (its visual t0)."""
    k, dt = 0, c.cfg.dt
    f = np.zeros(3) if f is None else f
    while (k + 1) * dt < c.cfg.init_time_s - 1e-12:
        # no task before the first image (a sample before it is refused: no tip to start at)
        out = c.step(k * dt, q, f, _des(c.model.image(q)) if k else None)
        c.vision(k * dt, c.model.image(q))
        assert out.phase == PHASE_INIT
        k += 1
    return k * dt


def _wall_reading(newtons: float, q=Q0) -> np.ndarray:
    """JR3 force reading meaning ``newtons`` of normal force from the wall (surface normal
    +x_b): f_wall = -R(q1 + q2) f_sensor."""
    c12 = q[0] + q[1]
    R = np.array([[math.cos(c12), -math.sin(c12)], [math.sin(c12), math.cos(c12)]])
    return np.append(R.T @ np.array([-newtons, 0.0]), 0.0)


def _pressed(c: VisualForceController, newtons: float) -> tuple[float, np.ndarray, np.ndarray]:
    """INIT, then ``contact_on_samples`` steps pressed with ``newtons`` (contact detected);
    returns (time of the last step, image position, the sensor reading)."""
    t = _run_to_free(c)
    x = c.model.image(Q0)
    f_sensor = _wall_reading(newtons)
    for _ in range(c.cfg.contact_on_samples):
        t += 1e-3
        c.step(t, Q0, f_sensor, _des(x))
    return t, x, f_sensor


def test_regressor_reproduces_rnea(regressor) -> None:
    import pinocchio as pin

    theta = regressor.true_parameters()
    rng = np.random.default_rng(5)
    for _ in range(20):
        q, v, a = (rng.uniform(-3, 3, 2) for _ in range(3))
        tau = pin.rnea(regressor.model, regressor.data, q, v, a)
        assert np.allclose(regressor(q, v, a) @ theta, tau, atol=1e-10)
    assert regressor.p == 4  # planar 2R, horizontal: four base inertial parameters


def test_orthogonality_Q_J_phi_and_projector(regressor) -> None:
    c = _ctrl(regressor)
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = rng.uniform(-3, 3, 2)
        J = c.model.jacobian(q)
        Jphi = np.array([1.0, 0.0]) @ J
        Jn = Jphi / np.linalg.norm(Jphi)
        Q = np.eye(2) - np.outer(Jn, Jn)
        assert np.allclose(Q @ Jphi, 0.0, atol=1e-12)  # Q J_phi^T = 0
        assert np.allclose(Q @ Q, Q, atol=1e-12)  # idempotent


def test_manifolds_against_a_hand_calculation(regressor) -> None:
    """One free-motion step: S_s, S_s_delta, S_vs and the reference by hand (eqs. 13, 15)."""
    cfg = dict(alpha=5.0, gamma_s1=0.1, gamma_s2=0.1, kappa_s=20.0)
    c = _ctrl(regressor, **cfg)
    t0 = _run_to_free(c)
    # first step of the task: the decaying S_sd equals S_s, so S_s_delta = 0 (sliding at t0)
    x_sd = c.model.image(Q0) + np.array([3.0, -2.0])
    out0 = c.step(t0 + 1e-3, Q0, np.zeros(3), _des(x_sd))
    dx = c.model.image(Q0) + c._s.offset - x_sd
    assert np.allclose(out0.delta_x_s, dx)
    assert np.allclose(out0.s_s_delta, 0.0, atol=1e-12)
    S_s0 = out0.delta_x_s_dot + 5.0 * out0.delta_x_s
    # next step, same state: S_sd has decayed by exp(-kappa dt)
    out1 = c.step(t0 + 2e-3, Q0, np.zeros(3), _des(x_sd))
    S_s1 = out1.delta_x_s_dot + 5.0 * out1.delta_x_s
    S_sdelta = S_s1 - S_s0 * math.exp(-20.0 * 1e-3)
    assert np.allclose(out1.s_s_delta, S_sdelta, atol=1e-9)
    I = S_sdelta * 1e-3  # integral of S_s_delta (first sample was 0)
    Isgn = np.sign(S_sdelta) * 1e-3
    assert np.allclose(out1.s_vs, S_sdelta + 0.1 * I + 0.1 * Isgn, atol=1e-9)  # (15)
    # free motion: q_dot_r = J_Rinv_hat x_dot_r with x_dot_r from (13)
    x_r_dot = -5.0 * out1.delta_x_s + S_s0 * math.exp(-20.0 * 1e-3) - 0.1 * I - 0.1 * Isgn
    J_Rinv = np.linalg.inv(c.model.jacobian(Q0)) @ np.linalg.inv(c.model.A)
    assert np.allclose(out1.q_dot_r, J_Rinv @ x_r_dot, atol=1e-9)


def test_force_manifold_hand_calculation(regressor) -> None:
    c = _ctrl(regressor, gamma_F1=0.5, gamma_F2=0.2, kappa_F=20.0, min_contact_force_N=0.0)
    t = _run_to_free(c)
    x = c.model.image(Q0)
    f_sensor = _wall_reading(3.0)
    for _ in range(c.cfg.contact_on_samples):  # contact is detected first (hysteresis)
        t += 1e-3
        assert c.step(t, Q0, f_sensor, _des(x)).phase in (PHASE_FREE, PHASE_CONTACT)
    dF = 0.0
    for _ in range(3):  # then the constrained phase switches the force terms on: t0
        t += 1e-3
        out = c.step(t, Q0, f_sensor, _des(x, constrained=True, lam=2.0))
        assert out.phase == PHASE_CONSTRAINED
        assert out.lambda_meas == pytest.approx(3.0, abs=1e-9)
        dF += (3.0 - 2.0) * 1e-3  # Delta F = int Delta lambda
        assert out.delta_lambda == pytest.approx(1.0)
        assert out.delta_f == pytest.approx(dF)
    # S_Fd = S_F(t0) e^.. = 0 (t0 at the switch), so S_F_delta = Delta F; S_vF by (14)-(15)
    assert out.s_f_delta == pytest.approx(dF)
    I_F = 1e-3 * (1e-3 + 2e-3 + 3e-3)
    assert out.s_vf == pytest.approx(dF + 0.5 * I_F + 0.2 * 3e-3, rel=1e-9)


def _toy_lyapunov_run(regressor, steps=1500):
    """Perfect knowledge, no friction, no constraint: a joint-space plant H q'' + C q' = tau
    integrated with Pinocchio, the controller's own model and camera (no estimate error)."""
    import pinocchio as pin

    c = _ctrl(
        regressor,
        estimate_error=0.0,
        theorem=1,
        Gamma=0.5,
        gamma_s1=0.5,
        gamma_s2=0.0,
        init_time_s=0.0,
    )
    model, data = regressor.model, regressor.data
    theta = regressor.true_parameters()
    q, v = Q0.copy(), np.zeros(2)
    x0 = c.model.image(q)
    V = []
    dt = 1e-3
    for k in range(steps):
        t = k * dt
        c._s.q_hist[k % 1024], c._s.k_hist[k % 1024] = q, k
        c.vision(t, c.model.image(q))
        goal = x0 + np.array([10.0 * (1 - math.cos(t)), 8.0 * math.sin(0.5 * t)])
        des = Desired(
            goal,
            np.array([10 * math.sin(t), 4 * math.cos(0.5 * t)]),
            np.array([10 * math.cos(t), -2 * math.sin(0.5 * t)]),
            0.0,
            0.0,
            False,
        )
        c._s.vel = lambda raw, out, v=v: v.copy()  # perfect velocity for the toy plant
        out = c.step(t, q, np.zeros(3), des)
        S = out.s_q_hat
        H = pin.crba(model, data, q)
        H = np.triu(H) + np.triu(H, 1).T
        dtheta = c.theta_hat[: regressor.p] - theta
        V.append(0.5 * S @ H @ S + 0.5 * dtheta @ dtheta / c.cfg.Gamma)
        a = pin.aba(model, data, q, v, out.tau)
        v = v + a * dt
        q = q + v * dt
    return np.array(V)


def test_adaptation_sign_lyapunov_does_not_increase(regressor) -> None:
    V = _toy_lyapunov_run(regressor)
    steps = np.diff(V[5:])
    assert V[-1] < V[5], "V must fall overall"
    # discrete-time integration noise aside, V never grows
    assert np.max(steps) <= 1e-6 * max(1.0, V[5]), np.max(steps)


def test_vision_stale_holds_and_force_limit_stops(regressor) -> None:
    c = _ctrl(regressor, vision_timeout_s=0.05, force_limit_N=10.0, force_limit_samples=3)
    t = _run_to_free(c)
    x = c.model.image(Q0)
    for _ in range(80):  # no frames for 80 ms > 50 ms
        t += 1e-3
        out = c.step(t, Q0, np.zeros(3), _des(x + 5.0))
    assert out.phase == PHASE_HOLD
    c.vision(t, x)
    t += 1e-3
    assert c.step(t, Q0, np.zeros(3), _des(x)).phase == PHASE_FREE
    c12 = Q0[0] + Q0[1]
    R = np.array([[math.cos(c12), -math.sin(c12)], [math.sin(c12), math.cos(c12)]])
    big = np.append(R.T @ np.array([-12.0, 0.0]), 0.0)
    for _ in range(3):
        t += 1e-3
        c.vision(t, x)
        out = c.step(t, Q0, big, _des(x, constrained=True, lam=5.0))
    assert out.phase == PHASE_STOP
    t += 1e-3
    c.vision(t, x)
    assert c.step(t, Q0, np.zeros(3), _des(x)).phase == PHASE_STOP, "the stop is latched"


def test_torque_saturation_and_config_validation(regressor) -> None:
    c = _ctrl(regressor, K_d=(400.0, 400.0), desired_jump_px=100.0)  # a 50 px step admitted
    t = _run_to_free(c)
    saturated = False
    for _ in range(100):  # a 50 px error: once S_sd has decayed the PD asks for too much
        t += 1e-3
        c.vision(t, c.model.image(Q0))
        out = c.step(t, Q0, np.zeros(3), _des(c.model.image(Q0) + 50.0))
        assert np.all(np.abs(out.tau) <= np.array([7.16, 3.82]) + 1e-12)
        saturated |= bool(out.saturated.any())
    assert saturated
    with pytest.raises(ValueError, match="beta"):
        replace(ControllerConfig(), beta=-1.0).validate()
    with pytest.raises(ValueError, match="hysteresis"):
        replace(ControllerConfig(), contact_off_N=2.0, contact_on_N=1.0).validate()
    assert _ctrl(regressor).step(0.0, Q0, np.zeros(3), None).phase == PHASE_INIT


def test_estimated_model_is_off_by_the_configured_fraction() -> None:
    n, e = ArmCameraModel(), ArmCameraModel.perturbed(0.1, (1, -1, 1, 1, -1, 1))
    assert e.l1 == pytest.approx(1.1 * n.l1) and e.l2 == pytest.approx(0.9 * n.l2)
    assert e.theta == pytest.approx(0.9 * n.theta)
    assert abs(n.alpha_h) == pytest.approx(478.374, abs=1e-3)


def test_contact_floor_grows_with_the_sliding_speed(regressor) -> None:
    """A constrained phase tracks max(lambda_d, min_contact_force_N + k |x_sd_dot|)."""
    c = _ctrl(regressor, min_contact_force_N=0.5, contact_force_per_px_s=0.05)
    t, x, f_sensor = _pressed(c, 3.0)
    for speed, lam_d, floor in ((0.0, 0.0, 0.5), (10.0, 0.0, 1.0), (10.0, 2.0, 2.0)):
        t += 1e-3
        des = Desired(x, np.array([0.0, speed]), np.zeros(2), lam_d, 0.0, True)
        out = c.step(t, Q0, f_sensor, des)
        assert out.phase == PHASE_CONSTRAINED
        assert out.delta_lambda == pytest.approx(3.0 - max(lam_d, floor), abs=1e-9)


@pytest.mark.parametrize("t0", [0.0, 1.797e9])
def test_jr3_bias_is_zeroed_on_any_clock(regressor, t0: float) -> None:
    """INIT averages the JR3 for init_time_s from the first step, whether t is sim time from
    0 (lockstep) or wall time since 1970 (realtime: the bias was never removed)."""
    c = _ctrl(regressor)
    bias = np.array([0.4, -0.7, 2.0])  # the sensor's offset plus the probe's weight
    x = c.model.image(Q0)
    n_init = 0
    for k in range(400):
        t = t0 + k * 1e-3
        if k % 33 == 0:
            c.vision(t, x)
        out = c.step(t, Q0, bias, _des(x))
        n_init += out.phase == PHASE_INIT
    assert n_init == pytest.approx(c.cfg.init_time_s / 1e-3, abs=1)
    assert out.phase != PHASE_INIT
    assert out.lambda_meas == pytest.approx(0.0, abs=1e-6)  # the same reading now reads 0 N


def test_force_law_engages_from_the_measured_force(regressor) -> None:
    """engage_tau_s: lambda_d starts at the force the free law left and blends into the
    designer's (a step would spring the probe off the wall)."""
    c = _ctrl(regressor, min_contact_force_N=0.5, engage_tau_s=0.05)
    t, x, f_sensor = _pressed(c, 3.0)
    lam_ref = []
    for k in range(251):
        t += 1e-3
        if k % 33 == 0:  # fresh camera frames: no HOLD
            c.vision(t, x)
        out = c.step(t, Q0, f_sensor, _des(x, constrained=True, lam=0.0))
        assert out.phase == PHASE_CONSTRAINED
        lam_ref.append(out.lambda_meas - out.delta_lambda)
    w = np.exp(-np.arange(251) * 1e-3 / 0.05)
    np.testing.assert_allclose(lam_ref, 3.0 * w + 0.5 * (1.0 - w), atol=1e-9)  # floor: 0.5 N


def test_camera_corrects_the_model_velocity_within_its_cap(regressor) -> None:
    """offset_rate_tau_s > 0: the low-passed drift rate of the camera offset is added to the
    model's image velocity, at most RATE_FRACTION of it (none while the arm is still)."""
    from visforce_control.constrained_control import RATE_FRACTION

    c = _ctrl(regressor, offset_rate_tau_s=0.05, init_time_s=0.0)
    drift = np.array([3.0, -2.0])  # [px/s] what the estimated model misses
    w = np.array([0.0, 0.2])  # [rad/s] joint motion
    dt = 1e-3

    def run(k0: int, n: int, moving: bool):
        out = None
        for k in range(k0, k0 + n):
            t = k * dt
            q = Q0 + (w * t if moving else w * k0 * dt)
            out = c.step(t, q, np.zeros(3), _des(c.model.image(Q0)))
            if k % 33 == 0:  # a camera frame, captured now
                c.vision(t, c.model.image(q) + drift * t)
        return out, q

    out, q = run(0, 1000, True)
    model = c.model.A @ c.model.jacobian(q) @ w
    assert np.linalg.norm(drift) < RATE_FRACTION * np.linalg.norm(model)
    assert np.allclose(out.x_s_dot - model, drift, atol=0.05)
    out, _ = run(1000, 500, False)  # the arm stops: no model velocity, no correction
    assert np.allclose(out.x_s_dot, 0.0, atol=1e-6)


def test_vision_on_wall_clock_stamps_uses_the_nearest_encoder_reading(regressor) -> None:
    # realtime: state stamps are not multiples of dt (jitter) and the controller may miss one
    c = _ctrl(regressor, offset_rate_tau_s=0.0)
    x_cam = c.model.image(Q0) + np.array([3.0, -2.0])
    assert c.vision(0.0, x_cam) is False  # nothing stored yet (no empty slot is used)
    rate = np.array([0.2, -0.1])  # [rad/s]
    stamps = [k * 1e-3 + (0.0003 if k % 2 else -0.0002) for k in range(1, 40) if k != 20]
    for t in stamps:
        c.step(t, Q0 + rate * t, np.zeros(3), None)
    for t_cap in (0.0151, 0.0199, 0.0203, 0.0307):
        nearest = min(stamps, key=lambda s: abs(s - t_cap))
        assert c.vision(t_cap, x_cam) is True
        expected = x_cam - c.model.image(Q0 + rate * nearest)
        assert np.allclose(c._s.offset, expected, atol=1e-12), t_cap
    assert c.vision(0.1, x_cam) is False  # beyond the newest reading by more than one period
    assert c.vision(0.02, np.array([np.nan, 1.0])) is False


def test_velocity_over_a_missed_state_is_not_doubled(regressor) -> None:
    c = _ctrl(regressor, velocity_cutoff_hz=400.0)
    rate = np.array([0.3, -0.2])
    for k in [*range(0, 50), 51]:  # state 50 never arrives
        c.step(k * 1e-3, Q0 + rate * k * 1e-3, np.zeros(3), None)
    # the step after the gap: Euler over 2 ms (over 1 ms it would read 2 x rate)
    assert np.allclose(c._s.qd, rate, rtol=0.02), c._s.qd


# ------------------------------------------------------------------ bad input, the envelope
def _finite_state(c: VisualForceController) -> bool:
    """Every estimate, filter and integrator of the core is finite."""
    scalars = (c._s.dF, c._s.I_F, c._s.I_sgn_F, *c._s.I_s, *c._s.I_sgn_s, *c._s.S_s0, c._s.S_F0)
    arrays = (c.theta_hat, c._s.qd, c._s.offset_rate, c._s.f_last, c._s.bias, c._s.lam_buf)
    return all(map(math.isfinite, scalars)) and all(np.all(np.isfinite(a)) for a in arrays)


@pytest.mark.parametrize("field", ["x_sd", "x_sd_dot", "x_sd_ddot", "lambda_d"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_non_finite_desired_sample_is_held_over_and_poisons_nothing(
    regressor, field: str, bad: float
) -> None:
    """A 9-step burst of non-finite desired samples (the fault that once disabled the
    controller for good): each is refused with its reason, the last good sample is held at
    rest, the torques stay finite, no estimate or integrator takes the value, and the next
    good sample is followed at once."""
    c = _ctrl(regressor)
    t = _run_to_free(c)
    x = c.model.image(Q0)
    for _ in range(20):
        t += 1e-3
        ref = c.step(t, Q0, np.zeros(3), _des(x + 1.0))
    for _ in range(9):
        t += 1e-3
        d = _des(x + 1.0)
        if field == "lambda_d":
            d.lambda_d = bad
        else:
            getattr(d, field)[0] = bad
        out = c.step(t, Q0, np.zeros(3), d)
        assert np.all(np.isfinite(out.tau)) and _finite_state(c)
        assert out.hold_reason.startswith("desired: non-finite"), out.hold_reason
        np.testing.assert_allclose(out.delta_x_s, ref.delta_x_s, atol=1e-9)  # held there
    assert c.rejected_desired == 9
    t += 1e-3
    out = c.step(t, Q0, np.zeros(3), _des(x + 1.5))
    assert out.hold_reason == "" and np.all(np.isfinite(out.tau))
    np.testing.assert_allclose(out.delta_x_s, ref.delta_x_s - 0.5, atol=1e-6)  # followed


@pytest.mark.parametrize(
    "change, reason",
    [
        (dict(x=(5000.0, -5000.0)), "outside the 640x480 image"),
        (dict(x=(-3.0, 100.0)), "outside the 640x480 image"),
        (dict(v=(400.0, 0.0)), "|x_sd_dot|"),
        (dict(a=(0.0, 9000.0)), "|x_sd_ddot|"),
        (dict(lam=-1.0), "lambda_d"),
        (dict(lam=80.0), "lambda_d"),
        (dict(lam_dot=500.0), "|lambda_d_dot|"),
        (dict(shift=(60.0, 0.0)), "jumped"),
    ],
)
def test_a_desired_sample_outside_the_envelope_is_refused_with_its_reason(
    regressor, change: dict, reason: str
) -> None:
    """Three absurd samples over 3 ms (the fault that once threw the arm out of view): each is
    refused with a reason naming what is wrong, the arm is held at the last admitted sample
    with bounded torques, and the good samples after them are followed."""
    c = _ctrl(regressor)
    t = _run_to_free(c)
    x = c.model.image(Q0)
    for _ in range(10):
        t += 1e-3
        ref = c.step(t, Q0, np.zeros(3), _des(x))
    for _ in range(3):
        t += 1e-3
        d = _des(np.asarray(change.get("x", x + np.asarray(change.get("shift", (0.0, 0.0))))))
        d.x_sd_dot[:] = change.get("v", (0.0, 0.0))
        d.x_sd_ddot[:] = change.get("a", (0.0, 0.0))
        d.lambda_d, d.lambda_d_dot = change.get("lam", 0.0), change.get("lam_dot", 0.0)
        out = c.step(t, Q0, np.zeros(3), d)
        assert reason in out.hold_reason, out.hold_reason
        assert np.all(np.abs(out.tau) <= np.array(c.cfg.tau_limit) + 1e-12)
        np.testing.assert_allclose(out.delta_x_s, ref.delta_x_s, atol=1e-9)
    t += 1e-3
    out = c.step(t, Q0, np.zeros(3), _des(x))
    assert out.hold_reason == "" and c.rejected_desired == 3


def test_outside_the_workspace_and_a_task_away_from_the_tip_are_refused(regressor) -> None:
    c = _ctrl(regressor, workspace_px=(100.0, 50.0, 400.0, 300.0))
    t = _run_to_free(c)
    assert "outside the workspace" in c.check_desired(t, _des((401.0, 200.0)), Q0)
    assert "outside the workspace" in c.check_desired(t, _des((200.0, 49.0)), Q0)
    assert "workspace" not in c.check_desired(t, _des((400.0, 300.0)), Q0)
    # an idle sample ends the task; the next must start where the tip is (within 5 px)
    x = c.model.image(Q0)
    c.step(t + 1e-3, Q0, np.zeros(3), _des(x))
    idle = _des(x)
    idle.active = False
    c.step(t + 2e-3, Q0, np.zeros(3), idle)
    out = c.step(t + 3e-3, Q0, np.zeros(3), _des(x + 20.0))
    assert "starts 28.3 px from the tip" in out.hold_reason and out.phase == PHASE_INIT
    out = c.step(t + 4e-3, Q0, np.zeros(3), _des(x + 2.0))
    assert out.hold_reason == "" and out.phase == PHASE_FREE


@pytest.mark.parametrize("newtons", [-72.0, 45.0, math.nan])
def test_force_supervision_stops_on_a_wall_that_pulls_or_pushes_too_hard(
    regressor, newtons: float
) -> None:
    """|lambda| over the limit, or a wall that pulls (the tip pressing on its far side reads
    a negative normal force: once -72 N for 15 s at saturated torque without a stop), for
    force_limit_samples steps: a latched STOP with damping, and the reason."""
    c = _ctrl(regressor)
    t, x, _ = _pressed(c, 3.0)
    f = _wall_reading(newtons) if math.isfinite(newtons) else np.full(3, math.nan)
    out = None
    for _ in range(c.cfg.force_limit_samples):
        t += 1e-3
        out = c.step(t, Q0, f, _des(x, constrained=True, lam=3.0))
    if math.isfinite(newtons):
        assert out.phase == PHASE_STOP and "STOP" in out.hold_reason, out.hold_reason
        out = c.step(t + 1e-3, Q0, _wall_reading(3.0), _des(x, constrained=True, lam=3.0))
        assert out.phase == PHASE_STOP  # latched
    else:  # a non-finite reading is replaced by the last finite one: no stop, no poison
        assert out.phase != PHASE_STOP and np.all(np.isfinite(out.tau)) and _finite_state(c)


def test_non_finite_encoders_raise_and_change_nothing(regressor) -> None:
    c = _ctrl(regressor)
    t = _run_to_free(c)
    with pytest.raises(ValueError, match="finite"):
        c.step(t + 1e-3, np.array([math.nan, 0.0]), np.zeros(3), _des(c.model.image(Q0)))
    assert _finite_state(c)


def test_a_sample_before_the_first_image_is_not_driven_to_later(regressor) -> None:
    """A restarted controller (or sim) under a designer in mid-task: its samples arrive before
    any image of the tip, far from it. Admitted blind, the first would be driven to once the
    camera came in (1356 N into the wall in a sim-restart test); refused, the arm is held until
    a sample starts where the tip is."""
    c = _ctrl(regressor)
    x = c.model.image(Q0)
    far = _des(x + np.array([40.0, 0.0]), constrained=True, lam=3.0)
    k, dt = 0, c.cfg.dt
    while k * dt < c.cfg.init_time_s + 0.05:
        out = c.step(k * dt, Q0, np.zeros(3), far)
        c.vision(k * dt, x)
        k += 1
    assert out.phase == PHASE_INIT and "from the tip" in out.hold_reason, out.hold_reason
    assert np.all(np.abs(out.tau) < 1e-6)  # held where it is
    out = c.step(k * dt, Q0, np.zeros(3), _des(x + 1.0))
    assert out.phase == PHASE_FREE and out.hold_reason == ""
