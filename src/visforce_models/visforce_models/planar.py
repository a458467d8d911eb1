"""Kinematics of the 2R planar arm and the uncalibrated camera model (Dean-Leon et al. §V).

The controller knows the arm and the camera only through *estimated* parameters: link
lengths l1, l2 and camera alpha_s, h, theta, beta_s, each off by a fraction. Everything here
takes those estimates; nothing imports rclpy.

    x_b = f(q)                                   (5)
    x_b_dot = J(q) q_dot                         (6)
    x_s = alpha_h R(theta) x_b + beta_s          (7)
    x_s_dot = alpha_h R(theta) J(q) q_dot        (9)
    q_dot = J(q)^-1 R(theta)^-1 alpha_h^-1 x_s_dot = J_Rinv x_s_dot   (10)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from visforce_models.camera import CameraParams

# Paper values (section X): the camera's from the eq. (7) model, its one home; beta_s
# follows from O_si and O_vb. L1, L2 [m]: the links of the MJCF (Table I).
_CAMERA = CameraParams()
ALPHA_S, H, THETA = _CAMERA.alpha_s, _CAMERA.h, _CAMERA.theta
O_VB, O_SI = _CAMERA.O_vb, _CAMERA.O_si
L1, L2 = 0.4, 0.3


def _rot(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


@dataclass(frozen=True)
class ArmCameraModel:
    """Arm lengths and camera parameters: the true ones or the controller's estimates."""

    l1: float = L1
    l2: float = L2
    alpha_s: float = ALPHA_S
    h: float = H
    theta: float = THETA
    beta_s: tuple[float, float] = tuple(
        np.asarray(O_SI) + ALPHA_S * H * (_rot(THETA) @ np.asarray(O_VB))
    )

    @staticmethod
    def perturbed(fraction: float, signs: tuple[float, ...]) -> ArmCameraModel:
        """The nominal model with l1, l2, alpha_s, h, theta, beta_s each scaled by
        (1 + sign * fraction), signs in that order (the paper's 10 % uncertainty)."""
        if len(signs) != 6:
            raise ValueError(f"estimate_error.signs: expected 6 values, got {len(signs)}")
        n = ArmCameraModel()
        k = [1.0 + float(s) * fraction for s in signs]
        return replace(
            n,
            l1=n.l1 * k[0],
            l2=n.l2 * k[1],
            alpha_s=n.alpha_s * k[2],
            h=n.h * k[3],
            theta=n.theta * k[4],
            beta_s=(n.beta_s[0] * k[5], n.beta_s[1] * k[5]),
        )

    @property
    def alpha_h(self) -> float:
        return self.alpha_s * self.h  # (7)

    @property
    def A(self) -> np.ndarray:
        """alpha_h R(theta): the image map of eq. (7)/(8)."""
        return self.alpha_h * _rot(self.theta)

    def fk(self, q: np.ndarray) -> np.ndarray:
        """x_b = f(q), eq. (5) [m]."""
        q1, q12 = q[0], q[0] + q[1]
        return np.array(
            [
                self.l1 * math.cos(q1) + self.l2 * math.cos(q12),
                self.l1 * math.sin(q1) + self.l2 * math.sin(q12),
            ]
        )

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """J(q) of eq. (6)."""
        q1, q12 = q[0], q[0] + q[1]
        s1, c1, s12, c12 = math.sin(q1), math.cos(q1), math.sin(q12), math.cos(q12)
        return np.array(
            [
                [-self.l1 * s1 - self.l2 * s12, -self.l2 * s12],
                [self.l1 * c1 + self.l2 * c12, self.l2 * c12],
            ]
        )

    def jacobian_dot(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """d/dt J(q)."""
        q1, q12 = q[0], q[0] + q[1]
        w1, w12 = qd[0], qd[0] + qd[1]
        s1, c1, s12, c12 = math.sin(q1), math.cos(q1), math.sin(q12), math.cos(q12)
        return np.array(
            [
                [-self.l1 * c1 * w1 - self.l2 * c12 * w12, -self.l2 * c12 * w12],
                [-self.l1 * s1 * w1 - self.l2 * s12 * w12, -self.l2 * s12 * w12],
            ]
        )

    def image(self, q: np.ndarray) -> np.ndarray:
        """x_s predicted from the joints, eq. (7) with (5) [px]."""
        return self.A @ self.fk(q) + np.asarray(self.beta_s)

    def base_from_image(self, x_s: np.ndarray) -> np.ndarray:
        """Inverse of eq. (7): base-plane position of an image point [m]."""
        return np.linalg.solve(self.A, np.asarray(x_s, float) - np.asarray(self.beta_s))
