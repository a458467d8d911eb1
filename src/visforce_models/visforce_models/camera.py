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
Nothing here imports rclpy or a simulator (:mod:`visforce_runtime.spec` is ROS-free).
"""

from __future__ import annotations

import math

import numpy as np

from visforce_runtime.spec import P, specified

#: Eq. (7) parameters (section X) plus the image format of the simulated camera
CAMERA_SPEC = (
    P("alpha_s", 79729.0, "alpha_s of eq. (7), the image scale (> 0)", 0.0, 1e8, unit="px/m"),
    P(
        "h",
        -0.006,
        "h of eq. (7), non-zero (alpha_h = alpha_s h < 0: the image is rotated by pi, not "
        "mirrored)",
        -1.0,
        1.0,
        unit="m",
    ),
    P("theta", math.pi / 2, "image rotation theta of eq. (7)", -6.3, 6.3, unit="rad"),
    P(
        "O_vb",
        (0.257, 0.017),
        "O_vb of eq. (7), base-plane offset",
        -10.0,
        10.0,
        length=2,
        unit="m",
    ),
    P("O_si", (347.0, 266.0), "O_si of eq. (7), image offset", -1e5, 1e5, length=2, unit="px"),
    P("width", 640, "image width", 16, 4096, unit="px"),
    P("height", 480, "image height", 16, 4096, unit="px"),
    P(
        "fovy_deg",
        45.0,
        "vertical field of view of the MuJoCo camera; it sets the focal length and hence the "
        "camera height (45 deg: f = 579.4 px, H = 1.211 m). Any value gives the same eq. (7) "
        "on the marker plane; perspective off the plane changes with it",
        1.0,
        150.0,
        unit="deg",
    ),
)


@specified(CAMERA_SPEC)
class CameraParams:
    """Eq. (7) parameters (section X) plus the image format of the simulated camera: the
    fields, defaults, ranges and units are :data:`CAMERA_SPEC` (alpha_s = 79729 px/m,
    h = -0.006 m, theta = pi/2, O_vb = [0.257, 0.017] m, O_si = [347, 266] px, 640 x 480,
    fovy 45 deg)."""

    def validate(self, prefix: str = "camera") -> None:
        """Raise ValueError naming the first malformed or out-of-range field (``prefix.name``)."""
        pre = f"{prefix}." if prefix else ""
        for p in self.SPEC:  # the table's types (an int width, numbers, ...)
            p.renamed(pre + p.name).coerce(getattr(self, p.name))
        self.check_ranges(pre)
        if not self.alpha_s > 0:
            raise ValueError(f"{pre}alpha_s must be finite and > 0, got {self.alpha_s!r}")
        if self.h == 0:
            raise ValueError(f"{pre}h must be finite and non-zero, got {self.h!r}")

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
