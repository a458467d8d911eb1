"""Adaptive image-based position/force control of a constrained robot: the ROS-free core.

Dean-Leon, García-Valdovinos, Parra-Vega, Espinosa-Romero, "Visual servoing for constrained
robots: a new complete theoretical framework and its experimental validation", sections VI-IX,
as written, with these ingredients:

* the visual orthogonalization principle (eqs. 11-18): the nominal joint reference is the sum
  of a visual part projected on the surface tangent, Q J_Rinv_hat x_dot_r, and a force part
  along the surface normal, beta J_phi^T q_dot_rf;
* the continuous/discontinuous split (eqs. 19-25): tanh(v S) replaces sign(S) in the
  references' derivatives, so the regressor Y stays continuous;
* Theorem 1, eqs. (27)-(28): tau = -K_d S_q_hat + Y theta_hat + J_phi+^T(-lambda_d + eta dF)
  + beta J_phi^T [tanh(v_f S_Fdelta) + eta int sgn(S_Fdelta)], theta_hat_dot = -Gamma Y^T S_q_hat;
* Theorem 2, eqs. (29)-(33): the same law with Y extended by the viscous joint-friction columns
  (sigma_12 q_dot_r) and the LuGre compensator regressor Y_f (|q_dot| tanh(xi_f S_q),
  tanh(xi_f S_q)).

Conventions (documented deviations from the paper's notation):

* The constraint is the known wall n . x_b = x_w (n: unit normal into free space, base frame);
  phi(q) = n . f_hat(q) - x_w is a signed distance [m], with the *estimated* kinematics, so
  J_phi = n^T J_hat(q) (1x2, units m/rad). Q = I - J_phi^T (J_phi J_phi^T)^-1 J_phi is the
  orthogonal projector on the tangent space, which the paper writes I - J_phi^T J_phi for a
  normalised J_phi. The beta terms use the normalised row J_phi_n = J_phi / |J_phi| (so beta is a
  gain in rad/s per N s); the force terms J_phi+^T lambda map a normal force in newtons to joint
  torques, J_phi^T lambda (the physical map for a signed-distance constraint), so lambda_d is
  the desired normal force in N.
* lambda is the measured normal contact force, from the JR3: the wall's force on the tip is minus
  the sensor's reading (force of link 2 on the probe), rotated from the sensor frame (link 2,
  angle q1 + q2 about base z, known from the encoders) into the base frame, bias removed.
* The regressor is eq. (25)'s y_r(q, q_dot, q_dot_r, q_ddot_r): H q_ddot_r + C(q, q_dot) q_dot_r
  with C from the Christoffel symbols, reduced to base parameters (Pinocchio, see
  :mod:`visforce_control.regressor`), plus the three columns of J_hat^T B_t J_hat q_dot for a
  symmetric unknown B_t while in contact (eq. 1). Gamma is diagonal, Gamma_i = ``Gamma`` times
  ``Gamma_scale`` of the column's group (inertial, B_t, sigma_12, Y_f): one gain per group in
  the regressor's units.
* Camera and encoders are fused for x_s between frames (30 Hz camera, 1 kHz loop): the
  estimated model predicts x_s_hat(q) = alpha_h_hat R(theta_hat) f_hat(q) + beta_s_hat from the
  encoders; every frame, captured at t_c, updates the offset r = x_s_cam(t_c) - x_s_hat(q(t_c))
  with the encoder reading *at the capture time* (a 1 s history), so camera latency does not
  delay the estimate; between frames x_s = x_s_hat(q) + r and x_s_dot = alpha_h_hat R J_hat
  q_dot. The offset absorbs the model's bias; what remains between frames is the change of
  that bias over one frame (about 10 % of the motion in 33 ms).
* Joint velocity: Euler difference of the encoder positions through a 2nd-order Butterworth
  low-pass (section X-A: 20 Hz; ``velocity_cutoff_hz``).
* Contact is detected from the JR3 with hysteresis (``contact_on_N`` for ``contact_on_samples``
  steps, off below ``contact_off_N`` for ``contact_off_samples``); the force terms act only
  once it is: in free space the JR3 reads only the probe's inertia, which a force loop must
  not feed back (section X-B: "once the tool-tip is in contact ... the control force term is
  switched on").

Additions to the paper's scheme, each one parameter with an off value (``make compare`` runs
each at its off value; the README's table gives the figures):

* Seek (``seek_speed_px_s`` > 0; 0 = off): a constrained phase that finds the tip short of the
  wall (no contact detected) moves the desired position's depth along the image direction
  into the wall at this speed from the designer's, until contact (at most ``SEEK_DEPTH_PX``
  beyond): without it a tip that stopped a fraction of a pixel short would never engage the
  force law. The touchdown force grows with the speed at impact, about 4 N per mm/s on the
  simulated steel wall.
* Force law from the approach phase (``force_from_approach``; false = off): contact detected in
  an APPROACH phase switches the force terms on there too, tracking the contact floor below,
  instead of leaving the free law to hold the tip against the wall until the constrained phase
  (its image integrators then press or pull, and the tip leaves the wall).
* Contact floor (``min_contact_force_N`` + ``contact_force_per_px_s`` |x_sd_dot|; 0 = off): a
  force-controlled phase tracks max(lambda_d, floor): at lambda_d = 0, where the paper's force
  ramps start, a stiff wall gives force control nothing to hold on to and the probe floats off.
  Metrics still score against the designer's lambda_d.
* Bumpless engagement (``engage_tau_s`` > 0; 0 = off): when the force terms come on (t0), the
  tracked force starts at the measured lambda(t0) and blends into the one above,
  w lambda(t0) + (1 - w) lambda_d with w = exp(-(t - t0) / engage_tau_s).
* Camera-corrected image velocity (``offset_rate_tau_s`` > 0; 0 = off): x_s_dot from the
  estimated model is off by the camera/arm estimate error (10-30 % of the motion), which the
  per-frame position correction leaves as a tracking lag. The offset's drift rate between
  frames, low-passed with time constant ``offset_rate_tau_s``, is added to x_s_dot, capped at
  ``RATE_FRACTION`` (50 %) of the model velocity so that a stale rate cannot act when the
  motion stops (touchdown).

Safety, not tuning: |det J_hat| is floored at ``DET_MIN`` (the law stays finite at the elbow
singularity, where the torque limits then act) and theta_hat is kept within +-``THETA_MAX``.

Phases: INIT (zero the JR3 bias under a high-gain joint PD, theta_hat = 0), FREE (Q = I,
J_phi = 0), CONTACT (contact detected in a phase without force terms; the free law still
acts), CONSTRAINED (force terms on: a constrained phase of the designer, or an approach phase
with ``force_from_approach``, *and* contact detected), HOLD (vision stale or lost: the
reference freezes and x_s comes from the encoders), STOP (normal force above the limit:
latched damping stop). Nothing here imports rclpy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from visforce_control.regressor import BaseRegressor
from visforce_control.trajectory import PHASE_APPROACH as TRAJECTORY_APPROACH
from visforce_control.trajectory import PHASE_CONSTRAINED as TRAJECTORY_CONSTRAINED
from visforce_models.filters import Butterworth2
from visforce_models.planar import ArmCameraModel
from visforce_runtime.spec import P, SpecError, specified

PHASE_INIT, PHASE_FREE, PHASE_CONTACT, PHASE_CONSTRAINED, PHASE_HOLD, PHASE_STOP = range(6)
PHASE_NAMES = ("INIT", "FREE", "CONTACT", "CONSTRAINED", "HOLD", "STOP")
HISTORY = 1024  # encoder history [steps] for latency-compensated vision fusion
RATE_FRACTION = 0.5  # the camera's velocity correction is at most this fraction of the model's
SEEK_DEPTH_PX = 3.0  # [px] a seek stops this far beyond the designer's position
DET_MIN = 1e-4  # [m^2] |det J_hat| floor (|sin q2| ~ 1e-3): the law stays finite at the elbow
THETA_MAX = 1e4  # |theta_hat| bound: a finiteness guard far outside any plausible estimate


#: One row per field of :class:`ControllerConfig`, defaults from Table I of Dean-Leon et al.
#: (the gains) and the experimental setup of their section X; the controller node declares
#: exactly these as its parameters (``ControllerConfig.params()``).
# fmt: off
CONTROLLER_SPEC = (
    P("theorem", 2, "control law: 1 = Theorem 1, eqs. (27)-(28); 2 = Theorem 2, the same law "
      "with the LuGre friction compensator, eqs. (32)-(33)", 1, 2),
    P("K_d", (20.0, 1.65), "feedback gain diag(K_d) on the joint error surface S_q, eq. (27)",
      0.0, 500.0, length=2, unit="N m s/rad"),
    P("alpha", 5.0, "position gain of the visual manifold S_s = delta_x_s_dot + alpha "
      "delta_x_s, eq. (13)", 0.0, 100.0, unit="1/s"),
    P("beta", 0.1, "gain of the force reference beta J_phi^T q_dot_rf in the nominal joint "
      "reference and of the force feedback's beta J_phi^T terms, eqs. (12), (27)",
      0.0, 10.0, unit="rad/s per N s"),
    P("eta", 0.3, "weight of the force integral Delta F and of int sgn(S_Fdelta) in the force "
      "feedback, eq. (27)", 0.0, 10.0, unit="1/s"),
    P("gamma_s1", 0.1, "integral gain of S_sdelta in the visual reference x_r_dot, eq. (13)",
      0.0, 100.0, unit="1/s"),
    P("gamma_s2", 0.1, "gain of int sgn(S_sdelta) (the sliding-mode term) in the visual "
      "reference x_r_dot, eq. (13)", 0.0, 100.0, unit="px/s^2"),
    P("gamma_F1", 0.01, "integral gain of S_Fdelta in the force reference q_dot_rf, eq. (14)",
      0.0, 100.0, unit="1/s"),
    P("gamma_F2", 0.01, "gain of int sgn(S_Fdelta) (the sliding-mode term) in the force "
      "reference q_dot_rf, eq. (14)", 0.0, 100.0, unit="N"),
    P("Gamma", 0.01, "adaptation gain of theta_hat_dot = -Gamma Y^T S_q, eq. (28) (Theorem 2: "
      "eq. (33)); Gamma = diag(Gamma x Gamma_scale of each regressor column's group)",
      0.0, 1000.0),
    P("Gamma_scale", (1.0, 1.0, 1.0, 1.0), "factor of Gamma per regressor group: inertial "
      "base parameters, contact viscous B_t, joint viscous sigma_12, LuGre Y_f (the last two "
      "Theorem 2 only), eqs. (28), (33)", 0.0, 1e6, length=4),
    P("kappa_s", 20.0, "decay rate of S_sd = S_s(t0) exp(-kappa_s (t - t0)), eq. (13)",
      0.0, 1000.0, unit="1/s"),
    P("kappa_F", 20.0, "decay rate of S_Fd = S_F(t0) exp(-kappa_F (t - t0)), eq. (14)",
      0.0, 1000.0, unit="1/s"),
    P("v_s", 50.0, "slope of tanh(v_s S_sdelta), the continuous stand-in for sgn in the "
      "visual reference's derivative, eqs. (21), (23)", 1e-3, 1e4, unit="s/px"),
    P("v_f", 50.0, "slope of tanh(v_f S_Fdelta) in the force reference's derivative, "
      "eqs. (21), (24), and in the force feedback (mu of eq. (32))", 1e-3, 1e4,
      unit="1/(N s)"),
    P("xi_f", 50.0, "slope of tanh(xi_f S_q) in the LuGre compensator's regressor Y_f, "
      "eq. (31)", 1e-3, 1e4, unit="s/rad"),
    P("tau_limit", (7.16, 3.82), "drive peak torques: the command is clipped to "
      "+-tau_limit", 0.01, 100.0, length=2, unit="N m"),
    P("dt", 0.001, "control period", 1e-4, 0.01, unit="s"),
    P("velocity_cutoff_hz", 20.0, "cut-off of the 2nd-order Butterworth on the "
      "Euler-differenced encoder angles (section X-A: 20 Hz)", 1.0, 400.0, unit="Hz"),
    P("force_cutoff_hz", 0.0, "cut-off of a 2nd-order low-pass on the measured normal force "
      "lambda (0: off)", 0.0, 400.0, unit="Hz"),
    P("init_time_s", 0.3, "INIT: the JR3 bias is zeroed under the joint PD hold this long "
      "(theta_hat = 0)", 0.0, 10.0, unit="s"),
    P("hold_kp", (150.0, 15.0), "proportional gains of the high-gain joint PD hold of INIT",
      0.0, 5000.0, length=2, unit="N m/rad"),
    P("hold_kd", (8.0, 0.8), "damping gains of the joint PD hold of INIT", 0.0, 500.0,
      length=2, unit="N m s/rad"),
    P("contact_on_N", 1.0, "contact is detected when the normal force lambda stays above this "
      "for contact_on_samples steps", 0.0, 100.0, unit="N"),
    P("contact_on_samples", 5, "steps above contact_on_N that detect contact", 1, 10000,
      unit="steps"),
    P("contact_off_N", 0.2, "contact is lost when lambda stays below this (below contact_on_N: "
      "hysteresis) for contact_off_samples steps", 0.0, 100.0, unit="N"),
    P("contact_off_samples", 50, "steps below contact_off_N that lose contact", 1, 10000,
      unit="steps"),
    P("min_contact_force_N", 0.5, "contact floor: force-controlled phases track "
      "max(lambda_d, this + contact_force_per_px_s |x_sd_dot|) (0: off)", 0.0, 50.0,
      unit="N"),
    P("contact_force_per_px_s", 0.0, "growth of the contact floor with the desired image "
      "speed |x_sd_dot| (a sliding preload)", 0.0, 10.0, unit="N/(px/s)"),
    P("engage_tau_s", 0.0, "bumpless engagement: when the force terms come on, the tracked "
      "force blends from the measured lambda(t0) into lambda_d with this time constant "
      "(0: off)", 0.0, 10.0, unit="s"),
    P("seek_speed_px_s", 0.0, "seek: a constrained phase without contact moves the desired "
      "depth into the wall at this image speed, at most SEEK_DEPTH_PX (3 px) beyond the "
      "designer's (0: off)", 0.0, 100.0, unit="px/s"),
    P("force_from_approach", False, "contact in the designer's approach phases switches the "
      "force terms on there too, tracking the contact floor (false: constrained phases "
      "only)"),
    P("force_limit_N", 40.0, "latched STOP when lambda stays above this for "
      "force_limit_samples steps", 0.1, 200.0, unit="N"),
    P("force_limit_samples", 20, "steps beyond force_limit_N or -reverse_force_limit_N before "
      "the STOP (touchdown spikes are shorter)", 1, 10000, unit="steps"),
    P("reverse_force_limit_N", 5.0, "latched STOP when lambda stays below minus this (the wall "
      "pulls: the tip on its far side, or a sensor fault)", 0.1, 200.0, unit="N"),
    P("wrench_range_N", 200.0, "the JR3's rated range: a force component beyond it is a "
      "fault, refused", 1.0, 10000.0, unit="N"),
    P("image_size", (640.0, 480.0), "desired-trajectory envelope: image width and height, "
      "x_sd must lie in the image", 1.0, 100000.0, length=2, unit="px"),
    P("workspace_px", (0.0, 0.0, 639.0, 479.0), "desired-trajectory envelope: the box "
      "(u_min, v_min, u_max, v_max) x_sd must lie in (the reach cannot be checked through the "
      "uncertain camera model); default: the whole image", 0.0, 100000.0, length=4,
      unit="px"),
    P("desired_speed_max_px_s", 300.0, "desired-trajectory envelope: largest |x_sd_dot| (the "
      "paper task: < 100)", 1.0, 100000.0, unit="px/s"),
    P("desired_accel_max_px_s2", 5000.0, "desired-trajectory envelope: largest |x_sd_ddot| "
      "(the paper task: < 200)", 1.0, 1e7, unit="px/s^2"),
    P("desired_jump_px", 5.0, "desired-trajectory envelope: x_sd may move "
      "desired_speed_max_px_s dt + this between samples", 0.0, 10000.0, unit="px"),
    P("desired_force_rate_max_N_s", 200.0, "desired-trajectory envelope: largest "
      "|lambda_d_dot|", 0.0, 1e6, unit="N/s"),
    P("stop_damping", (4.0, 0.4), "joint damping of the STOP: tau = -stop_damping q_dot",
      0.0, 100.0, length=2, unit="N m s/rad"),
    P("vision_timeout_s", 0.15, "vision older than this: HOLD (the reference freezes, x_s "
      "from the encoders)", 0.001, 10.0, unit="s"),
    P("offset_rate_tau_s", 0.0, "camera-corrected image velocity: time constant of the "
      "low-pass on the camera offset's drift rate added to x_s_dot (0: off)", 0.0, 10.0,
      unit="s"),
    P("surface_normal", (1.0, 0.0), "unit normal n of the wall n . x_b = x_w in the base frame, "
      "into free space; phi(q) = n . f_hat(q) - x_w (section VI)", -1.0, 1.0, length=2),
    P("estimate_error", 0.1, "fraction by which the estimates of l1, l2, alpha_s, h, theta, "
      "beta_s are off (section X: 10 %)", 0.0, 0.5),
    P("estimate_signs", (1.0, -1.0, 1.0, 1.0, -1.0, 1.0), "sign of each estimate's error, in "
      "the order l1, l2, alpha_s, h, theta, beta_s (+1: over, -1: under)", -1.0, 1.0,
      length=6),
)
# fmt: on

#: The gains of Table I of Dean-Leon et al. (Theorem 2's, as printed). Their values are stated
#: once, as the defaults of :data:`CONTROLLER_SPEC`; the preset ``table_i`` names them.
TABLE_I_GAINS = (
    "K_d", "alpha", "beta", "eta", "gamma_s1", "gamma_s2", "gamma_F1", "gamma_F2", "Gamma",
    "kappa_s", "kappa_F",
)  # fmt: skip
PRESETS: dict[str, dict[str, object]] = {
    "table_i": {p.name: p.default for p in CONTROLLER_SPEC if p.name in TABLE_I_GAINS},
}
"""Named gain sets, overrides of :class:`ControllerConfig` fields (``ControllerConfig.preset``);
``table_i``: the gains of Table I as printed (``test_param_spec`` pins them to the paper)."""


@specified(CONTROLLER_SPEC)
class ControllerConfig:
    """Gains (Table I defaults) and limits, one field per row of :data:`CONTROLLER_SPEC`.
    Units: image px, N, rad, s."""

    def validate(self) -> None:
        """Raise ValueError (:class:`~visforce_runtime.spec.SpecError`) naming the first field
        outside its range, then the cross-field checks."""
        self.check_ranges()
        if self.contact_off_N >= self.contact_on_N:
            raise SpecError("contact_off_N must be below contact_on_N (hysteresis)")
        if abs(math.hypot(*self.surface_normal) - 1.0) > 1e-6:
            raise SpecError(f"surface_normal: {self.surface_normal} must be a unit vector")

    @classmethod
    def preset(cls, name: str, base: ControllerConfig | None = None) -> ControllerConfig:
        """``base`` (default: the defaults) with the gains of preset ``name`` (:data:`PRESETS`),
        validated; an unknown name raises :class:`~visforce_runtime.spec.SpecError`."""
        if name not in PRESETS:
            raise SpecError(f"preset '{name}': not one of {', '.join(sorted(PRESETS))}")
        cfg = replace(cls() if base is None else base, **PRESETS[name])
        cfg.validate()
        return cfg


@dataclass
class Desired:
    """One sample of the designer's trajectory (visforce_msgs/VisualForceTrajectory)."""

    x_sd: np.ndarray
    x_sd_dot: np.ndarray
    x_sd_ddot: np.ndarray
    lambda_d: float = 0.0
    lambda_d_dot: float = 0.0
    constrained: bool = False
    active: bool = True  # False: no task (designer idle) -> hold where we are
    approach: bool = False  # the designer's APPROACH phase: free motion expected to end in contact
    invalid: str = ""  # the source found the sample malformed (why): the controller holds

    @classmethod
    def rejected(cls, reason: str) -> Desired:
        """A sample that did not pass its entry check (a malformed message): held over."""
        nan = np.full(2, math.nan)
        return cls(nan, nan, nan, math.nan, math.nan, invalid=reason)

    @classmethod
    def from_sample(cls, s: object) -> Desired:
        """From a :class:`visforce_control.trajectory.Sample` (or a VisualForceTrajectory
        message: the same fields and phase constants)."""
        return cls(
            np.array(s.x_sd, float),
            np.array(s.x_sd_dot, float),
            np.array(s.x_sd_ddot, float),
            float(s.lambda_d),
            float(s.lambda_d_dot),
            s.phase == TRAJECTORY_CONSTRAINED,
            approach=s.phase == TRAJECTORY_APPROACH,
        )


