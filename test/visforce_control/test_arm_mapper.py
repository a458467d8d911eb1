"""Unit tests of visforce_control.arm.JointMapper (no ROS) on the TX90 eye-in-hand model:
exact inversion away from singularities, the camera Jacobian against MuJoCo's own kinematics,
damped least squares at the wrist singularity, joint-limit freezing, velocity scaling."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from visforce_control.arm import JointMapper, MapperConfig
from visforce_sim.eyeinhand import (
    CAMERA_SITE,
    GOAL_Q,
    VELOCITY_LIMITS,
    EyeInHandStation,
    build_tx90_pinocchio_model,
)

FAST = 1e6  # [rad/s] velocity limits that never bind: isolates the inversion from the scaling
QD0 = np.array([0.1, -0.2, 0.3, 0.1, 0.2, -0.1])  # [rad/s] a generic joint motion
UNIT = st.lists(st.floats(0.0, 1.0), min_size=6, max_size=6)  # q as fractions of the ranges
TWIST = st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6)
HYP = settings(
    max_examples=25,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.filter_too_much],
)


@pytest.fixture(scope="module")
def model():
    return build_tx90_pinocchio_model()


@pytest.fixture(scope="module")
def station() -> EyeInHandStation:
    st_ = EyeInHandStation()
    yield st_
    st_.close()


def _mapper(model, v_max=FAST, **cfg) -> JointMapper:
    return JointMapper(model, CAMERA_SITE, np.broadcast_to(v_max, 6), MapperConfig(**cfg))


def _manipulability(J: np.ndarray) -> float:
    return math.sqrt(max(np.linalg.det(J @ J.T), 0.0))


def _q_inside(model, u, margin: float) -> np.ndarray:
    """q at fractions ``u`` of the ranges shrunk by ``margin`` at both ends."""
    lo = model.lowerPositionLimit + margin
    hi = model.upperPositionLimit - margin
    return lo + np.asarray(u, float) * (hi - lo)


def _goal_q(**joints: float) -> np.ndarray:
    q = np.array(GOAL_Q, float)
    for k, v in joints.items():
        q[int(k[1:]) - 1] = v  # "j5" -> index 4
    return q


# ----------------------------------------------------------------------- inversion, Jacobian
@pytest.mark.unit
@HYP
@given(u=UNIT, z=TWIST)
def test_solution_reproduces_the_twist_away_from_singularities(model, u, z) -> None:
    """J q_dot = zeta to 1e-9 wherever the manipulability is above the damping threshold."""
    m = _mapper(model)
    q = _q_inside(model, u, 3 * m.cfg.limit_margin_rad)
    J = m.jacobian(q)
    assume(_manipulability(J) > 1.2 * m.cfg.manipulability_threshold)
    zeta = 0.1 * np.asarray(z)
    q_dot = m.solve(q, zeta)
    assert not m.limited.any()
    np.testing.assert_allclose(J @ q_dot, zeta, rtol=0, atol=1e-9)
    np.testing.assert_allclose(m.twist(q, q_dot), zeta, rtol=0, atol=1e-9)


def _vee_rate(R: np.ndarray, Rp: np.ndarray, Rm: np.ndarray, h: float) -> np.ndarray:
    """omega from R^T dR/dt (central difference), the camera's own axes."""
    S = R.T @ (Rp - Rm) / (2.0 * h)
    return 0.5 * np.array([S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1]])


@pytest.mark.unit
@HYP
@given(u=UNIT, dq=TWIST)
def test_jacobian_matches_a_finite_difference_of_mujocos_camera_pose(
    model, station, u, dq
) -> None:
    """(v, omega) = J q_dot with v = R^T dp/dt and [omega]x = R^T dR/dt of MuJoCo's optical
    frame: the Jacobian is the camera's, in the camera's axes (not world-aligned)."""
    m = _mapper(model)
    q = _q_inside(model, u, 0.05)
    dq = np.asarray(dq)
    h = 1e-5
    R, _ = station.camera_pose(q)
    Rp, pp = station.camera_pose(q + h * dq)
    Rm, pm = station.camera_pose(q - h * dq)
    fd = np.concatenate([R.T @ (pp - pm) / (2.0 * h), _vee_rate(R, Rp, Rm, h)])
    np.testing.assert_allclose(m.jacobian(q) @ dq, fd, rtol=0, atol=1e-7)
    np.testing.assert_allclose(m.twist(q, dq), fd, rtol=0, atol=1e-7)


@pytest.mark.unit
def test_J_is_the_jacobian_of_the_last_solve(model) -> None:
    """After solve(q2) (following a solve at q1), .J is J(q2) and .J @ q_dot the twist."""
    m = _mapper(model)
    q1, q2 = _goal_q(), _goal_q(j1=0.4, j2=0.3, j4=0.5)
    m.solve(q1, np.full(6, 0.05))
    zeta = np.array([0.02, -0.01, 0.03, 0.1, -0.05, 0.2])
    q_dot = m.solve(q2, zeta)
    np.testing.assert_array_equal(m.J, m.jacobian(q2))
    assert np.max(np.abs(m.J - m.jacobian(q1))) > 0.1
    np.testing.assert_allclose(m.J @ q_dot, m.twist(q2, q_dot), rtol=0, atol=1e-15)
    np.testing.assert_allclose(m.J @ q_dot, zeta, rtol=0, atol=1e-9)


