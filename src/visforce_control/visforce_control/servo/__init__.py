"""Visual-servo library (no ROS): IBVS, PBVS, 2.5D VS and SIPVS (Gans et al., 2011).

Modules:
    geometry     skew, rotation vector with the eq. (11) convention, L_omega, SE(3) exp
    interaction  eq. (16) (normalised and pixel), eq. (18) L_hat_i, eq. (21) L_iM, e_iM
    pose         e_p (eq. 11) and L_p (eq. 13)
    homography   OpenCV homography + decomposition, eqs. (8)-(10), with degeneracy errors
    laws         the four laws, one interface, second order by eq. (28)
"""

from .geometry import integrate_body_twist, l_omega, matrix_from_rotvec, rotvec_from_matrix, skew
from .homography import HomographyError, HomographyEstimate, estimate_homography
from .interaction import (
    depth_regressor,
    error_matrix,
    estimated_interaction_matrix,
    pixel_interaction_matrix,
    point_interaction_matrix,
)
from .laws import IBVS, PBVS, SIPVS, VS25D, Gains, ServoLaw, Signals, check_gain_condition
from .pose import pose_error, pose_interaction_matrix, scaled_pose_error

__all__ = [
    "IBVS",
    "PBVS",
    "SIPVS",
    "VS25D",
    "Gains",
    "HomographyError",
    "HomographyEstimate",
    "ServoLaw",
    "Signals",
    "check_gain_condition",
    "depth_regressor",
    "error_matrix",
    "estimate_homography",
    "estimated_interaction_matrix",
    "integrate_body_twist",
    "l_omega",
    "matrix_from_rotvec",
    "pixel_interaction_matrix",
    "point_interaction_matrix",
    "pose_error",
    "pose_interaction_matrix",
    "rotvec_from_matrix",
    "scaled_pose_error",
    "skew",
]
