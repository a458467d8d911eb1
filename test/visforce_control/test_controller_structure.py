"""The structure the proofs of Dean-Leon et al. rest on, checked on the controller's own signals
in every phase, for generated states (Hypothesis).

* visual orthogonalization (section VI): Q is the orthogonal projector on the tangent of the
  controller's own constraint Jacobian J_phi = n^T J_hat(q), Q J_phi^T = 0;
* eq. (16): q_dot_r = Q J_Rinv_hat x_dot_r + beta J_phi^T q_dot_rf, so the component of q_dot_r
  along J_phi is exactly the force part beta q_dot_rf = beta S_vF, and the rest lies in the range
  of Q;
* eq. (42): J_phi+ S_q_hat = J_phi q_dot - beta S_vF;
* eqs. (27)/(32): the force terms of tau act along J_phi only (Q tau_force = 0);
* free motion: Q = I, J_phi = 0, no force terms.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from visforce_control.constrained_control import (
    PHASE_CONSTRAINED,
    PHASE_FREE,
    ControllerConfig,
    Desired,
    VisualForceController,
)
from visforce_control.regressor import BaseRegressor

pytestmark = pytest.mark.unit
Q0 = np.array([-2.0866, 2.3787])
EPS = 1e-9


@pytest.fixture(scope="module")
def regressor() -> BaseRegressor:
    return BaseRegressor()


def _reading(newtons: float, q: np.ndarray) -> np.ndarray:
    """The JR3 reading of a wall normal force ``newtons`` (surface normal +x_b)."""
    c12 = q[0] + q[1]
    R = np.array([[math.cos(c12), -math.sin(c12)], [math.sin(c12), math.cos(c12)]])
    return np.append(R.T @ np.array([-newtons, 0.0]), 0.0)


def _to_phase(c: VisualForceController, contact: bool) -> float:
    """INIT with camera frames, then (if ``contact``) pressed until contact is detected;
    returns the time of the last step."""
    t, k = 0.0, 0
    x = c.model.image(Q0)
    while t < c.cfg.init_time_s + 0.01:
        c.vision(t, x)
        c.step(t, Q0, np.zeros(3), Desired(x, np.zeros(2), np.zeros(2)))
        k += 1
        t = k * c.cfg.dt
    if contact:
        for _ in range(c.cfg.contact_on_samples + 1):
            c.step(t, Q0, _reading(3.0, Q0), Desired(x, np.zeros(2), np.zeros(2)))
            k += 1
            t = k * c.cfg.dt
    return t


STEP = st.tuples(
    st.floats(-2e-3, 2e-3),  # dq1 per step [rad]
    st.floats(-2e-3, 2e-3),  # dq2
    st.floats(1.5, 12.0),  # normal force [N]
    st.floats(-3.0, 3.0),  # desired offset u [px]
    st.floats(-3.0, 3.0),  # desired offset v
    st.floats(-20.0, 20.0),  # desired velocity u [px/s]
    st.floats(-20.0, 20.0),  # desired velocity v
    st.floats(0.0, 8.0),  # lambda_d [N]
)
PHASES = st.sampled_from(
    ["free", "approach_before_contact", "approach_in_contact", "constrained_before_contact",
     "constrained"]
)  # fmt: skip


def _check(c: VisualForceController, out, q: np.ndarray, qd: np.ndarray, phase: str) -> None:
    Q, e = np.asarray(out.Q), np.asarray(out.j_phi)
    q_dot_r_force, tau_force = np.asarray(out.q_dot_r_force), np.asarray(out.tau_force)
    assert np.allclose(Q, Q.T, atol=EPS) and np.allclose(Q @ Q, Q, atol=EPS)
    force_on = out.phase == PHASE_CONSTRAINED
    if not force_on:
        assert out.phase == PHASE_FREE or phase != "constrained"
        assert np.array_equal(Q, np.eye(2)) and np.array_equal(e, np.zeros(2))
        assert np.array_equal(q_dot_r_force, np.zeros(2))
        assert np.array_equal(tau_force, np.zeros(2))
        return
    # J_phi = n^T J_hat(q): the controller's estimated constraint Jacobian, normalised
    J_phi = np.asarray(c.cfg.surface_normal) @ c.model.jacobian(q)
    assert np.allclose(e, J_phi / np.linalg.norm(J_phi), atol=EPS)
    assert np.allclose(Q @ e, 0.0, atol=EPS)  # Q J_phi^T = 0
    beta = c.cfg.beta
    # eq. (16): along J_phi only the force part, and it is beta q_dot_rf = beta S_vF
    assert e @ out.q_dot_r == pytest.approx(beta * out.s_vf, abs=1e-9)
    assert np.allclose(q_dot_r_force, beta * out.s_vf * e, atol=EPS)
    visual = out.q_dot_r - q_dot_r_force
    assert np.allclose(Q @ visual, visual, atol=EPS)  # in the range of Q
    # eq. (42): J_phi+ S_q = J_phi q_dot - beta S_vF
    assert e @ out.s_q_hat == pytest.approx(e @ qd - beta * out.s_vf, abs=1e-9)
    # the force terms of tau act along J_phi only
    assert np.allclose(Q @ tau_force, 0.0, atol=1e-9)


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    phase=PHASES, steps=st.lists(STEP, min_size=5, max_size=40), theorem=st.sampled_from([1, 2])
)
def test_orthogonalization_holds_on_the_controllers_signals(regressor, phase, steps, theorem):
    cfg = replace(
        ControllerConfig(),
        theorem=theorem,
        force_from_approach=True,
        seek_speed_px_s=0.2,
        beta=1.7,
        Gamma=0.5,
        contact_off_samples=10_000,  # the generated forces never open the contact
    )
    c = VisualForceController(cfg, regressor)
    contact = phase in ("approach_in_contact", "constrained")
    t = _to_phase(c, contact)
    q = Q0.copy()
    for dq1, dq2, lam, du, dv, vu, vv, lam_d in steps:
        t += cfg.dt
        q = q + np.array([dq1, dq2])
        x_sd = c.model.image(Q0) + np.array([du, dv])
        des = Desired(
            x_sd,
            np.array([vu, vv]),
            np.zeros(2),
            lam_d,
            0.0,
            constrained=phase.startswith("constrained"),
            approach=phase.startswith("approach"),
        )
        c.vision(t - cfg.dt, c.model.image(q))
        out = c.step(t, q, _reading(lam if contact else 0.0, q), des)
        assert out.in_contact == contact
        _check(c, out, q, c._s.qd.copy(), phase)
        assert (out.phase == PHASE_CONSTRAINED) == contact, (phase, out.phase)
