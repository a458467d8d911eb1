"""visforce_control.servo.session: the servo node's core on a free-flying camera whose
velocity loop lags the command (no ROS)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from visforce_bringup.camera_sim import Camera
from visforce_control.servo.geometry import integrate_body_twist, matrix_from_rotvec
from visforce_control.servo.pose import pose_error
from visforce_control.servo.session import ServoConfig, ServoSession

pytestmark = pytest.mark.unit
A = np.array([[400.0, 0.0, 319.5], [0.0, 400.0, 239.5], [0.0, 0.0, 1.0]])
G = np.linspace(-0.06, 0.06, 4)
P = np.array([[x, y, 0.6] for x in G for y in G])  # 16 points, d* = 0.6 m
E = [-0.125, -0.10, -0.05, 0.5749 / 2, 0.0859 / 2, 1.0954 / 2]  # half of section 6's error
GAINS = {
    "sipvs": dict(k=0.1, k_v=0.0, gamma_d=5.0),
    "pbvs": dict(k=1.0, k_v=0.5),
    "vs25d": dict(k=1.0, k_v=0.5),
    "ibvs": dict(k=1.0, k_v=0.5),
}


def _run(cfg: ServoConfig, T: float = 25.0, hide=None):
    cam = Camera(A.copy())
    s = ServoSession(cfg, A)
    px0 = cam.project(P)[0]
    s.set_goal(range(16), px0)
    R, t = matrix_from_rotvec(np.array(E[3:])), np.array(E[:3], float)
    zeta, cmd, dt, outs = np.zeros(6), np.zeros(6), 1e-3, []
    for k in range(int(T / dt)):
        if k % 33 == 0:
            px, _, Z = cam.project((P - t) @ R)
            ok = np.ones(16, bool)
            if hide is not None:
                ok[hide(k * dt)] = False
            out = s.step(k * dt, range(16), px, ok, zeta, depths=dict(enumerate(Z)))
            outs.append((k * dt, out))
            cmd = out.twist
        R, t, zeta = integrate_body_twist(R, t, zeta, (cmd - zeta) / 0.02, dt)
    px = cam.project((P - t) @ R)[0]
    return float(np.sqrt(np.mean(np.sum((px - px0) ** 2, 1)))), pose_error(R, t), outs


@pytest.mark.parametrize("method", ["sipvs", "pbvs", "vs25d", "ibvs"])
def test_each_law_converges_through_the_session(method: str) -> None:
    rms, e, _ = _run(ServoConfig(method=method, d_star=0.6, **GAINS[method]))
    assert rms < 0.5 and np.linalg.norm(e[:3]) < 1e-3 and math.degrees(np.linalg.norm(e[3:])) < 0.1


def test_adaptive_and_desired_depth_ibvs_converge() -> None:
    for depth in ("adaptive", "desired"):
        rms, e, _ = _run(ServoConfig(method="ibvs", ibvs_depth=depth, **GAINS["ibvs"]))
        assert rms < 0.5 and np.linalg.norm(e[:3]) < 1e-3, depth


def test_too_few_points_hold_the_arm_and_it_resumes() -> None:
    def hide(t: float):  # 13 of 16 points lost between 1 and 2 s, then back
        return list(range(13)) if 1.0 <= t < 2.0 else []

    rms, _, outs = _run(ServoConfig(method="pbvs", **GAINS["pbvs"]), T=15.0, hide=hide)
    held = [o for t, o in outs if 1.0 <= t < 2.0]
    assert held and all(not o.active and np.all(o.twist == 0) for o in held)
    assert "3 of the goal's 16 points tracked" in held[0].reason
    assert outs[-1][1].active and rms < 0.5


def test_bad_input_is_held_not_raised() -> None:
    s = ServoSession(ServoConfig(method="pbvs"), A)
    assert s.step(0.0, [1], [[1.0, 2.0]], [True], np.zeros(6)).reason == "no goal taught"
    s.set_goal(range(16), Camera(A.copy()).project(P)[0])
    bad = s.step(0.0, range(16), np.zeros((15, 2)), np.ones(16, bool), np.zeros(6))
    assert not bad.active and "malformed" in bad.reason
    nan = s.step(0.0, range(16), np.zeros((16, 2)), np.ones(16, bool), np.full(6, np.nan))
    assert not nan.active and "non-finite" in nan.reason
    with pytest.raises(ValueError, match="k_v"):
        ServoConfig(method="sipvs", k=2.0, k_v=0.6).validate()
