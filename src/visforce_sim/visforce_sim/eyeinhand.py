"""The eye-in-hand station of Gans et al. ("SIPVS") as a ROS-free MuJoCo core.

A Staubli TX90 (6-DOF) carries a camera on its wrist and servos on a planar target: a white
plate with four ArUco markers (OpenCV ``DICT_4X4_50``, ids 0..3, 2 x 2). The arm's kinematics
and inertial parameters are those of ROS-Industrial's ``staubli_experimental``
(``staubli_tx90_support/urdf/tx90_macro.xacro``; its joint limits come from the Staubli
instruction manual), written as the MJCF ``models/tx90_eyeinhand.xml``; the velocity limits
:data:`VELOCITY_LIMITS` are that file's too.

Frames. World: MuJoCo's, z up, the robot's ``base_link`` at the origin on the floor z = 0. Every
pose here is a rotation R_wx (columns: the frame's axes in the world) and a position p_wx [m]
in the world. The camera frame is the OPTICAL frame in OpenCV's convention: x right, y down,
z forward along the optical axis, origin at the optical centre; it is fixed to the flange
(link_6) by the hand-eye transform :meth:`EyeInHandStation.hand_eye` (R_fc = I, p_fc = 0.05 m
along flange z: see the MJCF). The MuJoCo ``<camera>`` ``wrist`` is that frame rotated 180
deg about x (MuJoCo cameras look along their -z with y up). Pixels: pinhole
u = f x / z + c_x, v = f y / z + c_y with c = ((W - 1) / 2, (H - 1) / 2), pixel centres at
integers (OpenCV), so (319.5, 239.5) for 640 x 480; square pixels, no distortion.

Target. Target frame: origin at the centre of the printed face, x = printed right, y =
printed up, z out of the face. Marker m sits in cell m of the 2 x 2 layout as printed (0 top
left, 1 top right, 2 bottom left, 3 bottom right), each with a white margin. Point ids are
``4 * m + c`` with c the corner in the order ``cv2.aruco`` reports them (0 top-left, 1
top-right, 2 bottom-right, 3 bottom-left of the marker as printed): 16 points. The texture is
drawn with OpenCV at load into a cache directory (:func:`cache_dir`), together with a copy
of the MJCF that refers to it and carries the configured target pose, target size and
camera intrinsics (:func:`prepare_model`); MuJoCo and Pinocchio load that copy.

Scene (defaults, :class:`EyeInHandConfig`). The floor is z = 0; the target is a 5 mm plate
on it, its printed face at z = 0.005 m. The goal camera looks straight down (optical axis
-z_world, image right = world -x, image down = world +y) from (0.45, 0, 0.605) m, so the
target plane's normal is its optical axis and d* = 0.6 m; the arm is then at q = (-6.4,
-0.2, 110.5, 0, 69.6, -6.4) deg, at least 34 deg from every range end. The target (0.2 m
square, 0.0703 m markers) is centred at (0.60, -0.19, 0.005) m, i.e. (-0.15, -0.19) m off
the goal's optical axis in the goal frame, and turned -30 deg about the goal's optical axis
(target rotvec (0, 0, -150 deg) in the world). Why not centred: a target centred under the
goal camera is not in view at the start of the paper's section-5 task (4 of 16 points and no
whole marker for a 0.3 m target; both paper tasks' translations are fixed in metres, so at
d* = 0.6 m they look the camera far away in opposite directions); this placement and size
keep all 16 points of both paper tasks (section 5: e_p = [0.12, -0.27, -0.16, 1.16, -0.54,
-2.44]; section 6: [-0.25, -0.20, -0.10, 0.5749, 0.0859, 1.0954]) in the image at their
start (at least 7.8 px from its border) and at the goal (35 px), with every marker
detected. The tasks' pose errors are unchanged. Beyond the horizon the image is black (no
skybox: it costs 2 ms a frame under llvmpipe). A frame renders in about 4-5 ms (640 x 480,
llvmpipe, one rasteriser thread).

Drive (one :meth:`EyeInHandStation.step` = one control period dt, 1 ms). Joint-velocity
interface, as a robot controller's: the command is clipped to the velocity limits, then to
the speed from which the reference can still stop at each range end under the acceleration
limit, rate-limited by the acceleration limits, integrated into a reference position
(semi-implicit Euler, as MuJoCo integrates) and clipped to the joint ranges; a stiff joint
servo tracks it: MuJoCo position actuators (kp, kv: omega = 150 rad/s, critically damped)
plus a feed-forward kv q_dot_ref + M(q) q_ddot_ref + Coriolis through ``qfrc_applied``, with
gravity cancelled by ``gravcomp`` on every moving body. The feed-forward is the model's own,
so the joints follow the reference to rounding (1e-15 rad). MuJoCo also enforces the ranges
as constraints, so a stop holds whatever the servo does. Joint torques are not limited (the
xacro's effort limits, 318 ... 11 N m, are far above what 10 rad/s^2 needs).

Outputs. :meth:`EyeInHandStation.joint_state` gives the true joint positions and velocities:
the TX90's encoders resolve far below a microradian, so no quantisation is modelled.
:meth:`EyeInHandStation.ground_truth` gives the truth for tests and reports only.

Nothing here imports rclpy.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import math
import os
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from visforce_models.model import model_path
from visforce_runtime.spec import P, specified

from .camera import camera_info_fields
from .station import _coerce, _nest, config_to_dict

__all__ = [
    "ACCELERATION_LIMITS",
    "EYEINHAND_SPEC",
    "PINHOLE_SPEC",
    "TARGET_SPEC",
    "CAMERA_NAME",
    "GOAL_Q",
    "JOINT_NAMES",
    "MODEL_FILE",
    "VELOCITY_LIMITS",
    "EyeInHandConfig",
    "EyeInHandGroundTruth",
    "EyeInHandStation",
    "IKError",
    "PinholeCamera",
    "PinholeParams",
    "TargetLayout",
    "TargetParams",
    "build_tx90_pinocchio_model",
    "cache_dir",
    "matrix_from_rotvec",
    "prepare_model",
    "rotvec_from_matrix",
]

MODEL_FILE = "tx90_eyeinhand.xml"
JOINT_NAMES: tuple[str, ...] = tuple(f"joint_{i}" for i in range(1, 7))
CAMERA_NAME = "wrist"  # the MuJoCo camera
FLANGE_SITE = "flange"  # link_6's frame (ROS-Industrial tool0)
CAMERA_SITE = "camera_optical"  # the optical frame (x right, y down, z forward)
TARGET_BODY = "target"
TARGET_FACE_GEOM = "target_face"
TARGET_PLATE_GEOM = "target_plate"
TEXTURE_NAME = "target"
MARKER_IDS: tuple[int, ...] = (0, 1, 2, 3)
#: [rad/s] the xacro's (datasheet) joint velocity limits: 400, 400, 430, 540, 475, 760 deg/s
VELOCITY_LIMITS: tuple[float, ...] = tuple(
    math.radians(v) for v in (400.0, 400.0, 430.0, 540.0, 475.0, 760.0)
)
#: [rad/s^2] default acceleration limits: our choice (the xacro gives none), 10 rad/s^2 per
#: joint, gentle next to the TX90's capability, ample for visual servoing
ACCELERATION_LIMITS: tuple[float, ...] = (10.0,) * 6
#: [rad] the default goal pose's configuration, (-6.38, -0.16, 110.54, 0, 69.62, -6.38) deg
#: (ik to 1e-13; by symmetry q4 = 0, q6 = q1 and q2 + q3 + q5 = pi)
GOAL_Q: tuple[float, ...] = (
    -0.111341014340964,
    -0.0027883811015878774,
    1.9292684652195573,
    0.0,
    1.2151125694718237,
    -0.111341014340964,
)
LIMIT_TOL = 1e-3  # [rad] at_joint_limit: within this of a range end
_TEXTURE_CELL_PX = 512  # texture pixels per marker cell (the plate is 2 x 2 cells)


# ---------------------------------------------------------------------------------- rotations
def matrix_from_rotvec(r: Any) -> np.ndarray:
    """Rodrigues: the rotation matrix exp([r]x) of a rotation vector r = u phi [rad]."""
    r = np.asarray(r, dtype=float).reshape(3)
    phi = math.sqrt(float(r @ r))
    K = np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
    if phi < 1e-6:
        a, b = 1.0 - phi * phi / 6.0, 0.5 - phi * phi / 24.0
    else:
        a, b = math.sin(phi) / phi, (1.0 - math.cos(phi)) / (phi * phi)
    return np.eye(3) + a * K + b * (K @ K)


def rotvec_from_matrix(R: Any) -> np.ndarray:
    """The rotation vector u phi [rad] (|phi| <= pi) of a rotation matrix; the same convention
    as ``visforce_control.servo.geometry.rotvec_from_matrix`` (eq. 11 of Gans et al.: at
    exactly phi = pi the representative with u_z >= 0 and phi = -pi)."""
    R = np.asarray(R, dtype=float).reshape(3, 3)
    c = max(-1.0, min(1.0, 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)))
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    s = 0.5 * math.sqrt(float(w @ w))
    phi = math.atan2(s, c)
    if phi < 1e-6:
        return 0.5 * w * (1.0 + phi * phi / 6.0)
    if math.pi - phi > 1e-4:
        return w * (phi / (2.0 * s))
    B = 0.5 * (R + R.T) - c * np.eye(3)
    u = B[int(np.argmax(np.diag(B)))].copy()
    u /= np.linalg.norm(u)
    if u @ w < 0.0:
        u = -u
    if math.pi - phi < 1e-9:
        return -math.pi * (u if u[2] >= 0.0 else -u)
    return u * phi


def _mat2quat(R: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).ravel())
    return q


# ---------------------------------------------------------------------------------- config
#: Intrinsics of the wrist camera (square pixels, principal point at the image centre)
PINHOLE_SPEC = (
    P("width", 640, "image width", 16, 4096, unit="px"),
    P("height", 480, "image height", 16, 4096, unit="px"),
    P(
        "focal_px",
        400.0,
        "focal length f; the vertical field of view 2 atan((H / 2) / f) must be in [1, 150] "
        "deg (400: 61.93 deg vertical, 77.3 deg horizontal)",
        50.0,
        4000.0,
        unit="px",
    ),
)


@specified(PINHOLE_SPEC)
class PinholeParams:
    """Intrinsics of the wrist camera (square pixels, principal point at the image centre):
    the fields, defaults, ranges and units are :data:`PINHOLE_SPEC`."""

    def validate(self, prefix: str = "camera") -> None:
        """Raise ValueError naming the first out-of-range field."""
        for p in self.SPEC:  # the table's types
            p.renamed(f"{prefix}.{p.name}").coerce(getattr(self, p.name))
        self.check_ranges(f"{prefix}.")
        fovy = 2.0 * math.degrees(math.atan(0.5 * self.height / self.focal_px))
        if not 1.0 <= fovy <= 150.0:
            raise ValueError(
                f"{prefix}.focal_px must give a vertical field of view in [1, 150] deg, "
                f"got {self.focal_px!r}"
            )

    @property
    def fovy_deg(self) -> float:
        """[deg] vertical field of view of the MuJoCo camera, 2 atan((H / 2) / f)."""
        return 2.0 * math.degrees(math.atan(0.5 * self.height / self.focal_px))

    @property
    def principal_point(self) -> tuple[float, float]:
        """[px] (c_x, c_y), the image centre in OpenCV's pixel-centre convention."""
        return ((self.width - 1) / 2.0, (self.height - 1) / 2.0)

    @property
    def K(self) -> np.ndarray:
        """(3, 3) intrinsic matrix [[f, 0, c_x], [0, f, c_y], [0, 0, 1]] [px]."""
        cx, cy = self.principal_point
        f = float(self.focal_px)
        return np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])