@dataclass
class Output:
    """Every internal signal of one step (visforce_msgs/VisualForceControllerState)."""

    tau: np.ndarray
    phase: int = PHASE_INIT
    saturated: np.ndarray = field(default_factory=lambda: np.zeros(2, bool))
    x_s: np.ndarray = field(default_factory=lambda: np.zeros(2))
    x_s_dot: np.ndarray = field(default_factory=lambda: np.zeros(2))
    delta_x_s: np.ndarray = field(default_factory=lambda: np.zeros(2))
    delta_x_s_dot: np.ndarray = field(default_factory=lambda: np.zeros(2))
    s_s_delta: np.ndarray = field(default_factory=lambda: np.zeros(2))
    s_vs: np.ndarray = field(default_factory=lambda: np.zeros(2))
    lambda_meas: float = 0.0
    delta_lambda: float = 0.0
    delta_f: float = 0.0
    s_f_delta: float = 0.0
    s_vf: float = 0.0
    s_q_hat: np.ndarray = field(default_factory=lambda: np.zeros(2))
    q_dot_r: np.ndarray = field(default_factory=lambda: np.zeros(2))
    # the structure of eqs. (12), (16), (22), (27), as plain tuples (cheaper than arrays on
    # the 1 kHz path): Q, the normalised J_phi (zero in free motion), the force part
    # beta J_phi^T q_dot_rf of q_dot_r, q_ddot_r_cont, and the force terms of tau
    Q: tuple[tuple[float, float], tuple[float, float]] = ((1.0, 0.0), (0.0, 1.0))
    j_phi: tuple[float, float] = (0.0, 0.0)
    q_dot_r_force: tuple[float, float] = (0.0, 0.0)
    q_ddot_r: tuple[float, float] = (0.0, 0.0)
    tau_force: tuple[float, float] = (0.0, 0.0)
    theta_hat: np.ndarray = field(default_factory=lambda: np.zeros(0))
    vision_age_s: float = math.inf
    in_contact: bool = False
    hold_reason: str = ""  # why the desired sample is not followed (or the STOP), else ""


