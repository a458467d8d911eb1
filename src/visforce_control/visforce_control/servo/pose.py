"""The pose error e_p = [x; u phi] of eq. (11), its scaled form e_pd = [x/d*; u phi] and the
pose interaction matrix L_p of eq. (13).

e_p is the pose of the current camera frame in the goal frame: x = t (the current camera
origin in F_c*, the paper's "measured in the goal camera frame") and u phi the rotation vector
of R (current-to-goal rotation), with the angle/axis convention of eq. (11). For a
camera-frame twist (v, omega), d/dt e_p = L_p (v, omega) with

    L_p = [[R, 0], [0, L_omega]],                                             eq. (13)

which is eq. (13) with R_vc replaced by R in the translational block. (The paper's block
R_vc = I would hold for the translation expressed in the current camera frame, but that
vector also picks up omega x x; with x measured in F_c* the block is exactly R and there is
no coupling term.) L_p L_p^T keeps the identity translational block the proof of eq. (36)
relies on.
"""

from __future__ import annotations

import numpy as np

from .geometry import l_omega, rotvec_from_matrix

__all__ = ["pose_error", "pose_interaction_matrix", "scaled_pose_error"]


def pose_error(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """e_p = [x; u phi], eq. (11), from the current-in-goal pose (R, t)."""
    out = np.empty(6)
    out[:3] = t
    out[3:] = rotvec_from_matrix(R)
    return out


def scaled_pose_error(R: np.ndarray, x_d: np.ndarray) -> np.ndarray:
    """e_pd = [x/d*; u phi] (section 3.1) from R and the scaled translation x_d = x/d*."""
    return pose_error(R, x_d)


def pose_interaction_matrix(
    R: np.ndarray, r: np.ndarray | None = None, out: np.ndarray | None = None
) -> np.ndarray:
    """L_p of eq. (13) for a camera-frame twist: diag(R, L_omega(u phi)).

    Args:
        R: rotation of the current camera frame in the goal frame.
        r: its rotation vector u phi, if already computed (saves a log map).
        out: optional preallocated 6x6 array filled in place.
    """
    if r is None:
        r = rotvec_from_matrix(R)
    if out is None:
        out = np.zeros((6, 6))
    out[:3, :3] = R
    out[3:, 3:] = l_omega(r)
    return out