#: The planar target: pose in the world and size (see the module doc for its frame)
TARGET_SPEC = (
    P(
        "position",
        (0.60, -0.19, 0.005),
        "centre of the target's printed face in the world",
        -5.0,
        5.0,
        length=3,
        unit="m",
    ),
    P(
        "rotvec",
        (0.0, 0.0, math.radians(-150.0)),
        "rotation vector of the target frame in the world (x printed right, y printed up, z "
        "out of the face)",
        -6.3,
        6.3,
        length=3,
        unit="rad",
    ),
    P("size", 0.2, "side of the square target plate", 0.02, 2.0, unit="m"),
    P(
        "marker_size",
        0.07,
        "side of each ArUco marker (its black border included), in [0.1, 0.45] x size; "
        "rounded to the texture's bit grid (TargetLayout.marker_side)",
        0.002,
        0.9,
        unit="m",
    ),
)


@specified(TARGET_SPEC)
class TargetParams:
    """The planar target: pose in the world and size (see the module doc for its frame):
    the fields, defaults, ranges and units are :data:`TARGET_SPEC`."""

    def validate(self, prefix: str = "target") -> None:
        """Raise ValueError naming the first out-of-range field."""
        for p in self.SPEC:  # the table's types
            p.renamed(f"{prefix}.{p.name}").coerce(getattr(self, p.name))
        self.check_ranges(f"{prefix}.")
        hi = 0.45 * self.size  # a white margin of at least 5 % of a cell on every side
        if not 0.1 * self.size <= self.marker_size <= hi:
            raise ValueError(
                f"{prefix}.marker_size must be in [0.1, 0.45] x size = [{0.1 * self.size:g}, "
                f"{hi:g}] m, got {self.marker_size!r}"
            )