def _sign(x: float) -> float:
    """np.sign for a float: -1, 0 or 1."""
    return (x > 0.0) - (x < 0.0)


def _inv2(M: np.ndarray, det_min: float = 0.0) -> np.ndarray:
    """M^-1 of a 2x2 matrix by its adjugate, |det M| floored at ``det_min`` (if > 0)."""
    a, b, c, d = M[0, 0], M[0, 1], M[1, 0], M[1, 1]
    det = a * d - b * c
    if det_min > 0.0:
        det = math.copysign(max(abs(det), det_min), det)
    return np.array([[d, -b], [-c, a]]) / det


@dataclass(slots=True)
class ControllerState:
    """Everything a run of :class:`VisualForceController` accumulates, and its ``reset()``
    starts afresh: the estimate theta_hat, filters, the encoder history, the camera offset,
    the manifolds' t0 and integrators, contact and supervision, the desired-sample envelope.
    The 2-vectors the 1 kHz law updates are Python lists and tuples (it works on scalars: see
    :meth:`VisualForceController._law_fast`)."""

    theta_hat: np.ndarray  # theta_hat(t0) = 0 (section X)
    vel: Butterworth2  # the velocity estimate's low-pass (section X-A)
    flt: Butterworth2 | None  # lambda's low-pass (None: off)
    # sensing
    lam_buf: np.ndarray = field(default_factory=lambda: np.zeros(1))
    f_last: np.ndarray = field(default_factory=lambda: np.zeros(3))  # last finite JR3 force
    qd: np.ndarray = field(default_factory=lambda: np.zeros(2))  # filtered joint velocity
    q_prev: np.ndarray | None = None
    k_prev: int = 0
    q_hist: np.ndarray = field(default_factory=lambda: np.zeros((HISTORY, 2)))
    k_hist: np.ndarray = field(default_factory=lambda: np.full(HISTORY, -1, np.int64))
    t_hist: np.ndarray = field(default_factory=lambda: np.zeros(HISTORY))
    offset: np.ndarray | None = None  # r = x_s_cam - x_s_hat(q) at the last frame
    offset_rate: np.ndarray = field(default_factory=lambda: np.zeros(2))  # low-passed dr/dt
    t_offset: float = -math.inf  # capture time of the last offset
    t_vision: float = -math.inf
    q_hold: np.ndarray | None = None  # the INIT hold's joint angles
    t_first: float = 0.0  # [s] time of the first step
    bias_sum: np.ndarray = field(default_factory=lambda: np.zeros(3))
    bias_n: int = 0
    bias: np.ndarray = field(default_factory=lambda: np.zeros(3))  # the JR3 bias
    # visual manifold, eq. (13)
    t_start: float | None = None  # first step after INIT (visual t0)
    S_s0: tuple[float, float] = (0.0, 0.0)  # S_s(t0)
    I_s: list[float] = field(default_factory=lambda: [0.0, 0.0])  # int S_s_delta
    I_sgn_s: list[float] = field(default_factory=lambda: [0.0, 0.0])  # int sign(S_s_delta)
    z_seek: float | None = None  # [px] seek: the desired depth along the image normal
    # force manifold, eq. (14)
    constrained: bool = False  # the force terms act (this step's phase)
    t0_F: float = 0.0  # t0 of the force manifold
    dF: float = 0.0  # Delta F = int Delta lambda
    S_F0: float = 0.0
    engage_lam: float = 0.0  # [N] measured lambda when the force law came on
    I_F: float = 0.0  # int S_F_delta
    I_sgn_F: float = 0.0  # int sign(S_F_delta)
    # contact detection and the force supervision
    contact: bool = False
    on_count: int = 0
    off_count: int = 0
    limit_count: int = 0
    stopped: bool = False
    stop_reason: str = ""
    # the desired-trajectory envelope, and HOLD
    admitted: Desired | None = None  # the last desired sample inside the envelope
    held: Desired | None = None  # that sample at rest, while samples are refused
    t_desired: float | None = None  # time of the previous desired sample
    desired_reason: str = ""  # why the current desired sample is refused ("" = followed)
    rejected_desired: int = 0  # desired samples refused since reset
    hold: Desired | None = None  # the reference frozen while vision is stale
    last_desired: Desired | None = None

    @classmethod
    def start(cls, cfg: ControllerConfig, n_params: int) -> ControllerState:
        """The state of a run before its first step."""
        dt = cfg.dt
        flt = Butterworth2(cfg.force_cutoff_hz, dt, 1) if cfg.force_cutoff_hz > 0 else None
        return cls(np.zeros(n_params), Butterworth2(cfg.velocity_cutoff_hz, dt, 2), flt)


