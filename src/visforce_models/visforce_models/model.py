"""Where the station's MJCF lives, and the Pinocchio model built from that same file.

The simulator (MuJoCo) and the controller (Pinocchio) read ONE file,
``share/visforce_models/models/constrained_arm.xml``, so the plant and the controller's nominal
model can only differ by the deliberate parameter errors a test injects.

Frames. MuJoCo's world has z up. The robot base frame (the paper's x_b frame) is the body
``base``, rotated 180 degrees about world x: base x = world x, base y = -world y, base z = -world
z (down), and both joints turn about base z. :func:`build_pinocchio_model` returns a model whose
universe IS the base frame, with gravity expressed in it (+9.81 m/s^2 along base z), so
Pinocchio's frame positions are directly x_b, and the gravity torque is zero (the arm is
horizontal). Pinocchio 3's MJCF parser drops the placement of a root body without joints; we do
not rely on that: the placement it reports for the ``base`` frame, whatever it is, is factored
out explicitly.

Nothing here imports rclpy.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from visforce_models.planar import L1, L2  # [m] the MJCF's link lengths (Table I)

PACKAGE = "visforce_models"
MODEL_FILE = "constrained_arm.xml"
BASE_BODY = "base"
TIP_SITE = "tip"
MARKER_SITE = "marker"
JR3_SITE = "jr3"
JOINT_NAMES: tuple[str, str] = ("joint1", "joint2")


def ik(x: float, y: float, elbow: float = 1.0) -> np.ndarray:
    """[rad] (2,) joint angles putting the tip centre at base-frame (x, y) [m]; ``elbow`` is
    the sign of q2 (+1: the paper's task). Out-of-reach points give the nearest stretch."""
    c2 = (x * x + y * y - L1 * L1 - L2 * L2) / (2 * L1 * L2)
    q2 = elbow * math.acos(max(-1.0, min(1.0, c2)))
    return np.array([math.atan2(y, x) - math.atan2(L2 * math.sin(q2), L1 + L2 * math.cos(q2)), q2])


def model_path(name: str = MODEL_FILE) -> Path:
    """Absolute path of a model file of this package.

    Looks in the installed share directory (``ament_index_python``) first, then in the source
    tree next to this module (``src/visforce_models/models``). ``VISFORCE_SIM_MODEL`` in the
    environment overrides both for the default model.

    Raises:
        FileNotFoundError: naming every place that was searched.
    """
    searched: list[str] = []
    env = os.environ.get("VISFORCE_SIM_MODEL")
    if env and name == MODEL_FILE:
        p = Path(env)
        if p.is_file():
            return p.resolve()
        searched.append(f"$VISFORCE_SIM_MODEL={env}")
    try:
        from ament_index_python.packages import (
            PackageNotFoundError,
            get_package_share_directory,
        )

        try:
            p = Path(get_package_share_directory(PACKAGE)) / "models" / name
            if p.is_file():
                return p.resolve()
            searched.append(str(p))
        except (PackageNotFoundError, OSError, ValueError) as e:
            searched.append(f"ament index: {e}")
    except ImportError:
        searched.append("ament_index_python not importable")
    p = Path(__file__).resolve().parents[1] / "models" / name
    if p.is_file():
        return p
    searched.append(str(p))
    raise FileNotFoundError(f"model file {name!r} not found; searched: {'; '.join(searched)}")


def base_pose_in_world(path: str | os.PathLike | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(p_wb, R_wb): position (3,) and rotation (3, 3) of the base frame in the MuJoCo world."""
    import mujoco

    m = mujoco.MjModel.from_xml_path(str(path or model_path()))
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    b = m.body(BASE_BODY).id
    return d.xpos[b].copy(), d.xmat[b].reshape(3, 3).copy()


def build_pinocchio_model(path: str | os.PathLike | None = None):
    """Pinocchio model of the arm from the station MJCF, expressed in the robot base frame.

    The universe frame of the returned model is the base frame (x_b, z down); gravity is the
    MJCF's ``<option gravity>`` rotated into it (Pinocchio's MJCF parser ignores that option).
    Frames ``tip``, ``marker`` and ``jr3`` (sites) are available via ``model.getFrameId``.
    Armature is zero in the MJCF, so ``pinocchio.crba`` equals MuJoCo's ``mj_fullM``.

    Args:
        path: MJCF file; default :func:`model_path`.

    Returns:
        pinocchio.Model
    """
    import mujoco
    import pinocchio as pin

    path = str(path or model_path())
    model = pin.buildModelFromMJCF(path)
    # Re-express everything attached to the universe in the base frame: b_M_x = (o_M_b)^-1 o_M_x.
    fid = model.getFrameId(BASE_BODY, pin.FrameType.BODY)
    if fid >= len(model.frames):
        raise ValueError(f"{path}: Pinocchio model has no body frame {BASE_BODY!r}")
    o_M_b = model.frames[fid].placement
    if model.frames[fid].parentJoint != 0:
        raise ValueError(f"{path}: body {BASE_BODY!r} must be fixed to the world")
    b_M_o = o_M_b.inverse()
    for j in range(1, model.njoints):
        if model.parents[j] == 0:
            model.jointPlacements[j] = b_M_o * model.jointPlacements[j]
    for f in model.frames:
        if f.parentJoint == 0:
            f.placement = b_M_o * f.placement
    # Gravity: MuJoCo world gravity, rotated into the base frame.
    m = mujoco.MjModel.from_xml_path(path)
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    R_wb = d.xmat[m.body(BASE_BODY).id].reshape(3, 3)
    model.gravity = pin.Motion(R_wb.T @ np.asarray(m.opt.gravity, dtype=float), np.zeros(3))
    return model