#: Every parameter of the eye-in-hand station (the nested camera and target come from
#: PINHOLE_SPEC and TARGET_SPEC)
EYEINHAND_SPEC = (
    P(
        "model_path",
        "",
        "MJCF of the station (empty: the installed tx90_eyeinhand.xml)",
        read_only=True,
    ),
    P("dt", 0.001, "control period = one step = the physics timestep", 1e-4, 0.01, unit="s"),
    P(
        "initial_q",
        GOAL_Q,
        "joint positions at start and reset (default: the default goal pose's configuration, "
        "GOAL_Q; the sim node starts here with start_from q)",
        -6.3,
        6.3,
        length=6,
        unit="rad",
    ),
    P(
        "velocity_limits",
        VELOCITY_LIMITS,
        "joint velocity limits of the drive (default: the TX90 datasheet's)",
        0.01,
        20.0,
        length=6,
        unit="rad/s",
    ),
    P(
        "acceleration_limits",
        ACCELERATION_LIMITS,
        "joint acceleration limits of the drive (default 10: a choice, see ACCELERATION_LIMITS)",
        0.01,
        1000.0,
        length=6,
        unit="rad/s^2",
    ),
    P(
        "goal_position",
        (0.45, 0.0, 0.605),
        "optical centre of the goal camera in the world",
        -5.0,
        5.0,
        length=3,
        unit="m",
    ),
    P(
        "goal_rotvec",
        (0.0, math.pi, 0.0),
        "rotation vector of the goal camera's optical frame in the world (default: looking "
        "straight down, image right = world -x)",
        -6.3,
        6.3,
        length=3,
        unit="rad",
    ),
    P(
        "render",
        True,
        "a camera image is wanted (a node then starts a renderer; the core renders only when "
        "asked, EyeInHandStation.render)",
    ),
)


@specified(EYEINHAND_SPEC, nested={"camera": PinholeParams, "target": TargetParams})
class EyeInHandConfig:
    """Every parameter of the eye-in-hand station, with the documented defaults: the fields,
    defaults, ranges and units are :data:`EYEINHAND_SPEC`, then the nested ``camera``
    (:class:`PinholeParams`) and ``target`` (:class:`TargetParams`). ``params()`` gives them
    as ROS parameters, nested ones dotted (``target.size``)."""

    def validate(self) -> None:
        """Raise ValueError naming the first malformed or out-of-range key."""
        for p in self.SPEC:  # the table's types
            p.coerce(getattr(self, p.name))
        self.check_ranges()
        self.camera.validate("camera")
        self.target.validate("target")
        R_wg = matrix_from_rotvec(self.goal_rotvec)
        n_w = matrix_from_rotvec(self.target.rotvec)[:, 2]
        p = np.asarray(self.target.position) - np.asarray(self.goal_position)
        if float(n_w @ p) >= 0.0 or float(R_wg[:, 2] @ n_w) >= 0.0:
            raise ValueError(
                "goal_position/goal_rotvec: the goal camera must be in front of the target's "
                "printed face and look towards it"
            )

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> EyeInHandConfig:
        """Build from a (nested) mapping, e.g. ROS parameters or YAML.

        Sub-sections ``camera`` and ``target`` are mappings, or use dotted keys as ROS
        parameter names do (``{"target.size": 0.3}``). Lists become tuples. Unknown keys,
        wrong types and out-of-range values raise ValueError naming the key.
        """
        d = _nest(d)
        if not isinstance(d, Mapping):
            raise ValueError(f"EyeInHandConfig: expected a mapping, got {type(d).__name__}")
        defaults = cls()
        names = [f.name for f in dataclasses.fields(cls)]
        kwargs: dict[str, Any] = {}
        for key, value in d.items():
            if key not in names:
                raise ValueError(
                    f"unknown key {key!r} (known in EyeInHandConfig: {', '.join(names)})"
                )
            kwargs[key] = _coerce(str(key), value, getattr(defaults, key))
        cfg = cls(**kwargs)
        cfg.validate()
        return cfg

    def to_dict(self) -> dict[str, Any]:
        """Nested plain dict (tuples as lists), the inverse of :meth:`from_dict`."""
        return config_to_dict(self)


