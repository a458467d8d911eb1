"""The regressor y_r of Dean-Leon et al., eq. (25), against an independent computation.

The reference Coriolis matrix comes from the Christoffel symbols of finite differences of
Pinocchio's mass matrix (crba), not from Pinocchio's regressor or rnea."""

from __future__ import annotations

import numpy as np
import pytest

from visforce_control.regressor import BaseRegressor

pytestmark = pytest.mark.unit
H_STEP = 1e-5  # [rad] central differences of H(q): truncation ~ H_STEP^2, rounding ~ 1e-16/H_STEP


@pytest.fixture(scope="module")
def reg() -> BaseRegressor:
    return BaseRegressor()


def _H(reg: BaseRegressor, q: np.ndarray) -> np.ndarray:
    import pinocchio as pin

    H = pin.crba(reg.model, reg.data, q).copy()
    return np.triu(H) + np.triu(H, 1).T


def _dH(reg: BaseRegressor, q: np.ndarray) -> np.ndarray:
    """dH[i, j, k] = d H_ij / d q_k, by central differences."""
    n = q.size
    out = np.zeros((n, n, n))
    for k in range(n):
        e = np.zeros(n)
        e[k] = H_STEP
        out[:, :, k] = (_H(reg, q + e) - _H(reg, q - e)) / (2 * H_STEP)
    return out


def christoffel_C(reg: BaseRegressor, q: np.ndarray, q_dot: np.ndarray) -> np.ndarray:
    """C(q, q_dot)_ij = sum_k Gamma_ijk q_dot_k, Gamma_ijk = (dH_ij/dq_k + dH_ik/dq_j -
    dH_jk/dq_i) / 2."""
    d = _dH(reg, q)
    gamma = 0.5 * (d + d.transpose(0, 2, 1) - d.transpose(2, 1, 0))
    return gamma @ q_dot


def _states(seed: int, n: int = 25):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield tuple(rng.uniform(-2.5, 2.5, 2) for _ in range(4))


def test_y_r_is_H_qddr_plus_christoffel_C_of_q_dot_times_qdr(reg) -> None:
    theta = reg.true_parameters()
    g = np.zeros(2)  # the arm is horizontal: no gravity torque (checked below)
    worst = 0.0
    for q, q_dot, q_dot_r, q_ddot_r in _states(3):
        expected = _H(reg, q) @ q_ddot_r + christoffel_C(reg, q, q_dot) @ q_dot_r + g
        got = reg.y_r(q, q_dot, q_dot_r, q_ddot_r) @ theta
        worst = max(worst, float(np.max(np.abs(got - expected))))
    assert worst < 1e-9, worst
    assert np.allclose(reg(np.array([0.3, 1.0]), np.zeros(2), np.zeros(2)) @ theta, 0.0)


def test_y_r_differs_from_pinocchio_at_the_reference_velocity(reg) -> None:
    """The old evaluation W(q, q_dot_r, q_ddot_r) gives C(q, q_dot_r) q_dot_r, which is not
    eq. (25) unless q_dot = q_dot_r."""
    theta = reg.true_parameters()
    q, q_dot, q_dot_r, q_ddot_r = next(_states(4))
    mixed = reg.y_r(q, q_dot, q_dot_r, q_ddot_r) @ theta
    assert not np.allclose(mixed, reg(q, q_dot_r, q_ddot_r) @ theta, atol=1e-3)
    assert np.allclose(reg.y_r(q, q_dot_r, q_dot_r, q_ddot_r) @ theta,
                       reg(q, q_dot_r, q_ddot_r) @ theta, atol=1e-12)  # fmt: skip


def test_H_dot_minus_2C_is_skew_symmetric(reg) -> None:
    """With the Christoffel C that y_r encodes, x^T (H_dot - 2 C) x = 0: the passivity
    property the proofs of Theorems 1 and 2 rest on."""
    theta = reg.true_parameters()
    for q, q_dot, x, _ in _states(5):
        H_dot = _dH(reg, q) @ q_dot
        # C(q, q_dot) column by column, from y_r itself (zero acceleration, no gravity)
        C = np.column_stack([reg.y_r(q, q_dot, e, np.zeros(2)) @ theta for e in np.eye(2)])
        N = H_dot - 2.0 * C
        assert np.allclose(N, -N.T, atol=1e-8), N
        assert abs(x @ N @ x) < 1e-8


@pytest.mark.parametrize("gravity", [False, True], ids=["horizontal", "gravity-columns"])
def test_fast_y_r_agrees_with_the_reference_form(reg, gravity) -> None:
    """y_r (two evaluations into buffers) against y_r_reference (the polarisation identity as
    written); with the gravity term forced on, the third evaluation is exercised too."""
    reg._gravity = gravity
    try:
        for q, q_dot, q_dot_r, q_ddot_r in _states(6):
            fast = reg.y_r(q, q_dot, q_dot_r, q_ddot_r).copy()
            np.testing.assert_allclose(
                fast, reg.y_r_reference(q, q_dot, q_dot_r, q_ddot_r), atol=1e-12, rtol=1e-12
            )
    finally:
        reg._gravity = False
    assert not BaseRegressor()._gravity  # the arm is horizontal: no gravity columns needed
