"""The fixed overhead camera: the paper's eq. (7) and the MuJoCo pinhole camera that realises it.

Eq. (7), Dean-Leon et al. section V, with the section X numbers::

    x_s = alpha_h R(theta) x_b + beta_s,   alpha_h = alpha_s h,
    beta_s = O_si + alpha_h R(theta) O_vb,  R(theta) = [[c, -s], [s, c]]

alpha_s = 79729 px/m, h = -0.006 m (alpha_h = -478.374 px/m), theta = pi/2,
O_vb = [0.257, 0.017] m, O_si = [347, 266] px, hence

    u = 478.374 y_b + 355.13,   v = -478.374 x_b + 143.06.

Pixel convention (OpenCV): pixel centres at integer coordinates, (0, 0) is the centre of the
top-left pixel, u to the right, v down; the default image is 640 x 480 with the principal point
at its centre, (319.5, 239.5).

Realisation. A pinhole camera looking straight down on the motion plane maps it by a similarity,
so eq. (7) holds exactly on the plane of the marker for the right pose: focal length
f = (height / 2) / tan(fovy / 2) px, height H = f / |alpha_h| above the marker plane, image axes
along the rows of sign(alpha_h) R(theta) (for theta = pi/2: image right = +base y = -world y,
image up = +base x = +world x, i.e. MuJoCo ``xyaxes="0 -1 0 1 0 0"``), centred above the
plane point whose eq. (7) pixel is the principal point. :class:`CameraModel` computes that pose
from the parameters and :meth:`CameraModel.apply_to_model` writes it into the MjModel at load
time, so parameters and rendering can never disagree. :meth:`CameraModel.project_world` is the
true perspective projection of any 3-D world point; on the marker plane it equals
:meth:`CameraModel.project` to rounding error (about 1e-12 px).

Nothing here imports rclpy.
"""

from __future__ import annotations

import math

import numpy as np

from visforce_models.camera import CameraParams, unproject