# ---------------------------------------------------------------------------------- camera
class PinholeCamera:
    """The wrist camera's pinhole model (intrinsics only; the pose comes from the station).

    Mirrors :class:`visforce_sim.camera.CameraModel`'s ``params`` and ``camera_info``, so a
    :class:`visforce_sim.camera.CameraRenderer` built from the station picks the image size
    and the CameraInfo from it.
    """

    def __init__(self, params: PinholeParams) -> None:
        params.validate()
        self.params = params
        self.f_px = float(params.focal_px)
        self.cx, self.cy = params.principal_point
        self._c = np.array([self.cx, self.cy])
        self._u_max = params.width - 0.5
        self._v_max = params.height - 0.5

    @property
    def K(self) -> np.ndarray:
        """(3, 3) intrinsic matrix [px]."""
        return self.params.K

    @property
    def camera_info(self) -> dict:
        """Fields of a sensor_msgs/CameraInfo: width, height, distortion_model, d, k, r, p.

        k, r, p are row-major flat lists (9, 9, 12); d = 5 zeros (plumb_bob, no distortion).
        """
        return camera_info_fields(self.K, self.params.width, self.params.height)

    def project(self, P_c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Project optical-frame points (N, 3) [m].

        Returns:
            (pixels (N, 2) [px] (NaN for points not in front, z <= 0), depths z (N,) [m],
            in_view (N,) bool: z > 0 and inside the image, -0.5 <= u <= W - 0.5 and
            -0.5 <= v <= H - 0.5, i.e. on the sensor's area).
        """
        P = np.asarray(P_c, dtype=float).reshape(-1, 3)
        z = P[:, 2].copy()
        front = z > 0.0
        px = P[:, :2] * (self.f_px / np.where(front, z, np.nan))[:, None]  # NaN if z <= 0
        px += self._c
        u, v = px[:, 0], px[:, 1]
        in_view = front & (u >= -0.5) & (u <= self._u_max) & (v >= -0.5) & (v <= self._v_max)
        return px, z, in_view


# ---------------------------------------------------------------------------------- target
@dataclass(frozen=True)
class TargetLayout:
    """The target's texture and the 16 points in the target frame.

    Attributes:
        size: [m] plate side.
        marker_side: [m] actual marker side (the requested one rounded to the texture's grid).
        texture_px: texture side [px]; the texture maps onto the face x in [-size/2,
            size/2] (left to right), y in [size/2, -size/2] (top row to bottom row).
        ids: (16,) point ids 4 m + c.
        points: [m] (16, 3) the points in the target frame (z = 0), in id order.
    """

    size: float
    marker_side: float
    texture_px: int
    ids: np.ndarray
    points: np.ndarray

    @classmethod
    def from_params(cls, p: TargetParams) -> TargetLayout:
        """The layout of a :class:`TargetParams` (no image drawn)."""
        cell = _TEXTURE_CELL_PX
        n = 2 * cell
        bits = max(1, round(p.marker_size / (0.5 * p.size) * cell / 6.0))  # px per marker bit
        mk = 6 * bits  # 4 x 4 data bits + the 1-bit black border on each side
        margin = (cell - mk) // 2
        s = p.size / n  # [m] per texture pixel
        ids, pts = [], []
        for m in MARKER_IDS:
            c0 = (m % 2) * cell + margin  # texture column / row of the marker's top-left
            r0 = (m // 2) * cell + margin
            for k, (dc, dr) in enumerate(((0, 0), (mk, 0), (mk, mk), (0, mk))):
                ids.append(4 * m + k)
                pts.append([-0.5 * p.size + (c0 + dc) * s, 0.5 * p.size - (r0 + dr) * s, 0.0])
        return cls(
            size=float(p.size),
            marker_side=mk * s,
            texture_px=n,
            ids=np.array(ids, dtype=np.int64),
            points=np.array(pts, dtype=float),
        )

    def texture(self) -> np.ndarray:
        """The plate's image (texture_px, texture_px) uint8 grey, white with the 4 markers."""
        import cv2

        cell = _TEXTURE_CELL_PX
        mk = round(self.marker_side / self.size * self.texture_px)
        margin = (cell - mk) // 2
        img = np.full((self.texture_px, self.texture_px), 255, np.uint8)
        dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
        for m in MARKER_IDS:
            c0 = (m % 2) * cell + margin
            r0 = (m // 2) * cell + margin
            img[r0 : r0 + mk, c0 : c0 + mk] = cv2.aruco.generateImageMarker(dictionary, m, mk, 1)
        return img


def cache_dir() -> Path:
    """Where generated textures and model copies go: ``$VISFORCE_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/visforce`` or ``~/.cache/visforce``, else the temp directory's
    ``visforce-<uid>`` (the first that can be written)."""
    cands: list[Path] = []
    if os.environ.get("VISFORCE_CACHE_DIR"):
        cands.append(Path(os.environ["VISFORCE_CACHE_DIR"]))
    xdg = os.environ.get("XDG_CACHE_HOME")
    cands.append(Path(xdg) / "visforce" if xdg else Path.home() / ".cache" / "visforce")
    cands.append(Path(tempfile.gettempdir()) / f"visforce-{os.getuid()}")
    for c in cands:
        try:
            c.mkdir(parents=True, exist_ok=True)
            if os.access(c, os.W_OK):
                return c
        except OSError:
            continue
    raise OSError(f"no writable cache directory among {[str(c) for c in cands]}")


def _write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` unless it already holds exactly that (atomic rename)."""
    if path.is_file() and path.read_bytes() == data:
        return
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def prepare_model(cfg: EyeInHandConfig) -> tuple[Path, TargetLayout]:
    """Write the target texture (PNG, OpenCV) and a copy of the MJCF that uses it into
    :func:`cache_dir`; return the copy's path and the target layout.

    The copy carries the configured target pose and size and the camera's fovy and image
    size. File names hold a hash of their contents, so processes share them safely.
    """
    import cv2

    src = Path(cfg.model_path) if cfg.model_path else model_path(MODEL_FILE)
    try:
        root = ET.parse(src).getroot()
    except (OSError, ET.ParseError) as e:
        raise ValueError(f"model_path: cannot read {str(src)!r}: {e}") from e
    layout = TargetLayout.from_params(cfg.target)
    ok, png = cv2.imencode(".png", layout.texture())
    if not ok:  # pragma: no cover - OpenCV always encodes a uint8 image
        raise RuntimeError("cannot encode the target texture")
    png_bytes = png.tobytes()
    out = cache_dir()
    tex_path = out / f"aruco_target_{hashlib.sha256(png_bytes).hexdigest()[:16]}.png"
    _write_atomic(tex_path, png_bytes)

    def find(tag: str, name: str) -> ET.Element:
        for el in root.iter(tag):
            if el.get("name") == name:
                return el
        raise ValueError(f"model_path: {str(src)!r} has no <{tag} name={name!r}>")

    find("texture", TEXTURE_NAME).set("file", str(tex_path))
    t = cfg.target
    body = find("body", TARGET_BODY)
    body.set("pos", " ".join(repr(float(x)) for x in t.position))
    body.set("quat", " ".join(repr(float(x)) for x in _mat2quat(matrix_from_rotvec(t.rotvec))))
    body.attrib.pop("euler", None)
    body.attrib.pop("axisangle", None)
    h = 0.5 * t.size
    find("geom", TARGET_FACE_GEOM).set("size", f"{h!r} {h!r} {t.size!r}")
    plate = find("geom", TARGET_PLATE_GEOM)
    thick = plate.get("size", "0 0 0.0025").split()[2]
    plate.set("size", f"{h!r} {h!r} {thick}")
    find("camera", CAMERA_NAME).set("fovy", repr(cfg.camera.fovy_deg))
    vis = root.find("visual")
    if vis is None:
        vis = ET.SubElement(root, "visual")
    glob = vis.find("global")
    if glob is None:
        glob = ET.SubElement(vis, "global")
    glob.set("offwidth", str(max(cfg.camera.width, int(glob.get("offwidth", "0")))))
    glob.set("offheight", str(max(cfg.camera.height, int(glob.get("offheight", "0")))))
    xml = ET.tostring(root, encoding="unicode").encode()
    xml_path = out / f"tx90_eyeinhand_{hashlib.sha256(xml).hexdigest()[:16]}.xml"
    _write_atomic(xml_path, xml)
    return xml_path, layout


def build_tx90_pinocchio_model(cfg_or_path: EyeInHandConfig | str | os.PathLike | None = None):
    """Pinocchio model of the TX90 and its camera from the station's MJCF.

    Pinocchio's universe frame is MuJoCo's world (``base_link`` sits at the origin). Gravity
    is the MJCF's ``<option gravity>``, read from the XML here (MuJoCo's default (0, 0, -9.81)
    if absent), since Pinocchio's MJCF parser ignores that option. Frames ``flange`` (link_6)
    and ``camera_optical`` (the optical frame) come from the MJCF's sites
    (``model.getFrameId``). Only the robot is parsed (Pinocchio takes the first body of the
    worldbody, so the robot must come first); the camera body's 0.12 kg is lumped into
    link_6's inertia. The source MJCF works too (Pinocchio does not open the texture).

    Args:
        cfg_or_path: an :class:`EyeInHandConfig` (the model copy of :func:`prepare_model`),
            a path to an MJCF, or None (the default config).

    Returns:
        pinocchio.Model
    """
    import pinocchio as pin

    if cfg_or_path is None or isinstance(cfg_or_path, EyeInHandConfig):
        path = prepare_model(cfg_or_path or EyeInHandConfig())[0]
    else:
        path = Path(cfg_or_path)
    model = pin.buildModelFromMJCF(str(path))
    names = [model.names[j] for j in range(1, model.njoints)]
    if tuple(names) != JOINT_NAMES:
        raise ValueError(f"{path}: Pinocchio found joints {names}, expected {list(JOINT_NAMES)}")
    for f in (FLANGE_SITE, CAMERA_SITE):
        if not model.existFrame(f):
            raise ValueError(f"{path}: no frame {f!r} in the Pinocchio model")
    option = ET.parse(path).getroot().find("option")
    g = option.get("gravity") if option is not None else None
    gravity = np.array([float(x) for x in g.split()]) if g else np.array([0.0, 0.0, -9.81])
    model.gravity = pin.Motion(gravity, np.zeros(3))
    return model


class IKError(RuntimeError):
    """:meth:`EyeInHandStation.ik` found no configuration within the joint ranges."""


# ---------------------------------------------------------------------------------- truth
@dataclass
class EyeInHandGroundTruth:
    """The simulator's truth at ``time`` (for tests and reports; never for controllers).

    Attributes:
        time: [s] sim time; k: step index.
        q, q_dot: [rad], [rad/s] (6,) true joint positions and velocities.
        q_ref, qd_ref: [rad], [rad/s] (6,) the servo's reference (integrated command).
        at_joint_limit: (6,) bool, within 1 mrad of a range end.
        camera_in_goal: (R, t): the pose of the current camera (optical) frame in the goal
            camera frame, p_goal = R p_current + t (R (3, 3), t [m] (3,)); the paper's pose
            error is e_p = [t, u phi(R)] (:attr:`pose_error`, eq. 11).
        d_star: [m] distance of the target plane from the goal camera along its normal.
        feature_ids: (16,) point ids, 4 marker_id + corner.
        pixels: [px] (16, 2) pinhole projection (u, v) of the points with K (NaN if z <= 0).
        depths: [m] (16,) z_j of the points in the current camera frame.
        in_view: (16,) bool, in front of the camera and inside the image.
    """

    time: float
    k: int
    q: np.ndarray
    q_dot: np.ndarray
    q_ref: np.ndarray
    qd_ref: np.ndarray
    at_joint_limit: np.ndarray
    camera_in_goal: tuple[np.ndarray, np.ndarray]
    d_star: float
    feature_ids: np.ndarray
    pixels: np.ndarray
    depths: np.ndarray
    in_view: np.ndarray

    @property
    def pose_error(self) -> np.ndarray:
        """e_p = [x (m), u phi (rad)] (6,) of ``camera_in_goal`` (eq. 11)."""
        R, t = self.camera_in_goal
        return np.concatenate([t, rotvec_from_matrix(R)])


# ---------------------------------------------------------------------------------- station
class EyeInHandStation:
    """MuJoCo world of the eye-in-hand station with its velocity-controlled drive.

    Args:
        cfg: configuration (defaults if None); validated.

    Attributes:
        joint_names: ("joint_1", ..., "joint_6").
        model, data: the MuJoCo model and live data (treat ``data`` as read-only; hand
            :meth:`render_qpos` to a renderer).
        model_file: the MJCF copy actually loaded (see :func:`prepare_model`).
        camera: :class:`PinholeCamera` (intrinsics, ``camera_info``).
        layout: :class:`TargetLayout`.
        q_min, q_max: [rad] (6,) joint ranges; v_max [rad/s], a_max [rad/s^2] (6,) limits.
        k: steps since reset.
    """

    joint_names: tuple[str, ...] = JOINT_NAMES

    def __init__(self, cfg: EyeInHandConfig | None = None) -> None:
        cfg = cfg if cfg is not None else EyeInHandConfig()
        cfg.validate()
        self.cfg = cfg
        path, self.layout = prepare_model(cfg)
        self.model_file = path
        try:
            m = mujoco.MjModel.from_xml_path(str(path))
        except ValueError as e:
            raise ValueError(f"model_path: cannot load {str(path)!r}: {e}") from e
        self._check_model(m, str(cfg.model_path or MODEL_FILE))
        m.opt.timestep = cfg.dt
        self.model = m
        self.data = mujoco.MjData(m)
        self._scratch = mujoco.MjData(m)
        self.camera = PinholeCamera(cfg.camera)
        self._cam_site = m.site(CAMERA_SITE).id
        self._flange_site = m.site(FLANGE_SITE).id
        self.q_min = m.jnt_range[:, 0].copy()
        self.q_max = m.jnt_range[:, 1].copy()
        self.v_max = np.array(cfg.velocity_limits, dtype=float)
        self.a_max = np.array(cfg.acceleration_limits, dtype=float)
        self._dt, self._inv_dt = float(cfg.dt), 1.0 / cfg.dt
        self._adt = self.a_max * cfg.dt
        self._lo_a, self._lo_v = -self._adt, -self.v_max
        self._adt12 = np.tile(self._adt, 2)
        self._inv_adt2 = np.tile(1.0 / (self.a_max * cfg.dt * cfg.dt), 2)
        self._dist = np.zeros(12)
        self._kv = -m.actuator_biasprm[:, 2].copy()  # position servo: bias = -kp q - kv q_dot
        # goal and target, world frame
        self.R_wg = matrix_from_rotvec(cfg.goal_rotvec)
        self.p_wg = np.array(cfg.goal_position, dtype=float)
        self.R_wt = matrix_from_rotvec(cfg.target.rotvec)
        self.p_wt = np.array(cfg.target.position, dtype=float)
        self._points_w = self.layout.points @ self.R_wt.T + self.p_wt
        n_w = self.R_wt[:, 2]
        self._d_star = float(abs(n_w @ (self.p_wt - self.p_wg)))
        self._pin = None  # (model, data, camera frame id), built on the first ik()
        self._goal_q: np.ndarray | None = None
        self._renderer = None
        self._Ma = np.zeros(m.nv)
        self.k = 0
        self.reset()

    @staticmethod
    def _check_model(m: mujoco.MjModel, path: str) -> None:
        if m.nq != 6 or m.nv != 6 or m.nu != 6:
            raise ValueError(f"model_path: {path!r} must have 6 hinge joints and 6 actuators")
        for i, name in enumerate(JOINT_NAMES):
            if m.joint(i).name != name:
                raise ValueError(f"model_path: joint {i} of {path!r} must be named {name!r}")
            if m.jnt_type[i] != mujoco.mjtJoint.mjJNT_HINGE or not m.jnt_limited[i]:
                raise ValueError(f"model_path: {name} of {path!r} must be a hinge with a range")
            if m.actuator_trnid[i, 0] != i or m.actuator_biasprm[i, 1] >= 0.0:
                raise ValueError(
                    f"model_path: actuator {i} of {path!r} must be a position servo on {name}"
                )
        for kind, name in (
            ("site", FLANGE_SITE),
            ("site", CAMERA_SITE),
            ("camera", CAMERA_NAME),
            ("body", TARGET_BODY),
        ):
            try:
                getattr(m, kind)(name)
            except KeyError as e:
                raise ValueError(f"model_path: {path!r} has no {kind} {name!r}") from e

    # ------------------------------------------------------------------ simulation
    @property
    def time(self) -> float:
        """[s] sim time, k dt since the last reset."""
        return self.k * self.cfg.dt

    def reset(self, q0: Any = None) -> None:
        """Restart at t = 0, at rest, at joint positions q0 [rad] (default cfg.initial_q).

        Raises:
            ValueError: q0 is not 6 finite numbers inside the joint ranges.
        """
        name = "initial_q" if q0 is None else "q0"
        q0 = self._vec6(name, self.cfg.initial_q if q0 is None else q0)
        if np.any(q0 < self.q_min) or np.any(q0 > self.q_max):
            raise ValueError(
                f"{name} {q0.tolist()} outside the joint ranges "
                f"{np.column_stack([self.q_min, self.q_max]).tolist()}"
            )
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        # views of MjData's fixed buffers (each attribute access builds a new view)
        self._ctrl, self._qfa = d.ctrl, d.qfrc_applied
        self._bias, self._gravcomp = d.qfrc_bias, d.qfrc_gravcomp
        d.qpos[:] = q0
        d.ctrl[:] = q0
        mujoco.mj_forward(m, d)
        self._q_ref = q0.copy()
        self._v_ref = np.zeros(6)
        self.k = 0

    @staticmethod
    def _vec6(name: str, v: Any) -> np.ndarray:
        try:
            a = np.array(v, dtype=float)
        except (TypeError, ValueError) as e:
            raise ValueError(f"{name} must be 6 finite numbers, got {v!r}") from e
        if a.shape != (6,):
            raise ValueError(f"{name} must be 6 numbers (one per joint), got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} must be finite, got {a.tolist()}")
        return a

    def step(self, qd_cmd: Any) -> None:
        """Advance one control period with the joint velocity command ``qd_cmd`` [rad/s] (6,).

        The command is clipped to the velocity limits and to the speed from which the
        reference can still stop at each range end under the acceleration limit
        (:meth:`_v_stop`), rate-limited by the acceleration limits (|delta v| <= a_max dt),
        integrated into the reference position and clipped to the ranges (rounding only: a
        reference that reaches a range end rests there). The servo then tracks the reference
        for one physics step.

        Raises:
            ValueError: qd_cmd is not 6 finite numbers (the node's watchdog rejects those
                first).
        """
        if type(qd_cmd) is np.ndarray and qd_cmd.dtype == np.float64:
            a = qd_cmd
        else:
            try:
                a = np.asarray(qd_cmd, dtype=float)
            except (TypeError, ValueError) as e:
                raise ValueError(
                    f"qd_cmd must be 6 joint velocities [rad/s], got {qd_cmd!r}: {e}"
                ) from None
        if a.shape != (6,):
            raise ValueError(
                f"qd_cmd must be 6 joint velocities [rad/s], got shape {np.shape(qd_cmd)}"
            )
        if not np.isfinite(a).all():
            raise ValueError(f"qd_cmd must be finite, got {a.tolist()}")
        m, d = self.model, self.data
        q_ref, v_ref, dist = self._q_ref, self._v_ref, self._dist
        np.subtract(self.q_max, q_ref, out=dist[:6])
        np.subtract(q_ref, self.q_min, out=dist[6:])
        v_stop = self._v_stop(dist)
        # velocity limit, then the braking envelope, then the acceleration limit
        v = np.minimum(np.maximum(a, self._lo_v), self.v_max)
        v = np.maximum(np.minimum(v, v_stop[:6]), -v_stop[6:])
        v_new = v_ref + np.minimum(np.maximum(v - v_ref, self._lo_a), self._adt)
        q_new = q_ref + self._dt * v_new
        if (q_new > self.q_max).any() or (q_new < self.q_min).any():  # rounding: land on it
            q_new = np.minimum(np.maximum(q_new, self.q_min), self.q_max)
            v_new = (q_new - q_ref) * self._inv_dt
        a_ref = (v_new - v_ref) * self._inv_dt
        # servo for this step: ctrl = the current reference; feed-forward with the state at
        # the start of the step (implicitfast: the actuators' kv acts on the new velocity, so
        # kv v_new makes q_dot_{k+1} = v_new, q_{k+1} = q_ref_{k+1} for exact tracking)
        mujoco.mj_mulM(m, d, self._Ma, a_ref)
        self._ctrl[:] = q_ref
        ff = self._qfa
        np.multiply(self._kv, v_new, out=ff)
        ff += self._Ma
        ff += self._bias
        ff -= self._gravcomp
        mujoco.mj_step2(m, d)
        mujoco.mj_forward(m, d)
        self._q_ref = q_new
        self._v_ref = v_new
        self.k += 1

    def _v_stop(self, dist: np.ndarray) -> np.ndarray:
        """[rad/s] (12,) the fastest reference velocity from which the discrete reference,
        slowing by a_max dt per step (positions advancing by the new velocity times dt),
        stops within ``dist`` [rad] (12,: the distances to the upper, then the lower range
        ends) of travel.

        From v = m a dt the reference covers a dt^2 ((f + 1) m - f (f + 1) / 2), f = floor(m),
        before it rests; inverted: with x = dist / (a dt^2), f = floor(sqrt(1/4 + 2 x) - 1/2)
        and m = x / (f + 1) + f / 2. Following it, m falls by exactly 1 per step and the last
        step lands on the range end, so the stop obeys the acceleration limit to the end.
        """
        x = np.maximum(dist, 0.0) * self._inv_adt2
        f = np.floor(np.sqrt(0.25 + 2.0 * x) - 0.5)
        return (x / (f + 1.0) + 0.5 * f) * self._adt12

    # ------------------------------------------------------------------ outputs
    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """(q [rad], q_dot [rad/s]) (6,) of the true joints (no encoder quantisation: the
        TX90's encoders resolve far below a microradian)."""
        return self.data.qpos.copy(), self.data.qvel.copy()

    def render_qpos(self) -> np.ndarray:
        """Copy of qpos, for a :class:`~visforce_sim.camera.CameraRenderer` elsewhere."""
        return self.data.qpos.copy()

    def camera_pose(self, q: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """(R_wc (3, 3), p_wc [m] (3,)): the optical frame in the world, now or at q [rad]."""
        d = self.data if q is None else self._kin(q)
        return (
            d.site_xmat[self._cam_site].reshape(3, 3).copy(),
            d.site_xpos[self._cam_site].copy(),
        )

    def flange_pose(self, q: Any = None) -> tuple[np.ndarray, np.ndarray]:
        """(R_wf, p_wf [m]): the flange (link_6) frame in the world, now or at q [rad]."""
        d = self.data if q is None else self._kin(q)
        return (
            d.site_xmat[self._flange_site].reshape(3, 3).copy(),
            d.site_xpos[self._flange_site].copy(),
        )

    def hand_eye(self) -> tuple[np.ndarray, np.ndarray]:
        """(R_fc, p_fc [m]): the optical frame in the flange frame (fixed; from the MJCF)."""
        R_wf, p_wf = self.flange_pose(np.zeros(6))
        R_wc, p_wc = self.camera_pose(np.zeros(6))
        return R_wf.T @ R_wc, R_wf.T @ (p_wc - p_wf)

    @property
    def camera_info(self) -> dict:
        """CameraInfo fields of the wrist camera (see :attr:`PinholeCamera.camera_info`)."""
        return self.camera.camera_info

    def goal_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(R_wg, p_wg [m]): the goal camera's optical frame in the world."""
        return self.R_wg.copy(), self.p_wg.copy()

    @property
    def d_star(self) -> float:
        """[m] distance of the target plane from the goal camera, along its normal."""
        return self._d_star

    def target_points(self) -> tuple[np.ndarray, np.ndarray]:
        """(ids (16,), world points [m] (16, 3)) in id order 4 marker_id + corner."""
        return self.layout.ids.copy(), self._points_w.copy()

    def pose_from_error(self, e_p: Any) -> tuple[np.ndarray, np.ndarray]:
        """(R_wc, p_wc [m]) of the camera whose pose error relative to the goal is e_p.

        e_p = [x (m), u phi (rad)] as in ``visforce_control.servo`` (``reproduce.make_law``,
        ``camera_sim.run``): the current camera's pose in the goal frame is (R0 = exp([u
        phi]x), t0 = x), p_goal = R0 p_current + t0; so R_wc = R_wg R0, p_wc = p_wg + R_wg t0.
        """
        e = np.asarray(e_p, dtype=float)
        if e.shape != (6,) or not np.all(np.isfinite(e)):
            raise ValueError(f"e_p must be 6 finite numbers [x (m), u phi (rad)], got {e_p!r}")
        R0 = matrix_from_rotvec(e[3:])
        return self.R_wg @ R0, self.p_wg + self.R_wg @ e[:3]

    def ground_truth(self) -> EyeInHandGroundTruth:
        """The true state at ``time`` (see :class:`EyeInHandGroundTruth`)."""
        d = self.data
        q = d.qpos.copy()
        R_wc, p_wc = self.camera_pose()
        P_c = (self._points_w - p_wc) @ R_wc  # R_wc^T (P_w - p_wc), row-wise
        px, z, in_view = self.camera.project(P_c)
        at_lim = (q - self.q_min <= LIMIT_TOL) | (self.q_max - q <= LIMIT_TOL)
        return EyeInHandGroundTruth(
            time=self.time,
            k=self.k,
            q=q,
            q_dot=d.qvel.copy(),
            q_ref=self._q_ref.copy(),
            qd_ref=self._v_ref.copy(),
            at_joint_limit=at_lim,
            camera_in_goal=(self.R_wg.T @ R_wc, self.R_wg.T @ (p_wc - self.p_wg)),
            d_star=self._d_star,
            feature_ids=self.layout.ids.copy(),
            pixels=px,
            depths=z,
            in_view=in_view,
        )

    # ------------------------------------------------------------------ kinematics
    def _kin(self, q: Any) -> mujoco.MjData:
        s = self._scratch
        s.qpos[:] = self._vec6("q", q)
        mujoco.mj_kinematics(self.model, s)
        return s

    def pinocchio(self):
        """(pinocchio.Model, pinocchio.Data) of this station's MJCF (built on first use)."""
        if self._pin is None:
            pm = build_tx90_pinocchio_model(self.model_file)
            self._pin = (pm, pm.createData(), pm.getFrameId(CAMERA_SITE))
        return self._pin[0], self._pin[1]

    def ik(
        self,
        R_wc: Any,
        p_wc: Any,
        q_seed: Any = None,
        tol: float = 1e-9,
        max_iter: int = 200,
    ) -> np.ndarray:
        """Joint positions [rad] (6,) that put the camera's optical frame at (R_wc, p_wc [m]).

        Damped least squares (Levenberg-Marquardt) on the SE(3) log error with the Pinocchio
        model, each iterate clipped to the joint ranges. From ``q_seed`` (default: the goal
        configuration, then cfg.initial_q and q = 0), so the solution is the one the seed's
        branch reaches.

        Raises:
            IKError: no seed converges to within ``tol`` m and ``tol`` rad inside the ranges.
        """
        import pinocchio as pin

        R = np.asarray(R_wc, dtype=float).reshape(3, 3)
        p = np.asarray(p_wc, dtype=float).reshape(3)
        if not (np.all(np.isfinite(R)) and np.all(np.isfinite(p))):
            raise ValueError("ik: R_wc and p_wc must be finite")
        if np.abs(R.T @ R - np.eye(3)).max() > 1e-9 or np.linalg.det(R) < 0:
            raise ValueError("ik: R_wc must be a rotation matrix")
        pm, pd = self.pinocchio()
        fid = self._pin[2]
        target = pin.SE3(R, p)
        if q_seed is not None:
            seeds = [self._vec6("q_seed", q_seed)]
        else:
            seeds = [np.array(self.cfg.initial_q, dtype=float), np.zeros(6)]
            if self._goal_q is not None:
                seeds.insert(0, self._goal_q)
        best = math.inf
        for q0 in seeds:
            q = np.minimum(np.maximum(q0, self.q_min), self.q_max)
            lam = 1e-4
            for _ in range(max_iter):
                pin.framesForwardKinematics(pm, pd, q)
                cMd = pd.oMf[fid].actInv(target)  # desired pose in the current camera frame
                err = pin.log6(cMd).vector
                e_pos = float(np.linalg.norm(pd.oMf[fid].translation - p))
                e_rot = float(np.linalg.norm(err[3:]))
                best = min(best, max(e_pos, e_rot))
                if e_pos <= tol and e_rot <= tol:
                    return q
                J = pin.computeFrameJacobian(pm, pd, q, fid, pin.ReferenceFrame.LOCAL)
                Je = pin.Jlog6(cMd.inverse()) @ J  # d(err)/dq = -Je
                dq = Je.T @ np.linalg.solve(Je @ Je.T + lam * np.eye(6), err)
                q_new = np.minimum(np.maximum(q + dq, self.q_min), self.q_max)
                pin.framesForwardKinematics(pm, pd, q_new)
                new = float(np.linalg.norm(pin.log6(pd.oMf[fid].actInv(target)).vector))
                if new < float(np.linalg.norm(err)):
                    q, lam = q_new, max(lam * 0.1, 1e-12)
                else:
                    lam *= 10.0
                    if lam > 1e6:
                        break
        raise IKError(
            f"ik: no configuration inside the joint ranges reaches the camera pose "
            f"(best error {best:.3g}, tolerance {tol:g} m / rad)"
        )

    def goal_configuration(self) -> np.ndarray:
        """[rad] (6,) joint positions of the goal camera pose: ik from GOAL_Q (the default
        goal's comfortable configuration), else from cfg.initial_q."""
        if self._goal_q is None:
            R, p = self.goal_pose()
            try:
                self._goal_q = self.ik(R, p, q_seed=GOAL_Q)
            except IKError:
                self._goal_q = self.ik(R, p, q_seed=self.cfg.initial_q)
        return self._goal_q.copy()

    def ik_from_error(self, e_p: Any, q_seed: Any = None) -> np.ndarray:
        """[rad] (6,) joint positions of the camera with pose error e_p (see
        :meth:`pose_from_error`), from ``q_seed`` (default: the goal configuration)."""
        R, p = self.pose_from_error(e_p)
        return self.ik(R, p, q_seed=self.goal_configuration() if q_seed is None else q_seed)

    # ------------------------------------------------------------------ rendering
    def render(self, qpos: Any = None) -> np.ndarray:
        """RGB uint8 (H, W, 3) frame of the wrist camera at qpos (default: now), rendered in
        this process (a lazily created :class:`~visforce_sim.camera.CameraRenderer`; a node
        renders in a :class:`~visforce_sim.render_process.ProcessRenderer` instead).

        Raises:
            RuntimeError: cfg.render is False.
        """
        if not self.cfg.render:
            raise RuntimeError("render: this station was configured with render = false")
        if self._renderer is None:
            from .camera import CameraRenderer

            self._renderer = CameraRenderer(self, camera=CAMERA_NAME)
        return self._renderer.render(self.render_qpos() if qpos is None else qpos)

    def close(self) -> None:
        """Release the in-process renderer's GL context, if any (safe to call twice)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