# ------------------------------------------------------------------------------- damping
@pytest.mark.unit
def test_far_from_singularities_it_is_plain_least_squares(model) -> None:
    """Above the threshold (GOAL_Q: sqrt(det J J^T) = 0.071 > 0.02) no damping: q_dot is
    J^-1 zeta to round-off."""
    m = _mapper(model)
    q = _goal_q()
    J = m.jacobian(q)
    assert _manipulability(J) > 3 * m.cfg.manipulability_threshold
    for zeta in (np.array([0.05, -0.02, 0.03, 0.2, -0.1, 0.3]), np.array([0, 0, 0, 0, 0, 1.0])):
        np.testing.assert_allclose(
            m.solve(q, zeta), np.linalg.solve(J, zeta), rtol=1e-12, atol=1e-12
        )


@pytest.mark.unit
@pytest.mark.parametrize("q5", [0.0, 1e-4, 1e-3])
def test_bounded_at_the_wrist_singularity(model, q5: float) -> None:
    """Wrist aligned (joint_5 = 0, and near it): plain inversion blows up along the singular
    direction, the damped solution stays within |zeta| / (2 lambda), lambda its damping."""
    m = _mapper(model)
    q = _goal_q(j5=q5)
    J = m.jacobian(q)
    U, s, _ = np.linalg.svd(J)
    zeta = 0.1 * (U[:, 5] + U[:, 0]) / math.sqrt(2.0)  # half along the singular direction
    c = m.cfg
    w = _manipulability(J)
    lam = c.max_damping * math.sqrt(1.0 - (w / c.manipulability_threshold) ** 2)
    bound = np.linalg.norm(zeta) / (2.0 * lam)
    plain = np.linalg.norm(zeta) / math.sqrt(2.0) / s[5]  # |J^+ zeta| >= this
    assert plain > 100 * bound
    q_dot = m.solve(q, zeta)
    assert np.all(np.isfinite(q_dot))
    assert np.linalg.norm(q_dot) <= bound * (1 + 1e-9)
    # the well-conditioned part of the twist is still reproduced (to the damping's bias)
    assert abs(U[:, 0] @ (J @ q_dot) - U[:, 0] @ zeta) < 1e-3 * np.linalg.norm(zeta)


@pytest.mark.unit
@pytest.mark.parametrize("q5", [0.05, 0.15, 0.25])
def test_damping_follows_the_manipulability_rule(model, q5: float) -> None:
    """Below the threshold: q_dot = J^T (J J^T + lambda^2 I)^-1 zeta with lambda^2 =
    max_damping^2 (1 - (w / threshold)^2) (Nakamura and Hanafusa)."""
    m = _mapper(model)
    q = _goal_q(j5=q5)
    J = m.jacobian(q)
    c = m.cfg
    w = _manipulability(J)
    assert 0.1 * c.manipulability_threshold < w < c.manipulability_threshold
    lam2 = c.max_damping**2 * (1.0 - (w / c.manipulability_threshold) ** 2)
    zeta = np.array([0.03, 0.01, -0.02, 0.1, 0.2, -0.1])
    expected = J.T @ np.linalg.solve(J @ J.T + lam2 * np.eye(6), zeta)
    np.testing.assert_allclose(m.solve(q, zeta), expected, rtol=1e-10, atol=1e-12)


# --------------------------------------------------------------------------- joint limits
#: (joint index, range end, the joint's offset from that end in units of limit_margin_rad)
LIMIT_CASES = [
    (2, "upper", 0.5),
    (0, "lower", 0.0),
    (4, "upper", 0.9),
    (1, "lower", 0.5),
    (5, "upper", 0.0),
]


def _at_end(model, m: JointMapper, k: int, end: str, frac: float) -> tuple[np.ndarray, float]:
    """GOAL_Q with joint k ``frac`` margins inside its ``end``; the outward direction."""
    q = _goal_q()
    mg = m.cfg.limit_margin_rad
    if end == "upper":
        q[k] = model.upperPositionLimit[k] - frac * mg
        return q, 1.0
    q[k] = model.lowerPositionLimit[k] + frac * mg
    return q, -1.0


@pytest.mark.unit
@pytest.mark.parametrize(("k", "end", "frac"), LIMIT_CASES)
def test_joint_at_a_range_end_pushed_outward_is_frozen(model, k, end, frac) -> None:
    """Frozen (q_dot_k = 0, reported in .limited); the other joints re-solved: the twist as
    well as the remaining columns can give it (the least-squares residual)."""
    m = _mapper(model)
    q, out = _at_end(model, m, k, end, frac)
    J = m.jacobian(q)
    assert _manipulability(J) > m.cfg.manipulability_threshold  # no damping: a clean case
    qd = QD0.copy()
    qd[k] = 0.3 * out
    zeta = J @ qd  # unconstrained, the solution would be qd: joint k moving outward
    q_dot = m.solve(q, zeta)
    assert q_dot[k] == 0.0
    np.testing.assert_array_equal(m.limited, np.arange(6) == k)
    keep = np.arange(6) != k
    ls = np.linalg.lstsq(J[:, keep], zeta, rcond=None)[0]
    best = np.linalg.norm(J[:, keep] @ ls - zeta)
    assert np.linalg.norm(J @ q_dot - zeta) <= 1.01 * best + 1e-12
    assert np.linalg.norm(J @ q_dot - zeta) < 0.5 * np.linalg.norm(zeta)


