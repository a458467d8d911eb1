"""The fixed overhead camera's model, eq. (7) of Dean-Leon et al., "Image-based adaptive
position/force control of a constrained robot" (section V, with the section X numbers)::

    x_s = alpha_h R(theta) x_b + beta_s,   alpha_h = alpha_s h,
    beta_s = O_si + alpha_h R(theta) O_vb,  R(theta) = [[c, -s], [s, c]]

alpha_s = 79729 px/m, h = -0.006 m (alpha_h = -478.374 px/m), theta = pi/2,
O_vb = [0.257, 0.017] m, O_si = [347, 266] px, hence

    u = 478.374 y_b + 355.13,   v = -478.374 x_b + 143.06.

Pixel convention (OpenCV): pixel centres at integer coordinates, (0, 0) is the centre of the
top-left pixel, u to the right, v down; the default image is 640 x 480 with the principal point
at its centre, (319.5, 239.5).

The one place this model lives: the plant (``visforce_sim.camera`` realises it as a MuJoCo
pinhole camera) and the trajectory designer (``visforce_control.trajectory``) both import it.
Nothing here imports rclpy or a simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CameraParams:
    """Eq. (7) parameters (section X) plus the image format of the simulated camera.

    Attributes:
        alpha_s: [px/m] alpha_s, 79729.
        h: [m] h, -0.006 (alpha_h = alpha_s h < 0: the image is rotated by pi, not mirrored).
        theta: [rad] image rotation theta, pi/2.
        O_vb: [m] (2,) O_vb, [0.257, 0.017].
        O_si: [px] (2,) O_si, [347, 266].
        width, height: [px] image size, 640 x 480.
        fovy_deg: [deg] vertical field of view of the MuJoCo camera; it sets the focal length
            and hence the camera height (45 deg: f = 579.4 px, H = 1.211 m). Any value gives
            the same eq. (7) on the marker plane; perspective off the plane changes with it.
    """

    alpha_s: float = 79729.0
    h: float = -0.006
    theta: float = math.pi / 2
    O_vb: tuple[float, float] = (0.257, 0.017)
    O_si: tuple[float, float] = (347.0, 266.0)
    width: int = 640
    height: int = 480
    fovy_deg: float = 45.0

    def validate(self, prefix: str = "camera") -> None:
        """Raise ValueError naming the first out-of-range field."""
        if not (math.isfinite(self.alpha_s) and self.alpha_s > 0):
            raise ValueError(f"{prefix}.alpha_s must be finite and > 0, got {self.alpha_s!r}")
        if not (math.isfinite(self.h) and self.h != 0):
            raise ValueError(f"{prefix}.h must be finite and non-zero, got {self.h!r}")
        if not math.isfinite(self.theta):
            raise ValueError(f"{prefix}.theta must be finite, got {self.theta!r}")
        for key in ("O_vb", "O_si"):
            v = getattr(self, key)
            if len(v) != 2 or not all(math.isfinite(x) for x in v):
                raise ValueError(f"{prefix}.{key} must be 2 finite numbers, got {v!r}")
        for key in ("width", "height"):
            v = getattr(self, key)
            if not (isinstance(v, int) and 16 <= v <= 4096):
                raise ValueError(f"{prefix}.{key} must be an integer in [16, 4096], got {v!r}")
        if not (1.0 <= self.fovy_deg <= 150.0):
            raise ValueError(f"{prefix}.fovy_deg must be in [1, 150] deg, got {self.fovy_deg!r}")

    @property
    def alpha_h(self) -> float:
        """[px/m] alpha_h = alpha_s h (eq. 7)."""
        return self.alpha_s * self.h

    @property
    def R(self) -> np.ndarray:
        """R(theta) in SO(2) (eq. 7)."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        return np.array([[c, -s], [s, c]])

    @property
    def beta_s(self) -> np.ndarray:
        """[px] beta_s = O_si + alpha_h R(theta) O_vb (section X)."""
        return np.asarray(self.O_si, float) + self.alpha_h * self.R @ np.asarray(self.O_vb, float)

    @property
    def principal_point(self) -> tuple[float, float]:
        """[px] (c_x, c_y) in the OpenCV convention: the image centre."""
        return ((self.width - 1) / 2.0, (self.height - 1) / 2.0)

    @property
    def focal_px(self) -> float:
        """[px] focal length f = (height / 2) / tan(fovy / 2) (square pixels)."""
        return (self.height / 2.0) / math.tan(math.radians(self.fovy_deg) / 2.0)


def project(params: CameraParams, x_b: np.ndarray) -> np.ndarray:
    """Eq. (7): image position x_s = alpha_h R(theta) x_b + beta_s of base-plane points.

    Args:
        x_b: [m] (2,) or (N, 2) positions in the base frame (extra columns, e.g. z, ignored).

    Returns:
        [px] (2,) or (N, 2) image positions (u, v).
    """
    x = np.asarray(x_b, dtype=float)[..., :2]
    return x @ (params.alpha_h * params.R).T + params.beta_s


def unproject(params: CameraParams, x_s: np.ndarray) -> np.ndarray:
    """Inverse of eq. (7): base-plane position x_b = R(theta)^T (x_s - beta_s) / alpha_h."""
    xs = np.asarray(x_s, dtype=float)[..., :2]
    return (xs - params.beta_s) @ params.R / params.alpha_h