class VisualForceController:
    """One instance per run. Call :meth:`vision` for each camera measurement and
    :meth:`step` once per control period; both are cheap (see ``controller_bench``).

    The law of eqs. (10)-(33) is written twice: :meth:`_law` in numpy matrices as the paper
    writes it (the reference), and :meth:`_law_fast`, the same arithmetic on scalars, which
    the step calls (a numpy call on a 2-vector costs more than the arithmetic it does). Both
    take the same inputs, make the same changes to the state and return the same :class:`Output`;
    ``test/visforce_control/test_controller_law_forms.py`` holds them to 1e-12 in every phase.
    The run's state is one :class:`ControllerState`, ``self._s``; the constants the law reads
    from the configuration and the model are cached on the controller (:meth:`_cache_model`).
    """

    def __init__(
        self, config: ControllerConfig | None = None, regressor: BaseRegressor | None = None
    ):
        self.cfg = config or ControllerConfig()
        self.cfg.validate()
        self.model = ArmCameraModel.perturbed(self.cfg.estimate_error, self.cfg.estimate_signs)
        self.Y_dyn = regressor or BaseRegressor()
        self.reset()

    # ---- configuration ---------------------------------------------------------------------
    @property
    def n_params(self) -> int:
        extra = 3 + (6 if self.cfg.theorem == 2 else 0)  # B_t columns; sigma_12 and Y_f
        return self.Y_dyn.p + extra

    def set_gains(self, **changes: object) -> None:
        """Change gains live (validated; the old ones stay on error). Structural settings
        (theorem, estimate_*) need a reset, which keeps theta_hat only if its size holds."""
        from dataclasses import replace

        new = replace(self.cfg, **changes)
        new.validate()
        self.cfg = new
        if {"estimate_error", "estimate_signs"} & changes.keys():
            self.model = ArmCameraModel.perturbed(new.estimate_error, new.estimate_signs)
        if "theorem" in changes and len(self.theta_hat) != self.n_params:
            self._s.theta_hat = np.zeros(self.n_params)
        self._cache_model()

    def _cache_model(self) -> None:
        """Constants of the law from the configuration and the model: n, K_d, the torque
        limits, A = alpha_h R(theta) and its inverse, Gamma, the Y buffer of the 1 kHz law."""
        c, p = self.cfg, self.Y_dyn.p
        self._n = np.asarray(c.surface_normal, float)
        self._Kd = np.asarray(c.K_d, float)
        self._lim = np.asarray(c.tau_limit, float)
        A = self.model.A
        self._A = tuple(float(x) for x in A.ravel())
        self._A_inv = tuple(float(x) for x in _inv2(A).ravel())
        self._Y = np.zeros((2, self.n_params))
        sizes = (p, 3, 2, 4) if c.theorem == 2 else (p, 3)
        scale = np.repeat(np.asarray(c.Gamma_scale[: len(sizes)]), sizes)
        self._Gamma = np.diag(c.Gamma * scale)  # Gamma of eqs. (28), (33)
        self._Gamma_dt = c.Gamma * c.dt * scale  # its diagonal times dt, for the 1 kHz law

    def reset(self) -> None:
        """A new run: the state as before the first step (theta_hat = 0)."""
        self._cache_model()
        self._s = ControllerState.start(self.cfg, self.n_params)

    # the state the node and the reports read
    @property
    def theta_hat(self) -> np.ndarray:
        return self._s.theta_hat

    @property
    def stop_reason(self) -> str:
        return self._s.stop_reason

    @property
    def desired_reason(self) -> str:
        return self._s.desired_reason

    @property
    def rejected_desired(self) -> int:
        return self._s.rejected_desired

    # ---- sensors ---------------------------------------------------------------------------
    def vision(self, t_capture: float, x_s: np.ndarray) -> bool:
        """A camera measurement of the marker at capture time ``t_capture``. Returns False
        when no encoder reading within one period of that time is in the history (too old,
        or missed). On the wall clock stamps are not multiples of dt and a late controller
        may skip states: the nearest stored reading of the steps around t_capture is used."""
        if not np.all(np.isfinite(x_s)):
            return False
        s = self._s
        k = int(round(t_capture / self.cfg.dt))
        i, best = -1, self.cfg.dt * (1.0 + 1e-6)
        for kk in (k, k - 1, k + 1, k - 2, k + 2):  # on a tie the earlier candidate stays
            j = kk % HISTORY
            if kk >= 0 and s.k_hist[j] == kk and abs(s.t_hist[j] - t_capture) < best:
                i, best = j, abs(s.t_hist[j] - t_capture)
        if i < 0:
            return False
        offset = np.asarray(x_s, float) - self.model.image(s.q_hist[i])
        tau, gap = self.cfg.offset_rate_tau_s, t_capture - s.t_offset
        if tau > 0.0 and s.offset is not None and 0.0 < gap < 0.5:
            a = gap / (tau + gap)  # first-order low-pass of the offset drift rate
            s.offset_rate += a * ((offset - s.offset) / gap - s.offset_rate)
        s.offset, s.t_offset = offset, t_capture
        s.t_vision = max(s.t_vision, t_capture)
        return True

    def lose_vision(self) -> None:
        """The tracker reported LOST: treat vision as stale now."""
        self._s.t_vision = -math.inf
        self._s.offset_rate[:] = 0.0

    def _normal_force(self, q: np.ndarray, f_sensor: np.ndarray) -> float:
        """lambda: the wall's normal force on the tip [N] from the JR3 (bias removed)."""
        f = f_sensor - self._s.bias
        c, s = math.cos(q[0] + q[1]), math.sin(q[0] + q[1])  # sensor frame = link 2
        fx, fy = c * f[0] - s * f[1], s * f[0] + c * f[1]
        return -(self._n[0] * fx + self._n[1] * fy)

    # ---- the desired-trajectory envelope ----------------------------------------------------
    def check_desired(self, t: float, des: Desired, q: np.ndarray | None = None) -> str:
        """Why ``des`` is outside the envelope ("" if inside):

        * non-finite, or flagged invalid by its source;
        * x_sd outside the image, or outside the workspace box ``workspace_px`` in it;
        * |x_sd_dot|, |x_sd_ddot| or |lambda_d_dot| above their limits; lambda_d outside
          [0, force_limit_N];
        * x_sd too far from the last admitted sample for the time since the previous one
          (speed_max dt + desired_jump_px), unless it is within desired_jump_px of where the
          camera model puts the tip now (``q``): the first sample of a task (after none or an
          idle one) must start there.
        """
        c, s = self.cfg, self._s
        if des.invalid:
            return des.invalid
        x0, x1 = float(des.x_sd[0]), float(des.x_sd[1])
        v0, v1 = float(des.x_sd_dot[0]), float(des.x_sd_dot[1])
        a0, a1 = float(des.x_sd_ddot[0]), float(des.x_sd_ddot[1])
        lam, lam_dot = float(des.lambda_d), float(des.lambda_d_dot)
        if not all(map(math.isfinite, (x0, x1, v0, v1, a0, a1, lam, lam_dot))):
            return "desired: non-finite x_sd, x_sd_dot, x_sd_ddot, lambda_d or lambda_d_dot"
        w, h = c.image_size
        if not (0.0 <= x0 <= w - 1.0 and 0.0 <= x1 <= h - 1.0):
            return f"desired: x_sd ({x0:.1f}, {x1:.1f}) px is outside the {w:.0f}x{h:.0f} image"
        u0, v0_, u1, v1_ = c.workspace_px
        if not (u0 <= x0 <= u1 and v0_ <= x1 <= v1_):
            return (
                f"desired: x_sd ({x0:.1f}, {x1:.1f}) px is outside the workspace {c.workspace_px}"
            )
        if math.hypot(v0, v1) > c.desired_speed_max_px_s:
            return f"desired: |x_sd_dot| {math.hypot(v0, v1):.1f} px/s is above the limit"
        if math.hypot(a0, a1) > c.desired_accel_max_px_s2:
            return f"desired: |x_sd_ddot| {math.hypot(a0, a1):.1f} px/s^2 is above the limit"
        if not 0.0 <= lam <= c.force_limit_N:
            return f"desired: lambda_d {lam:.2f} N is outside [0, {c.force_limit_N}]"
        if abs(lam_dot) > c.desired_force_rate_max_N_s:
            return f"desired: |lambda_d_dot| {abs(lam_dot):.1f} N/s is above the limit"
        ref, jump, gap = s.admitted, math.inf, 0.0
        if ref is not None and s.t_desired is not None:
            gap = max(t - s.t_desired, 0.0)
            jump = math.hypot(x0 - float(ref.x_sd[0]), x1 - float(ref.x_sd[1]))
        if jump <= c.desired_speed_max_px_s * gap + c.desired_jump_px:
            return ""  # continues the admitted trajectory
        if q is None or s.offset is None:
            # no image of the tip yet: a task cannot be seen to start where the tip is (a
            # sample admitted now would be driven to once the camera comes in, from wherever
            # the arm is: a restarted controller or sim under a designer in mid-task)
            return (
                "desired: no image of the tip yet"
                if ref is None
                else f"desired: x_sd jumped {jump:.1f} px"
            )
        tip = self.model.image(q) + s.offset
        off = math.hypot(x0 - float(tip[0]), x1 - float(tip[1]))
        if off <= c.desired_jump_px:
            return ""  # starts where the tip is
        if ref is None:
            return f"desired: x_sd starts {off:.1f} px from the tip"
        return f"desired: x_sd jumped {jump:.1f} px in {1e3 * gap:.0f} ms"

    def _admit(self, t: float, q: np.ndarray, des: Desired | None) -> Desired | None:
        """The sample to follow: ``des`` inside the envelope, else the last admitted one at
        rest (None before any: the INIT hold)."""
        s = self._s
        if des is None or (not des.active and not des.invalid):
            # no task: the next one must start where the tip is
            s.admitted, s.held, s.desired_reason = None, None, ""
            return des
        reason = self.check_desired(t, des, q)
        s.t_desired = t
        if not reason:
            s.admitted, s.held, s.desired_reason = des, None, ""
            return des
        s.rejected_desired += 1
        s.desired_reason = reason
        base = s.admitted
        if base is None:
            return None
        if s.held is None:
            s.held = Desired(
                base.x_sd.copy(),
                np.zeros(2),
                np.zeros(2),
                base.lambda_d,
                0.0,
                base.constrained,
                approach=base.approach,
            )
        return s.held

    # ---- the control step ------------------------------------------------------------------
    def step(self, t: float, q: np.ndarray, f_sensor: np.ndarray, des: Desired | None) -> Output:
        """One control period at time ``t`` [s]: encoder angles ``q`` (finite, else
        ValueError: the caller answers nothing and the plant's watchdog acts), the JR3 force
        ``f_sensor`` (a non-finite one is replaced by the last finite one) and the desired
        sample ``des`` (held over when outside the envelope, :meth:`check_desired`)."""
        c, s = self.cfg, self._s
        q = np.asarray(q, float)
        if not (math.isfinite(t) and math.isfinite(q[0]) and math.isfinite(q[1])):
            raise ValueError(f"step: t and q must be finite, got t={t}, q={q}")
        k = int(round(t / c.dt))
        s.q_hist[k % HISTORY], s.k_hist[k % HISTORY] = q, k
        s.t_hist[k % HISTORY] = t
        if s.q_prev is None:
            qd_raw = np.zeros(2)
        else:  # Euler over the steps since the last state (more than one if states were missed)
            qd_raw = (q - s.q_prev) / (max(1, k - s.k_prev) * c.dt)
        s.q_prev, s.k_prev = q, k
        qd = s.vel(qd_raw, s.qd)  # Euler + 2nd-order Butterworth (section X-A)

        if s.q_hold is None:
            s.q_hold, s.t_first = q.copy(), t
        # INIT lasts init_time_s from the first step, on whatever clock t runs (sim time from
        # 0 in lockstep, wall time since 1970 in realtime)
        initialising = t - s.t_first < c.init_time_s
        f_sensor = np.asarray(f_sensor, float)
        lim = c.wrench_range_N  # NaN fails it too
        if not (abs(f_sensor[0]) <= lim and abs(f_sensor[1]) <= lim):
            # non-finite or beyond the sensor's range (a fault): never into the bias, the
            # filter or the integrators (one 1e308 N sample made theta_hat NaN for good)
            f_sensor = s.f_last
        s.f_last = f_sensor
        lam = self._normal_force(q, f_sensor)
        if s.flt is not None and not initialising:
            lam = float(s.flt(np.array([lam]), s.lam_buf)[0])
        vision_age = t - s.t_vision
        des = self._admit(t, q, des)

        # INIT: zero the JR3 under a high-gain PD hold (theta_hat = 0, section X)
        if initialising or s.offset is None or des is None or not des.active:
            if initialising:
                s.bias_sum += f_sensor
                s.bias_n += 1
                s.bias = s.bias_sum / s.bias_n
            tau = np.asarray(c.hold_kp) * (s.q_hold - q) - np.asarray(c.hold_kd) * qd
            return self._finish(
                Output(tau=tau, phase=PHASE_INIT, lambda_meas=lam, vision_age_s=vision_age)
            )

        # force supervision: a latched safe stop on |lambda| above the limit, or on a wall
        # that pulls (lambda below -reverse_force_limit_N: the tip pressing on the far side,
        # or a sensor fault), for force_limit_samples steps
        over = lam > c.force_limit_N or lam < -c.reverse_force_limit_N or not math.isfinite(lam)
        s.limit_count = s.limit_count + 1 if over else 0
        if s.limit_count >= c.force_limit_samples and not s.stopped:
            s.stopped = True
            s.stop_reason = (
                f"force: lambda = {lam:.1f} N for {c.force_limit_samples} steps, outside "
                f"[-{c.reverse_force_limit_N}, {c.force_limit_N}] N; STOP until reset"
            )
        if s.stopped:
            tau = -np.asarray(c.stop_damping) * qd
            return self._finish(
                Output(
                    tau=tau,
                    phase=PHASE_STOP,
                    lambda_meas=lam,
                    vision_age_s=vision_age,
                    hold_reason=s.stop_reason,
                )
            )

        # contact detection with hysteresis
        if s.contact:
            s.off_count = s.off_count + 1 if lam < c.contact_off_N else 0
            s.contact = s.off_count < c.contact_off_samples
        else:
            s.on_count = s.on_count + 1 if lam > c.contact_on_N else 0
            s.contact = s.on_count >= c.contact_on_samples
            if s.contact:
                s.off_count = 0

        # vision stale or lost: stop the trajectory, hold on the encoders
        holding = vision_age > c.vision_timeout_s
        if holding:
            if s.hold is None:
                base = s.last_desired or des
                s.hold = Desired(
                    base.x_sd.copy(),
                    np.zeros(2),
                    np.zeros(2),
                    base.lambda_d,
                    0.0,
                    base.constrained,
                    approach=base.approach,
                )
            des = s.hold
        else:
            s.hold = None
            s.last_desired = des

        out = self._law_fast(t, q, qd, lam, des)
        out.phase = (
            PHASE_HOLD
            if holding
            else (
                PHASE_CONSTRAINED if s.constrained else PHASE_CONTACT if s.contact else PHASE_FREE
            )
        )
        out.vision_age_s = vision_age
        return self._finish(out)

    def _finish(self, out: Output) -> Output:
        t0, t1 = float(out.tau[0]), float(out.tau[1])  # scalar: cheaper than np.clip here
        l0, l1 = float(self._lim[0]), float(self._lim[1])
        out.saturated = np.array([abs(t0) > l0, abs(t1) > l1])
        out.tau = np.array([min(max(t0, -l0), l0), min(max(t1, -l1), l1)])
        s = self._s
        out.in_contact = s.contact
        out.theta_hat = s.theta_hat
        if not out.hold_reason:
            out.hold_reason = s.desired_reason
        return out

    def _law(self, t: float, q: np.ndarray, qd: np.ndarray, lam: float, des: Desired) -> Output:
        """Eqs. (10)-(33) in matrices, as the paper writes them: the reference of
        :meth:`_law_fast`. Encoder angles ``q``, filtered velocity ``qd``, normal force ``lam``,
        the admitted desired sample ``des``; updates the manifolds' t0 and integrators and
        theta_hat in ``self._s``; returns the step's signals (phase, saturation and the torque
        limits are the step's)."""
        c, m, s = self.cfg, self.model, self._s
        dt, b, I2, norm = c.dt, c.beta, np.eye(2), np.linalg.norm
        n = self._n  # the wall's normal, base frame
        J = m.jacobian(q)  # J_hat (6)
        J_dot = m.jacobian_dot(q, qd)
        A = m.A  # alpha_h R(theta) (7)
        x_sd, x_sd_dot, x_sd_ddot = des.x_sd, des.x_sd_dot, des.x_sd_ddot
        x_s = m.image(q) + s.offset  # (7) with (5), plus the camera offset r
        # seek: a constrained phase short of the wall moves the desired depth along the image
        # direction i into the wall at seek_speed_px_s, at most SEEK_DEPTH_PX beyond
        if c.seek_speed_px_s > 0.0 and des.constrained and not s.contact:
            i = -A @ n / norm(A @ n)
            z_sd = i @ x_sd
            z_g = z_sd if s.z_seek is None else s.z_seek + c.seek_speed_px_s * dt
            if z_g > z_sd:
                v_z = c.seek_speed_px_s
                if z_g >= z_sd + SEEK_DEPTH_PX:
                    z_g, v_z = z_sd + SEEK_DEPTH_PX, 0.0
                x_sd = x_sd + (z_g - z_sd) * i
                x_sd_dot = x_sd_dot + (v_z - i @ x_sd_dot) * i
                x_sd_ddot = x_sd_ddot - (i @ x_sd_ddot) * i
            else:
                z_g = z_sd
            s.z_seek = float(z_g)
        else:
            s.z_seek = None
        x_s_dot = A @ J @ qd  # (9)
        if c.offset_rate_tau_s > 0.0:  # plus the camera's drift rate, capped
            rate, cap = s.offset_rate, RATE_FRACTION * norm(x_s_dot)
            x_s_dot = x_s_dot + (1.0 if norm(rate) <= cap else cap / norm(rate)) * rate

        # visual manifold and reference, eqs. (13), (15), (23)
        dx, dx_dot = x_s - x_sd, x_s_dot - x_sd_dot
        S_s = dx_dot + c.alpha * dx  # (13)
        if s.t_start is None:  # visual t0
            s.t_start, s.S_s0 = t, tuple(S_s.tolist())
        S_sd = np.array(s.S_s0) * math.exp(-c.kappa_s * (t - s.t_start))  # (13)
        S_sd_dot = -c.kappa_s * S_sd
        S_sdelta = S_s - S_sd  # (13)
        int_S = np.array(s.I_s) + S_sdelta * dt  # int S_sdelta
        int_sgn = np.array(s.I_sgn_s) + np.sign(S_sdelta) * dt  # int sgn(S_sdelta)
        s.I_s, s.I_sgn_s = int_S.tolist(), int_sgn.tolist()
        g1, g2 = c.gamma_s1, c.gamma_s2
        x_r_dot = x_sd_dot - c.alpha * dx + S_sd - g1 * int_S - g2 * int_sgn  # (13)
        S_vs = S_sdelta + g1 * int_S + g2 * int_sgn  # (15)
        tanh_s = np.tanh(c.v_s * S_sdelta)  # (21): the continuous stand-in for sgn(S_sdelta)
        x_r_ddot = x_sd_ddot - c.alpha * dx_dot + S_sd_dot - g1 * S_sdelta - g2 * tanh_s  # (23)

        # uncalibrated inverse Jacobian and its derivative, eq. (10)
        J_inv = _inv2(J, DET_MIN)  # |det J_hat| floored at DET_MIN (the elbow singularity)
        J_Rinv = J_inv @ _inv2(A)  # (10): J_hat^-1 R^-1 alpha_h^-1
        J_Rinv_dot = -J_inv @ J_dot @ J_Rinv

        # constraint (section VI): the force terms act once contact is detected
        constrained = s.contact and (des.constrained or (des.approach and c.force_from_approach))
        if constrained and not s.constrained:  # t0 of the force manifold
            s.t0_F, s.dF, s.I_F, s.I_sgn_F, s.S_F0 = t, 0.0, 0.0, 0.0, 0.0
            s.engage_lam = lam
        s.constrained = constrained
        if constrained:
            J_phi = n @ J  # n^T J_hat [m/rad]
            J_phi_dot = n @ J_dot
            J_phi_n = J_phi / norm(J_phi)  # normalised
            J_phi_n_dot = (J_phi_dot - (J_phi_n @ J_phi_dot) * J_phi_n) / norm(J_phi)
            Q = I2 - np.outer(J_phi_n, J_phi_n)  # Q J_phi^T = 0
            Q_dot = -np.outer(J_phi_n_dot, J_phi_n) - np.outer(J_phi_n, J_phi_n_dot)
            # force manifold and reference, eqs. (14), (15), (24); lambda_d floored
            lam_d = max(
                des.lambda_d,
                c.min_contact_force_N + c.contact_force_per_px_s * math.hypot(*x_sd_dot),
            )
            if c.engage_tau_s > 0.0:  # bumpless engagement from lambda(t0)
                w = math.exp(-(t - s.t0_F) / c.engage_tau_s)
                lam_d = w * s.engage_lam + (1.0 - w) * lam_d
            d_lam = lam - lam_d  # (14)
            s.dF += d_lam * dt  # (14): Delta F = int Delta lambda
            S_Fd = s.S_F0 * math.exp(-c.kappa_F * (t - s.t0_F))  # (14)
            S_Fd_dot = -c.kappa_F * S_Fd
            S_Fdelta = s.dF - S_Fd  # (14)
            s.I_F += S_Fdelta * dt  # int S_Fdelta
            s.I_sgn_F += float(np.sign(S_Fdelta)) * dt  # int sgn(S_Fdelta)
            q_rf_dot = S_Fdelta + c.gamma_F1 * s.I_F + c.gamma_F2 * s.I_sgn_F  # (14)
            S_vF = q_rf_dot  # (15)
            q_rf_ddot = (
                d_lam - S_Fd_dot + c.gamma_F1 * S_Fdelta + c.gamma_F2 * math.tanh(c.v_f * S_Fdelta)
            )  # (24), with (21)
        else:  # free motion: Q = I, J_phi = 0
            J_phi = J_phi_n = J_phi_n_dot = np.zeros(2)
            Q, Q_dot = I2, np.zeros((2, 2))
            lam_d = d_lam = S_Fdelta = q_rf_dot = S_vF = q_rf_ddot = 0.0

        # nominal reference, joint error surface and the continuous part of its derivative
        q_dot_r = Q @ J_Rinv @ x_r_dot + b * J_phi_n * q_rf_dot  # (16)
        S_q = qd - q_dot_r  # (17)
        q_ddot_r = (
            Q @ J_Rinv @ x_r_ddot
            + Q_dot @ J_Rinv @ x_r_dot
            + Q @ J_Rinv_dot @ x_r_dot
            + b * (J_phi_n * q_rf_ddot + J_phi_n_dot * q_rf_dot)
        )  # (22)

        # regressor at the nominal references: y_r (25) | J^T B_t J q_dot (1) | sigma_12 and
        # the LuGre Y_f (31), Theorem 2
        v = J @ qd
        Y_Bt = np.column_stack([J[0] * v[0], J[0] * v[1] + J[1] * v[0], J[1] * v[1]])
        Y = [self.Y_dyn.y_r_reference(q, qd, q_dot_r, q_ddot_r)]  # (25)
        Y += [Y_Bt if constrained else np.zeros((2, 3))]  # B_t: in contact only
        if c.theorem == 2:
            th = np.tanh(c.xi_f * S_q)
            Y += [np.diag(q_dot_r), np.diag(np.abs(qd) * th), np.diag(th)]  # (31)
        Y = np.hstack(Y)

        # control law, eq. (27) (Theorem 2: (32)), and adaptation, eq. (28) (Theorem 2: (33))
        tau_force = J_phi * (-lam_d + c.eta * s.dF) + b * J_phi_n * (
            math.tanh(c.v_f * S_Fdelta) + c.eta * s.I_sgn_F
        )  # J_phi+^T (-lambda_d + eta Delta F) + beta J_phi^T (tanh(v_f S_Fdelta) + eta int sgn)
        tau = -self._Kd * S_q + Y @ s.theta_hat + tau_force  # (27) / (32)
        theta_hat_dot = -self._Gamma @ Y.T @ S_q  # (28) / (33)
        s.theta_hat = np.clip(s.theta_hat + dt * theta_hat_dot, -THETA_MAX, THETA_MAX)

        return Output(
            tau=tau,
            x_s=x_s,
            x_s_dot=x_s_dot,
            delta_x_s=dx,
            delta_x_s_dot=dx_dot,
            s_s_delta=S_sdelta,
            s_vs=S_vs,
            lambda_meas=lam,
            delta_lambda=d_lam,
            delta_f=s.dF,
            s_f_delta=S_Fdelta,
            s_vf=S_vF,
            s_q_hat=S_q,
            q_dot_r=q_dot_r,
            Q=tuple(map(tuple, Q.tolist())),
            j_phi=tuple(J_phi_n.tolist()),
            q_dot_r_force=tuple((b * J_phi_n * q_rf_dot).tolist()),
            q_ddot_r=tuple(q_ddot_r.tolist()),
            tau_force=tuple(tau_force.tolist()),
        )

    def _law_fast(
        self, t: float, q: np.ndarray, qd: np.ndarray, lam: float, des: Desired
    ) -> Output:
        """:meth:`_law` on scalars: the one the 1 kHz step calls (same inputs, state changes
        and Output). The matrix form makes about a hundred numpy calls per step, which made
        the step several times slower (``controller_bench``; docs/PERFORMANCE.md)."""
        c, m, s = self.cfg, self.model, self._s
        dt = c.dt
        n0, n1 = float(self._n[0]), float(self._n[1])
        q0, q1 = float(q[0]), float(q[1])
        w0, w1 = float(qd[0]), float(qd[1])
        # estimated kinematics: f_hat (5), J_hat (6) and its derivative
        l1, l2 = float(m.l1), float(m.l2)
        s1, c1 = math.sin(q0), math.cos(q0)
        s12, c12 = math.sin(q0 + q1), math.cos(q0 + q1)
        j00, j01 = -l1 * s1 - l2 * s12, -l2 * s12
        j10, j11 = l1 * c1 + l2 * c12, l2 * c12
        w12 = w0 + w1
        jd00, jd01 = -l1 * c1 * w0 - l2 * c12 * w12, -l2 * c12 * w12
        jd10, jd11 = -l1 * s1 * w0 - l2 * s12 * w12, -l2 * s12 * w12
        a00, a01, a10, a11 = self._A  # alpha_h R(theta) of eq. (7)
        xsd0, xsd1 = float(des.x_sd[0]), float(des.x_sd[1])
        vsd0, vsd1 = float(des.x_sd_dot[0]), float(des.x_sd_dot[1])
        asd0, asd1 = float(des.x_sd_ddot[0]), float(des.x_sd_ddot[1])
        # fused image position and velocity (camera offset + encoder prediction), eqs. (7)-(9)
        fx, fy = l1 * c1 + l2 * c12, l1 * s1 + l2 * s12
        bs0, bs1 = float(m.beta_s[0]), float(m.beta_s[1])
        off0, off1 = float(s.offset[0]), float(s.offset[1])
        xs0 = a00 * fx + a01 * fy + bs0 + off0
        xs1 = a10 * fx + a11 * fy + bs1 + off1
        # seek: a constrained phase without contact (the tip stopped short of the wall) moves
        # the desired position's depth along the image direction into the wall at
        # seek_speed_px_s from where the designer has it, until contact (the touchdown force
        # grows with the speed at impact)
        if c.seek_speed_px_s > 0.0 and des.constrained and not s.contact:
            i0, i1 = -(a00 * n0 + a01 * n1), -(a10 * n0 + a11 * n1)  # image dir. into the wall
            k = 1.0 / math.hypot(i0, i1)
            i0, i1 = i0 * k, i1 * k
            z_sd = i0 * xsd0 + i1 * xsd1
            z_g = z_sd if s.z_seek is None else s.z_seek + c.seek_speed_px_s * dt
            if z_g > z_sd:  # the seek leads the designer
                vz = c.seek_speed_px_s
                if z_g >= z_sd + SEEK_DEPTH_PX:  # no wall where expected: stop there
                    z_g, vz = z_sd + SEEK_DEPTH_PX, 0.0
                dz = z_g - z_sd
                xsd0, xsd1 = xsd0 + dz * i0, xsd1 + dz * i1
                dv = vz - (i0 * vsd0 + i1 * vsd1)
                vsd0, vsd1 = vsd0 + dv * i0, vsd1 + dv * i1
                da = -(i0 * asd0 + i1 * asd1)
                asd0, asd1 = asd0 + da * i0, asd1 + da * i1
            else:
                z_g = z_sd
            s.z_seek = z_g
        else:
            s.z_seek = None
        aj00, aj01 = a00 * j00 + a01 * j10, a00 * j01 + a01 * j11
        aj10, aj11 = a10 * j00 + a11 * j10, a10 * j01 + a11 * j11
        vs0, vs1 = aj00 * w0 + aj01 * w1, aj10 * w0 + aj11 * w1
        if c.offset_rate_tau_s > 0.0:  # the camera's correction of the model velocity
            cap = RATE_FRACTION * math.hypot(vs0, vs1)
            r0, r1 = float(s.offset_rate[0]), float(s.offset_rate[1])
            norm = math.hypot(r0, r1)
            k = 1.0 if norm <= cap else cap / norm
            vs0, vs1 = vs0 + k * r0, vs1 + k * r1
        # visual errors and manifold, eq. (13)
        dx0, dx1 = xs0 - xsd0, xs1 - xsd1
        dxd0, dxd1 = vs0 - vsd0, vs1 - vsd1
        Ss0, Ss1 = dxd0 + c.alpha * dx0, dxd1 + c.alpha * dx1
        if s.t_start is None:  # visual t0: S_sd = S_s(t0) exp(-kappa_s (t - t0))
            s.t_start, s.S_s0 = t, (Ss0, Ss1)
        decay_s = math.exp(-c.kappa_s * (t - s.t_start))
        Ssd0, Ssd1 = s.S_s0[0] * decay_s, s.S_s0[1] * decay_s
        Sdl0, Sdl1 = Ss0 - Ssd0, Ss1 - Ssd1  # S_s_delta
        I_s, I_g = s.I_s, s.I_sgn_s
        I_s[0] += Sdl0 * dt
        I_s[1] += Sdl1 * dt
        I_g[0] += _sign(Sdl0) * dt
        I_g[1] += _sign(Sdl1) * dt
        g1, g2 = c.gamma_s1, c.gamma_s2
        xr0 = vsd0 - c.alpha * dx0 + Ssd0 - g1 * I_s[0] - g2 * I_g[0]  # (13)
        xr1 = vsd1 - c.alpha * dx1 + Ssd1 - g1 * I_s[1] - g2 * I_g[1]
        Svs0 = Sdl0 + g1 * I_s[0] + g2 * I_g[0]  # (15)
        Svs1 = Sdl1 + g1 * I_s[1] + g2 * I_g[1]
        ks = c.kappa_s
        xrr0 = asd0 - c.alpha * dxd0 - ks * Ssd0 - g1 * Sdl0 - g2 * math.tanh(c.v_s * Sdl0)  # (23)
        xrr1 = asd1 - c.alpha * dxd1 - ks * Ssd1 - g1 * Sdl1 - g2 * math.tanh(c.v_s * Sdl1)

        # J_Rinv_hat = J_hat^-1 R^-1 alpha_h^-1 (10) and its time derivative -J^-1 J_dot J_Rinv
        det = j00 * j11 - j01 * j10  # l1 l2 sin(q2): the elbow singularity at 0
        det = math.copysign(max(abs(det), DET_MIN), det)  # bounded J_hat^-1 (torque clips)
        ji00, ji01, ji10, ji11 = j11 / det, -j01 / det, -j10 / det, j00 / det
        ai00, ai01, ai10, ai11 = self._A_inv
        R00, R01 = ji00 * ai00 + ji01 * ai10, ji00 * ai01 + ji01 * ai11
        R10, R11 = ji10 * ai00 + ji11 * ai10, ji10 * ai01 + ji11 * ai11
        t00, t01 = jd00 * R00 + jd01 * R10, jd00 * R01 + jd01 * R11  # J_dot J_Rinv
        t10, t11 = jd10 * R00 + jd11 * R10, jd10 * R01 + jd11 * R11
        Rd00, Rd01 = -(ji00 * t00 + ji01 * t10), -(ji00 * t01 + ji01 * t11)
        Rd10, Rd11 = -(ji10 * t00 + ji11 * t10), -(ji10 * t01 + ji11 * t11)

        # constraint: Q, J_phi (normalised) and their derivatives (section VI). The force
        # terms act only once contact is detected (hysteresis): before that a constrained
        # phase seeks the surface under the free-motion law (in free space the JR3 reads only
        # the probe's inertia, which a force loop must not feed back).
        constrained = s.contact and (des.constrained or (des.approach and c.force_from_approach))
        if constrained and not s.constrained:  # t0 of the force manifold
            s.t0_F, s.dF, s.I_F, s.I_sgn_F, s.S_F0 = t, 0.0, 0.0, 0.0, 0.0
            s.engage_lam = lam  # the contact force the free law left
        s.constrained = constrained
        if constrained:
            p0, p1 = n0 * j00 + n1 * j10, n0 * j01 + n1 * j11  # J_phi = n^T J_hat [m/rad]
            pd0, pd1 = n0 * jd00 + n1 * jd10, n0 * jd01 + n1 * jd11
            norm = math.hypot(p0, p1)
            e0, e1 = p0 / norm, p1 / norm  # normalised J_phi
            proj = e0 * pd0 + e1 * pd1
            ed0, ed1 = (pd0 - e0 * proj) / norm, (pd1 - e1 * proj) / norm
            Q00, Q01, Q11 = 1.0 - e0 * e0, -e0 * e1, 1.0 - e1 * e1  # Q J_phi^T = 0
            Qd00, Qd01, Qd11 = -2.0 * ed0 * e0, -(ed0 * e1 + e0 * ed1), -2.0 * ed1 * e1
            # force errors and manifold, eq. (14); lambda_d never below the contact minimum,
            # which grows with the desired sliding speed
            floor = c.min_contact_force_N + c.contact_force_per_px_s * math.hypot(vsd0, vsd1)
            lam_d = max(des.lambda_d, floor)
            if c.engage_tau_s > 0.0:  # bumpless: blend from the force at t0 into lambda_d
                w = math.exp(-(t - s.t0_F) / c.engage_tau_s)
                lam_d = w * s.engage_lam + (1.0 - w) * lam_d
            d_lam = lam - lam_d
            s.dF += d_lam * dt
            S_Fd = s.S_F0 * math.exp(-c.kappa_F * (t - s.t0_F))
            S_Fd_dot = -c.kappa_F * S_Fd
            S_Fdelta = s.dF - S_Fd
            s.I_F += S_Fdelta * dt
            s.I_sgn_F += math.copysign(1.0, S_Fdelta) * dt if S_Fdelta else 0.0
            q_rf_dot = s.dF - S_Fd + c.gamma_F1 * s.I_F + c.gamma_F2 * s.I_sgn_F
            S_vF = q_rf_dot  # (15): S_vF = S_Fdelta + gamma_F1 int + gamma_F2 int sgn
            q_rf_ddot = (
                d_lam - S_Fd_dot + c.gamma_F1 * S_Fdelta + c.gamma_F2 * math.tanh(c.v_f * S_Fdelta)
            )  # (24)
        else:  # free motion: Q = I, J_phi = 0
            p0 = p1 = e0 = e1 = ed0 = ed1 = 0.0
            Q00, Q01, Q11 = 1.0, 0.0, 1.0
            Qd00 = Qd01 = Qd11 = 0.0
            d_lam = S_Fdelta = q_rf_dot = S_vF = q_rf_ddot = 0.0

        # uncalibrated nominal reference and joint error surface, eqs. (16)-(17)
        u0, u1 = R00 * xr0 + R01 * xr1, R10 * xr0 + R11 * xr1  # J_Rinv x_r_dot
        b = c.beta
        qr0 = Q00 * u0 + Q01 * u1 + b * e0 * q_rf_dot
        qr1 = Q01 * u0 + Q11 * u1 + b * e1 * q_rf_dot
        Sq0, Sq1 = w0 - qr0, w1 - qr1
        # continuous part of its derivative, eq. (22)
        r0 = (
            R00 * xrr0 + R01 * xrr1 + Rd00 * xr0 + Rd01 * xr1
        )  # J_Rinv x_r_ddot + J_Rinv_dot x_r_dot
        r1 = R10 * xrr0 + R11 * xrr1 + Rd10 * xr0 + Rd11 * xr1
        qrr0 = Q00 * r0 + Q01 * r1 + Qd00 * u0 + Qd01 * u1 + b * (e0 * q_rf_ddot + ed0 * q_rf_dot)
        qrr1 = Q01 * r0 + Q11 * r1 + Qd01 * u0 + Qd11 * u1 + b * (e1 * q_rf_ddot + ed1 * q_rf_dot)

        # regressor, evaluated at the nominal references (25), (31)
        q_r_dot = np.array([qr0, qr1])
        S_q = np.array([Sq0, Sq1])
        Y = self._regressor(q, (w0, w1), q_r_dot, np.array([qrr0, qrr1]), j00, j01, j10, j11,
                            Sq0, Sq1, constrained)  # fmt: skip
        theta = s.theta_hat
        tau = Y @ theta  # (27) / (32)
        tau[0] -= self._Kd[0] * Sq0
        tau[1] -= self._Kd[1] * Sq1
        tf0 = tf1 = 0.0
        if constrained:  # J_phi+^T (-lambda_d + eta dF) + beta J_phi (tanh + eta int sgn)
            kf = -lam_d + c.eta * s.dF
            kb = b * (math.tanh(c.v_f * S_Fdelta) + c.eta * s.I_sgn_F)
            tf0, tf1 = p0 * kf + e0 * kb, p1 * kf + e1 * kb
            tau[0] += tf0
            tau[1] += tf1
        theta = theta - self._Gamma_dt * (Y.T @ S_q)  # (28) / (33)
        np.minimum(theta, THETA_MAX, out=theta)  # finite whatever the inputs did (cheaper
        np.maximum(theta, -THETA_MAX, out=theta)  # than np.clip)
        s.theta_hat = theta

        return Output(
            tau=tau,
            x_s=np.array([xs0, xs1]),
            x_s_dot=np.array([vs0, vs1]),
            delta_x_s=np.array([dx0, dx1]),
            delta_x_s_dot=np.array([dxd0, dxd1]),
            s_s_delta=np.array([Sdl0, Sdl1]),
            s_vs=np.array([Svs0, Svs1]),
            lambda_meas=lam,
            delta_lambda=d_lam,
            delta_f=s.dF,
            s_f_delta=S_Fdelta,
            s_vf=S_vF,
            s_q_hat=S_q,
            q_dot_r=q_r_dot,
            Q=((Q00, Q01), (Q01, Q11)),
            j_phi=(e0, e1),
            q_dot_r_force=(b * e0 * q_rf_dot, b * e1 * q_rf_dot),
            q_ddot_r=(qrr0, qrr1),
            tau_force=(tf0, tf1),
        )

    def _regressor(
        self, q, qd, q_r_dot, q_r_ddot, j00, j01, j10, j11, Sq0, Sq1, constrained: bool
    ) -> np.ndarray:
        """[y_r(q, q_dot, q_r_dot, q_r_ddot) | J^T E J q_dot (B_t) | T2: diag(q_r_dot) | Y_f],
        filled into one buffer (the zero entries are never written)."""
        Y, p = self._Y, self.Y_dyn.p
        Y[:, :p] = self.Y_dyn.y_r(
            q, qd, q_r_dot, q_r_ddot
        )  # (25): H q_ddot_r + C(q, q_dot) q_dot_r
        if constrained:  # viscous contact friction J^T B_t J q_dot, B_t symmetric, eq. (1)
            v0, v1 = j00 * qd[0] + j01 * qd[1], j10 * qd[0] + j11 * qd[1]
            Y[0, p], Y[1, p] = j00 * v0, j01 * v0
            Y[0, p + 1], Y[1, p + 1] = j00 * v1 + j10 * v0, j01 * v1 + j11 * v0
            Y[0, p + 2], Y[1, p + 2] = j10 * v1, j11 * v1
        else:
            Y[:, p : p + 3] = 0.0
        if self.cfg.theorem == 2:  # sigma_12 q_dot_r and the LuGre regressor Y_f, eq. (31)
            th0, th1 = math.tanh(self.cfg.xi_f * Sq0), math.tanh(self.cfg.xi_f * Sq1)
            Y[0, p + 3], Y[1, p + 4] = q_r_dot[0], q_r_dot[1]
            Y[0, p + 5], Y[1, p + 6] = abs(qd[0]) * th0, abs(qd[1]) * th1
            Y[0, p + 7], Y[1, p + 8] = th0, th1
        return Y