@pytest.mark.unit
@pytest.mark.parametrize(("k", "end", "frac"), LIMIT_CASES)
def test_joint_at_a_range_end_moving_inward_is_not_frozen(model, k, end, frac) -> None:
    m = _mapper(model)
    q, out = _at_end(model, m, k, end, frac)
    J = m.jacobian(q)
    qd = QD0.copy()
    qd[k] = -0.3 * out
    q_dot = m.solve(q, J @ qd)
    assert not m.limited.any()
    np.testing.assert_allclose(q_dot, qd, rtol=0, atol=1e-9)


@pytest.mark.unit
@pytest.mark.parametrize("end", ["upper", "lower"])
def test_joint_beyond_the_margin_is_not_frozen(model, end: str) -> None:
    """1.5 margins from the range end the joint may still move outward."""
    m = _mapper(model)
    q, out = _at_end(model, m, 2, end, 1.5)
    J = m.jacobian(q)
    qd = QD0.copy()
    qd[2] = 0.3 * out
    q_dot = m.solve(q, J @ qd)
    assert not m.limited.any()
    np.testing.assert_allclose(q_dot, qd, rtol=0, atol=1e-9)


@pytest.mark.unit
@pytest.mark.parametrize("damping", [0.05, 0.0])
def test_frozen_joint_rest_is_the_least_squares_solution(model, damping: float) -> None:
    """What 'the rest re-solved' should give when the remaining 5 columns are well
    conditioned: the least-squares q_dot of the reduced Jacobian, no damping bias."""
    m = _mapper(model, max_damping=damping)
    q, out = _at_end(model, m, 2, "upper", 0.5)
    J = m.jacobian(q)
    keep = np.arange(6) != 2
    assert np.linalg.svd(J[:, keep], compute_uv=False)[-1] > 0.1  # well conditioned
    qd = QD0.copy()
    qd[2] = 0.3 * out
    zeta = J @ qd
    ls = np.linalg.lstsq(J[:, keep], zeta, rcond=None)[0]
    np.testing.assert_allclose(m.solve(q, zeta)[keep], ls, rtol=0, atol=1e-9)


# ------------------------------------------------------------------------ velocity limits
@pytest.mark.unit
@HYP
@given(z=TWIST, gain=st.floats(2.0, 50.0))
def test_velocity_scaling_keeps_the_direction_and_respects_every_limit(model, z, gain) -> None:
    """Too fast for the datasheet limits: q_dot = J^-1 zeta scaled by one factor, so that the
    binding joint is exactly at its limit and none beyond."""
    m = _mapper(model, v_max=VELOCITY_LIMITS)
    v_max = np.array(VELOCITY_LIMITS)
    q = _goal_q()
    z = np.asarray(z)
    assume(np.linalg.norm(z) > 0.1)
    raw = np.linalg.solve(m.jacobian(q), z)
    ratio = np.max(np.abs(raw) / v_max)
    zeta = z * gain / ratio  # `gain` times too fast
    q_dot = m.solve(q, zeta)
    assert np.all(np.abs(q_dot) <= v_max * (1 + 1e-12))
    assert math.isclose(np.max(np.abs(q_dot) / v_max), 1.0, rel_tol=1e-12)
    np.testing.assert_allclose(q_dot, raw / ratio, rtol=1e-9, atol=1e-12)  # same direction
    np.testing.assert_allclose(m.J @ q_dot, zeta / gain, rtol=1e-9, atol=1e-12)


@pytest.mark.unit
def test_within_the_limits_nothing_is_scaled(model) -> None:
    m = _mapper(model, v_max=VELOCITY_LIMITS)
    q = _goal_q()
    zeta = np.array([0.1, -0.05, 0.08, 0.3, -0.2, 0.5])
    q_dot = m.solve(q, zeta)
    assert np.max(np.abs(q_dot) / np.array(VELOCITY_LIMITS)) < 1.0
    np.testing.assert_allclose(m.J @ q_dot, zeta, rtol=0, atol=1e-12)


# -------------------------------------------------------------------------------- inputs
@pytest.mark.unit
@pytest.mark.parametrize(
    ("q", "zeta"),
    [
        (_goal_q(j3=math.nan), np.full(6, 0.01)),
        (_goal_q(), np.array([0.0, 0.0, math.inf, 0.0, 0.0, 0.0])),
        (_goal_q(j1=-math.inf), np.array([math.nan] * 6)),
    ],
)
def test_non_finite_inputs_raise_value_error(model, q, zeta) -> None:
    m = _mapper(model)
    with pytest.raises(ValueError, match="finite"):
        m.solve(q, zeta)