class CameraModel:
    """Eq. (7) and the pose of the MuJoCo pinhole camera that realises it exactly.

    Args:
        params: camera parameters.
        R_wb: (3, 3) rotation of the base frame in the world.
        p_wb: (3,) position of the base frame in the world.
        marker_z_b: [m] base-frame z of the marker plane (where eq. 7's scale holds).
    """

    def __init__(
        self,
        params: CameraParams,
        R_wb: np.ndarray,
        p_wb: np.ndarray,
        marker_z_b: float,
    ) -> None:
        params.validate()
        self.params = params
        self.R_wb = np.asarray(R_wb, float).reshape(3, 3)
        self.p_wb = np.asarray(p_wb, float).reshape(3)
        self.marker_z_b = float(marker_z_b)
        p = params
        M = math.copysign(1.0, p.alpha_h) * p.R  # x_s = |alpha_h| M x_b + beta_s
        ex_b = np.array([M[0, 0], M[0, 1], 0.0])  # image right, in base coordinates
        ey_b = np.array([-M[1, 0], -M[1, 1], 0.0])  # image up (v grows downwards)
        ex = self.R_wb @ ex_b
        ey = self.R_wb @ ey_b
        ez = np.cross(ex, ey)  # camera looks along -ez
        plane_normal_w = self.R_wb @ np.array([0.0, 0.0, -1.0])  # base -z, the marker's face
        if float(ez @ plane_normal_w) <= 0.0:
            raise ValueError(
                "camera: these eq. (7) parameters need a camera below the motion plane "
                "(a mirror image); the marker faces base -z"
            )
        self._A = p.alpha_h * p.R  # eq. (7) as x_s = A x_b + beta_s, cached for the 1 kHz path
        self._beta = p.beta_s
        self.f_px = p.focal_px
        self.cx, self.cy = p.principal_point
        self.distance = self.f_px / abs(p.alpha_h)  # [m] camera height above the marker plane
        x_b0 = unproject(p, np.array([self.cx, self.cy]))
        centre_w = self.p_wb + self.R_wb @ np.array([x_b0[0], x_b0[1], self.marker_z_b])
        #: camera position in the world, (3,)
        self.pos = centre_w + self.distance * ez
        #: camera orientation in the world: columns = camera x (right), y (up), z (backwards)
        self.xmat = np.column_stack([ex, ey, ez])
        self.quat = _mat2quat(self.xmat)

    # -- eq. (7) ---------------------------------------------------------------------------
    def project(self, x_b: np.ndarray) -> np.ndarray:
        """Eq. (7) of base-frame positions (2,) or (N, 2) -> pixels (u, v)."""
        return np.asarray(x_b, dtype=float)[..., :2] @ self._A.T + self._beta

    def unproject(self, x_s: np.ndarray) -> np.ndarray:
        """Inverse eq. (7): pixels -> base-plane positions."""
        return unproject(self.params, x_s)

    # -- pinhole ---------------------------------------------------------------------------
    def project_world(self, p_w: np.ndarray) -> np.ndarray:
        """True perspective projection of world points (3,) or (N, 3) with the MuJoCo camera.

        Returns pixels (u, v), OpenCV convention. Points behind the camera give NaN.
        """
        p = np.asarray(p_w, dtype=float)
        pc = (p - self.pos) @ self.xmat  # camera coordinates (x right, y up, z backwards)
        depth = -pc[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.cx + self.f_px * pc[..., 0] / depth
            v = self.cy - self.f_px * pc[..., 1] / depth
        out = np.stack([u, v], axis=-1)
        out[depth <= 0] = np.nan
        return out

    def world_from_base(self, p_b: np.ndarray) -> np.ndarray:
        """Base-frame points (3,) or (N, 3) -> world points."""
        return np.asarray(p_b, float) @ self.R_wb.T + self.p_wb

    @property
    def K(self) -> np.ndarray:
        """(3, 3) intrinsic matrix [[f, 0, c_x], [0, f, c_y], [0, 0, 1]]."""
        return np.array([[self.f_px, 0.0, self.cx], [0.0, self.f_px, self.cy], [0.0, 0.0, 1.0]])

    @property
    def camera_info(self) -> dict:
        """Fields of a sensor_msgs/CameraInfo: width, height, distortion_model, d, k, r, p.

        k, r, p are row-major flat lists (9, 9, 12); d = 5 zeros (plumb_bob, no distortion).
        """
        return camera_info_fields(self.K, self.params.width, self.params.height)

    def apply_to_model(self, model, camera: str = "overhead") -> None:
        """Write this pose and fovy into an MjModel's camera (pos, quat, fovy).

        The camera must be a child of the world body.
        """
        import mujoco

        cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if cid < 0:
            raise ValueError(f"camera: the model has no camera named {camera!r}")
        if model.cam_bodyid[cid] != 0:
            raise ValueError(f"camera: camera {camera!r} must be attached to the world body")
        model.cam_pos[cid] = self.pos
        model.cam_quat[cid] = self.quat
        model.cam_fovy[cid] = self.params.fovy_deg
        model.cam_mode[cid] = mujoco.mjtCamLight.mjCAMLIGHT_FIXED
        if hasattr(model, "cam_sensorsize"):
            model.cam_sensorsize[cid] = 0.0  # use fovy, not physical intrinsics


def _mat2quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix."""
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).ravel())
    return q


class CameraRenderer:
    """Renders the overhead camera's RGB frame for a given qpos, headless (MUJOCO_GL=egl).

    Owns its own MjData (and, created lazily on the first :meth:`render`, its own GL context),
    so it can run in a thread apart from the 1 kHz physics: the physics thread hands it a copy
    of ``qpos`` (``Station.render_qpos()``). Calls are serialised by a lock; use it from one
    thread at a time. Rendering costs about 5 ms per 640 x 480 frame (``python -m
    visforce_sim.bench_core``; llvmpipe, ``offsamples=0``, the floor's 0.25 m grid: see the model).

    Args:
        station_or_model: a ``Station`` (its ``model`` is used, camera pose already applied)
            or an ``mujoco.MjModel``.
        width, height: image size; default the camera parameters' (640 x 480).
        camera: camera name in the model.
    """

    def __init__(
        self,
        station_or_model,
        width: int | None = None,
        height: int | None = None,
        camera: str = "overhead",
    ) -> None:
        import threading

        import mujoco

        model = getattr(station_or_model, "model", station_or_model)
        if not isinstance(model, mujoco.MjModel):
            raise TypeError(
                f"CameraRenderer: expected a Station or mujoco.MjModel, got {type(model)!r}"
            )
        cam_model = getattr(station_or_model, "camera", None)
        if width is None:
            width = cam_model.params.width if cam_model is not None else 640
        if height is None:
            height = cam_model.params.height if cam_model is not None else 480
        self.model = model
        self.width = int(width)
        self.height = int(height)
        self.camera_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if self.camera_id < 0:
            raise ValueError(f"CameraRenderer: the model has no camera named {camera!r}")
        self._data = mujoco.MjData(model)
        self._renderer = None
        self._lock = threading.Lock()
        #: CameraInfo fields (dict, see CameraModel.camera_info), when built from a Station
        self.camera_info = cam_model.camera_info if cam_model is not None else None

    def render(self, qpos: np.ndarray) -> np.ndarray:
        """RGB uint8 image (height, width, 3) of the scene at joint positions ``qpos``."""
        import mujoco

        q = np.asarray(qpos, dtype=float)
        if q.shape != (self.model.nq,) or not np.all(np.isfinite(q)):
            raise ValueError(
                f"CameraRenderer.render: qpos must be {self.model.nq} finite numbers, got {q!r}"
            )
        with self._lock:
            if self._renderer is None:
                self._renderer = mujoco.Renderer(self.model, self.height, self.width)
            self._data.qpos[:] = q
            mujoco.mj_kinematics(self.model, self._data)
            mujoco.mj_camlight(self.model, self._data)
            self._renderer.update_scene(self._data, camera=self.camera_id)
            return self._renderer.render()

    def close(self) -> None:
        """Release the GL context (safe to call twice)."""
        with self._lock:
            if self._renderer is not None:
                self._renderer.close()
                self._renderer = None


def camera_info_fields(K: np.ndarray, width: int, height: int) -> dict:
    """Fields of a sensor_msgs/CameraInfo of an undistorted pinhole camera with intrinsics K:
    width, height, distortion_model, d, k, r, p (k, r, p row-major flat lists of 9, 9, 12;
    d = 5 zeros, plumb_bob)."""
    K = np.asarray(K, float)
    P = np.hstack([K, np.zeros((3, 1))])
    return {
        "width": width,
        "height": height,
        "distortion_model": "plumb_bob",
        "d": [0.0] * 5,
        "k": K.ravel().tolist(),
        "r": np.eye(3).ravel().tolist(),
        "p": P.ravel().tolist(),
    }
