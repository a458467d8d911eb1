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
from dataclasses import dataclass, field, fields

import numpy as np

from visforce_control.regressor import BaseRegressor
from visforce_control.trajectory import PHASE_APPROACH as TRAJECTORY_APPROACH
from visforce_control.trajectory import PHASE_CONSTRAINED as TRAJECTORY_CONSTRAINED
from visforce_models.filters import Butterworth2
from visforce_models.planar import ArmCameraModel

PHASE_INIT, PHASE_FREE, PHASE_CONTACT, PHASE_CONSTRAINED, PHASE_HOLD, PHASE_STOP = range(6)
PHASE_NAMES = ("INIT", "FREE", "CONTACT", "CONSTRAINED", "HOLD", "STOP")
HISTORY = 1024  # encoder history [steps] for latency-compensated vision fusion
RATE_FRACTION = 0.5  # the camera's velocity correction is at most this fraction of the model's
SEEK_DEPTH_PX = 3.0  # [px] a seek stops this far beyond the designer's position
DET_MIN = 1e-4  # [m^2] |det J_hat| floor (|sin q2| ~ 1e-3): the law stays finite at the elbow
THETA_MAX = 1e4  # |theta_hat| bound: a finiteness guard far outside any plausible estimate


@dataclass(frozen=True)
class ControllerConfig:
    """Gains (Table I defaults) and limits. Units: image px, N, rad, s."""

    theorem: int = 2  # 1: eqs. (27)-(28); 2: with the LuGre compensator, eqs. (32)-(33)
    K_d: tuple[float, float] = (20.0, 1.65)  # [N m s/rad] (27)
    alpha: float = 5.0  # [1/s] (13)
    beta: float = 0.1  # force-reference gain (12)
    eta: float = 0.3  # (27)
    gamma_s1: float = 0.1  # (13)
    gamma_s2: float = 0.1  # (13)
    gamma_F1: float = 0.01  # (14)
    gamma_F2: float = 0.01  # (14)
    Gamma: float = 0.01  # adaptation gain (28): Gamma = diag(Gamma * Gamma_scale per group)
    # per regressor group: inertial base parameters, contact viscous B_t, joint viscous
    # sigma_12 (Theorem 2), LuGre Y_f (Theorem 2)
    Gamma_scale: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    kappa_s: float = 20.0  # (13) S_sd decay [1/s]
    kappa_F: float = 20.0  # (14) S_Fd decay [1/s]
    v_s: float = 50.0  # tanh slope of the visual split (21)
    v_f: float = 50.0  # tanh slope of the force split (21), also mu of (32)
    xi_f: float = 50.0  # tanh slope of the LuGre regressor (31)
    tau_limit: tuple[float, float] = (7.16, 3.82)  # [N m] drive peak torques
    dt: float = 0.001  # [s] control period
    velocity_cutoff_hz: float = 20.0  # Butterworth on the Euler-differenced encoders
    force_cutoff_hz: float = 0.0  # 2nd-order low-pass on lambda (0: off)
    init_time_s: float = 0.3  # JR3 bias zeroing under the PD hold
    hold_kp: tuple[float, float] = (150.0, 15.0)  # [N m/rad] high-gain joint PD (INIT)
    hold_kd: tuple[float, float] = (8.0, 0.8)  # [N m s/rad]
    contact_on_N: float = 1.0  # contact detected above this normal force ...
    contact_on_samples: int = 5  # ... for this many steps
    contact_off_N: float = 0.2  # contact lost below this ...
    contact_off_samples: int = 50  # ... for this many steps
    min_contact_force_N: float = 0.5  # constrained phases track max(lambda_d, this ...
    contact_force_per_px_s: float = 0.0  # ... + this * |x_sd_dot|) [N per px/s] (sliding)
    engage_tau_s: float = 0.0  # [s] force law on: lambda_d starts at lambda (0: off)
    seek_speed_px_s: float = 0.0  # constrained phase without contact: seek the wall [px/s]
    force_from_approach: bool = False  # force terms on at contact in approach phases too
    force_limit_N: float = 40.0  # stop above this normal force ...
    force_limit_samples: int = 20  # ... for this many steps (touchdown spikes are shorter)
    reverse_force_limit_N: float = 5.0  # stop below minus this (the wall pulls: far side)
    wrench_range_N: float = 200.0  # [N] the JR3's rated range: a reading beyond is a fault
    # the desired-trajectory envelope (see Desired): outside it the controller holds the last
    # sample inside, at rest, and says why
    image_size: tuple[float, float] = (640.0, 480.0)  # [px] x_sd must lie in the image ...
    # ... and in the workspace, a box in the image (u_min, v_min, u_max, v_max) [px]: the
    # reach cannot be checked through the uncertain camera model (at 30 % error its map puts
    # points of the task a metre from the base); default: the whole image
    workspace_px: tuple[float, float, float, float] = (0.0, 0.0, 639.0, 479.0)
    desired_speed_max_px_s: float = 300.0  # [px/s] |x_sd_dot| (the paper task: < 100)
    desired_accel_max_px_s2: float = 5000.0  # [px/s^2] |x_sd_ddot| (the paper task: < 200)
    desired_jump_px: float = 5.0  # [px] x_sd may move speed_max dt + this between samples
    desired_force_rate_max_N_s: float = 200.0  # [N/s] |lambda_d_dot|
    stop_damping: tuple[float, float] = (4.0, 0.4)  # [N m s/rad] in STOP
    vision_timeout_s: float = 0.15  # vision older than this -> HOLD
    offset_rate_tau_s: float = 0.0  # low-pass of the camera offset's drift rate (0: not used)
    surface_normal: tuple[float, float] = (1.0, 0.0)  # n: base frame, into free space
    estimate_error: float = 0.1  # fraction on l1, l2, alpha_s, h, theta, beta_s
    estimate_signs: tuple[float, ...] = (1.0, -1.0, 1.0, 1.0, -1.0, 1.0)

    RANGES = {  # name: (lo, hi), checked by validate() and by the node's parameters
        "theorem": (1, 2),
        "alpha": (0.0, 100.0),
        "beta": (0.0, 10.0),
        "eta": (0.0, 10.0),
        "gamma_s1": (0.0, 100.0),
        "gamma_s2": (0.0, 100.0),
        "gamma_F1": (0.0, 100.0),
        "gamma_F2": (0.0, 100.0),
        "Gamma": (0.0, 1000.0),
        "Gamma_scale": (0.0, 1e6),
        "kappa_s": (0.0, 1000.0),
        "kappa_F": (0.0, 1000.0),
        "v_s": (1e-3, 1e4),
        "v_f": (1e-3, 1e4),
        "xi_f": (1e-3, 1e4),
        "K_d": (0.0, 500.0),
        "tau_limit": (0.01, 100.0),
        "dt": (1e-4, 0.01),
        "velocity_cutoff_hz": (1.0, 400.0),
        "force_cutoff_hz": (0.0, 400.0),
        "init_time_s": (0.0, 10.0),
        "hold_kp": (0.0, 5000.0),
        "hold_kd": (0.0, 500.0),
        "contact_on_N": (0.0, 100.0),
        "contact_on_samples": (1, 10000),
        "contact_off_N": (0.0, 100.0),
        "contact_off_samples": (1, 10000),
        "force_limit_N": (0.1, 200.0),
        "min_contact_force_N": (0.0, 50.0),
        "contact_force_per_px_s": (0.0, 10.0),
        "engage_tau_s": (0.0, 10.0),
        "seek_speed_px_s": (0.0, 100.0),
        "force_from_approach": (0, 1),
        "force_limit_samples": (1, 10000),
        "reverse_force_limit_N": (0.1, 200.0),
        "wrench_range_N": (1.0, 10000.0),
        "image_size": (1.0, 100000.0),
        "workspace_px": (0.0, 100000.0),
        "desired_speed_max_px_s": (1.0, 100000.0),
        "desired_accel_max_px_s2": (1.0, 1e7),
        "desired_jump_px": (0.0, 10000.0),
        "desired_force_rate_max_N_s": (0.0, 1e6),
        "stop_damping": (0.0, 100.0),
        "vision_timeout_s": (0.001, 10.0),
        "offset_rate_tau_s": (0.0, 10.0),
        "surface_normal": (-1.0, 1.0),
        "estimate_error": (0.0, 0.5),
        "estimate_signs": (-1.0, 1.0),
    }

    def validate(self) -> None:
        """Raise ValueError naming the first out-of-range field."""
        for f in fields(self):
            if f.name not in self.RANGES:
                continue
            lo, hi = self.RANGES[f.name]
            value = getattr(self, f.name)
            for v in value if isinstance(value, tuple) else (value,):
                if not (isinstance(v, int | float) and math.isfinite(v) and lo <= v <= hi):
                    raise ValueError(f"{f.name}: {value!r} is outside [{lo}, {hi}]")
        if self.contact_off_N >= self.contact_on_N:
            raise ValueError("contact_off_N must be below contact_on_N (hysteresis)")
        if abs(math.hypot(*self.surface_normal) - 1.0) > 1e-6:
            raise ValueError(f"surface_normal: {self.surface_normal} must be a unit vector")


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


def _inv2(M: np.ndarray) -> np.ndarray:
    a, b, c, d = M[0, 0], M[0, 1], M[1, 0], M[1, 1]
    det = a * d - b * c
    return np.array([[d, -b], [-c, a]]) / det


class VisualForceController:
    """One instance per run. Call :meth:`vision` for each camera measurement and
    :meth:`step` once per control period; both are cheap (see ``controller_bench``)."""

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
        self._n = np.asarray(new.surface_normal, float)
        self._Kd = np.asarray(new.K_d, float)
        self._lim = np.asarray(new.tau_limit, float)
        if {"estimate_error", "estimate_signs"} & changes.keys():
            self.model = ArmCameraModel.perturbed(new.estimate_error, new.estimate_signs)
        if "theorem" in changes and len(self.theta_hat) != self.n_params:
            self.theta_hat = np.zeros(self.n_params)
        self._cache_model()

    def _cache_model(self) -> None:
        """Constants of the 1 kHz law: A = alpha_h R(theta), its inverse, the Y buffer."""
        A = self.model.A
        self._A = tuple(float(x) for x in A.ravel())
        self._A_inv = tuple(float(x) for x in _inv2(A).ravel())
        self._Y = np.zeros((2, self.n_params))
        c, p = self.cfg, self.Y_dyn.p
        sizes = (p, 3, 2, 4) if c.theorem == 2 else (p, 3)
        self._Gamma_dt = c.Gamma * c.dt * np.repeat(np.asarray(c.Gamma_scale[: len(sizes)]), sizes)

    def reset(self) -> None:
        c = self.cfg
        self._cache_model()
        self._n = np.asarray(c.surface_normal, float)
        self._Kd = np.asarray(c.K_d, float)
        self._lim = np.asarray(c.tau_limit, float)
        self.theta_hat = np.zeros(self.n_params)  # theta_hat(t0) = 0 (section X)
        self._vel = Butterworth2(c.velocity_cutoff_hz, c.dt, 2)
        self._flt = Butterworth2(c.force_cutoff_hz, c.dt, 1) if c.force_cutoff_hz > 0 else None
        self._lam_buf = np.zeros(1)
        self._f_last = np.zeros(3)  # the last finite JR3 force (a non-finite one is replaced)
        self._qd = np.zeros(2)
        self._q_prev: np.ndarray | None = None
        self._k_prev = 0
        self._q_hist = np.zeros((HISTORY, 2))
        self._k_hist = np.full(HISTORY, -1, np.int64)
        self._t_hist = np.zeros(HISTORY)
        self._offset: np.ndarray | None = None  # r = x_s_cam - x_s_hat(q) at the last frame
        self._offset_rate = np.zeros(2)  # low-passed d r / d t [px/s]
        self._t_offset = -math.inf  # capture time of the last offset
        self._t_vision = -math.inf
        self._q_hold: np.ndarray | None = None
        self._t_first = 0.0  # [s] time of the first step
        self._bias_sum, self._bias_n = np.zeros(3), 0
        self._bias = np.zeros(3)
        self._t_start: float | None = None  # first step after INIT (visual t0)
        self._S_s0 = (0.0, 0.0)
        self._I_s = [0.0, 0.0]  # int S_s_delta (13)
        self._I_sgn_s = [0.0, 0.0]  # int sign(S_s_delta) (13)
        self._constrained = False
        self._t0_F = 0.0
        self._dF = 0.0  # Delta F = int Delta lambda (14)
        self._S_F0 = 0.0
        self._engage_lam = 0.0  # [N] measured lambda when the force law came on
        self._I_F = 0.0  # int S_F_delta (14)
        self._I_sgn_F = 0.0  # int sign(S_F_delta) (14)
        self._contact = False
        self._on_count = self._off_count = self._limit_count = 0
        self._stopped = False
        self.stop_reason = ""
        self._admitted: Desired | None = None  # the last desired sample inside the envelope
        self._held: Desired | None = None  # that sample at rest, while samples are refused
        self._t_desired: float | None = None  # time of the previous desired sample
        self.desired_reason = ""  # why the current desired sample is refused ("" = followed)
        self.rejected_desired = 0  # desired samples refused since reset
        self._hold: Desired | None = None
        self._last_desired: Desired | None = None
        self._z_seek: float | None = None  # [px] seek: the desired depth along i

    # ---- sensors ---------------------------------------------------------------------------
    def vision(self, t_capture: float, x_s: np.ndarray) -> bool:
        """A camera measurement of the marker at capture time ``t_capture``. Returns False
        when no encoder reading within one period of that time is in the history (too old,
        or missed). On the wall clock stamps are not multiples of dt and a late controller
        may skip states: the nearest stored reading of the steps around t_capture is used."""
        if not np.all(np.isfinite(x_s)):
            return False
        k = int(round(t_capture / self.cfg.dt))
        i, best = -1, self.cfg.dt * (1.0 + 1e-6)
        for kk in (k, k - 1, k + 1, k - 2, k + 2):  # on a tie the earlier candidate stays
            j = kk % HISTORY
            if kk >= 0 and self._k_hist[j] == kk and abs(self._t_hist[j] - t_capture) < best:
                i, best = j, abs(self._t_hist[j] - t_capture)
        if i < 0:
            return False
        offset = np.asarray(x_s, float) - self.model.image(self._q_hist[i])
        tau, gap = self.cfg.offset_rate_tau_s, t_capture - self._t_offset
        if tau > 0.0 and self._offset is not None and 0.0 < gap < 0.5:
            a = gap / (tau + gap)  # first-order low-pass of the offset drift rate
            self._offset_rate += a * ((offset - self._offset) / gap - self._offset_rate)
        self._offset, self._t_offset = offset, t_capture
        self._t_vision = max(self._t_vision, t_capture)
        return True

    def lose_vision(self) -> None:
        """The tracker reported LOST: treat vision as stale now."""
        self._t_vision = -math.inf
        self._offset_rate[:] = 0.0

    def _normal_force(self, q: np.ndarray, f_sensor: np.ndarray) -> float:
        """lambda: the wall's normal force on the tip [N] from the JR3 (bias removed)."""
        f = f_sensor - self._bias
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
        c = self.cfg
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
        ref, jump, gap = self._admitted, math.inf, 0.0
        if ref is not None and self._t_desired is not None:
            gap = max(t - self._t_desired, 0.0)
            jump = math.hypot(x0 - float(ref.x_sd[0]), x1 - float(ref.x_sd[1]))
        if jump <= c.desired_speed_max_px_s * gap + c.desired_jump_px:
            return ""  # continues the admitted trajectory
        if q is None or self._offset is None:
            # no image of the tip yet: a task cannot be seen to start where the tip is (a
            # sample admitted now would be driven to once the camera comes in, from wherever
            # the arm is: a restarted controller or sim under a designer in mid-task)
            return (
                "desired: no image of the tip yet"
                if ref is None
                else f"desired: x_sd jumped {jump:.1f} px"
            )
        tip = self.model.image(q) + self._offset
        off = math.hypot(x0 - float(tip[0]), x1 - float(tip[1]))
        if off <= c.desired_jump_px:
            return ""  # starts where the tip is
        if ref is None:
            return f"desired: x_sd starts {off:.1f} px from the tip"
        return f"desired: x_sd jumped {jump:.1f} px in {1e3 * gap:.0f} ms"

    def _admit(self, t: float, q: np.ndarray, des: Desired | None) -> Desired | None:
        """The sample to follow: ``des`` inside the envelope, else the last admitted one at
        rest (None before any: the INIT hold)."""
        if des is None or (not des.active and not des.invalid):
            # no task: the next one must start where the tip is
            self._admitted, self._held, self.desired_reason = None, None, ""
            return des
        reason = self.check_desired(t, des, q)
        self._t_desired = t
        if not reason:
            self._admitted, self._held, self.desired_reason = des, None, ""
            return des
        self.rejected_desired += 1
        self.desired_reason = reason
        base = self._admitted
        if base is None:
            return None
        if self._held is None:
            self._held = Desired(
                base.x_sd.copy(),
                np.zeros(2),
                np.zeros(2),
                base.lambda_d,
                0.0,
                base.constrained,
                approach=base.approach,
            )
        return self._held

    # ---- the control step ------------------------------------------------------------------
    def step(self, t: float, q: np.ndarray, f_sensor: np.ndarray, des: Desired | None) -> Output:
        """One control period at time ``t`` [s]: encoder angles ``q`` (finite, else
        ValueError: the caller answers nothing and the plant's watchdog acts), the JR3 force
        ``f_sensor`` (a non-finite one is replaced by the last finite one) and the desired
        sample ``des`` (held over when outside the envelope, :meth:`check_desired`)."""
        c = self.cfg
        q = np.asarray(q, float)
        if not (math.isfinite(t) and math.isfinite(q[0]) and math.isfinite(q[1])):
            raise ValueError(f"step: t and q must be finite, got t={t}, q={q}")
        k = int(round(t / c.dt))
        self._q_hist[k % HISTORY], self._k_hist[k % HISTORY] = q, k
        self._t_hist[k % HISTORY] = t
        if self._q_prev is None:
            qd_raw = np.zeros(2)
        else:  # Euler over the steps since the last state (more than one if states were missed)
            qd_raw = (q - self._q_prev) / (max(1, k - self._k_prev) * c.dt)
        self._q_prev, self._k_prev = q, k
        qd = self._vel(qd_raw, self._qd)  # Euler + 2nd-order Butterworth (section X-A)

        if self._q_hold is None:
            self._q_hold, self._t_first = q.copy(), t
        # INIT lasts init_time_s from the first step, on whatever clock t runs (sim time from
        # 0 in lockstep, wall time since 1970 in realtime)
        initialising = t - self._t_first < c.init_time_s
        f_sensor = np.asarray(f_sensor, float)
        lim = c.wrench_range_N  # NaN fails it too
        if not (abs(f_sensor[0]) <= lim and abs(f_sensor[1]) <= lim):
            # non-finite or beyond the sensor's range (a fault): never into the bias, the
            # filter or the integrators (one 1e308 N sample made theta_hat NaN for good)
            f_sensor = self._f_last
        self._f_last = f_sensor
        lam = self._normal_force(q, f_sensor)
        if self._flt is not None and not initialising:
            lam = float(self._flt(np.array([lam]), self._lam_buf)[0])
        vision_age = t - self._t_vision
        des = self._admit(t, q, des)

        # INIT: zero the JR3 under a high-gain PD hold (theta_hat = 0, section X)
        if initialising or self._offset is None or des is None or not des.active:
            if initialising:
                self._bias_sum += f_sensor
                self._bias_n += 1
                self._bias = self._bias_sum / self._bias_n
            tau = np.asarray(c.hold_kp) * (self._q_hold - q) - np.asarray(c.hold_kd) * qd
            return self._finish(
                Output(tau=tau, phase=PHASE_INIT, lambda_meas=lam, vision_age_s=vision_age)
            )

        # force supervision: a latched safe stop on |lambda| above the limit, or on a wall
        # that pulls (lambda below -reverse_force_limit_N: the tip pressing on the far side,
        # or a sensor fault), for force_limit_samples steps
        over = lam > c.force_limit_N or lam < -c.reverse_force_limit_N or not math.isfinite(lam)
        self._limit_count = self._limit_count + 1 if over else 0
        if self._limit_count >= c.force_limit_samples and not self._stopped:
            self._stopped = True
            self.stop_reason = (
                f"force: lambda = {lam:.1f} N for {c.force_limit_samples} steps, outside "
                f"[-{c.reverse_force_limit_N}, {c.force_limit_N}] N; STOP until reset"
            )
        if self._stopped:
            tau = -np.asarray(c.stop_damping) * qd
            return self._finish(
                Output(
                    tau=tau,
                    phase=PHASE_STOP,
                    lambda_meas=lam,
                    vision_age_s=vision_age,
                    hold_reason=self.stop_reason,
                )
            )

        # contact detection with hysteresis
        if self._contact:
            self._off_count = self._off_count + 1 if lam < c.contact_off_N else 0
            self._contact = self._off_count < c.contact_off_samples
        else:
            self._on_count = self._on_count + 1 if lam > c.contact_on_N else 0
            self._contact = self._on_count >= c.contact_on_samples
            if self._contact:
                self._off_count = 0

        # vision stale or lost: stop the trajectory, hold on the encoders
        holding = vision_age > c.vision_timeout_s
        if holding:
            if self._hold is None:
                base = self._last_desired or des
                self._hold = Desired(
                    base.x_sd.copy(),
                    np.zeros(2),
                    np.zeros(2),
                    base.lambda_d,
                    0.0,
                    base.constrained,
                    approach=base.approach,
                )
            des = self._hold
        else:
            self._hold = None
            self._last_desired = des

        out = self._law(t, q, qd, lam, des)
        out.phase = (
            PHASE_HOLD
            if holding
            else (
                PHASE_CONSTRAINED
                if self._constrained
                else PHASE_CONTACT if self._contact else PHASE_FREE
            )
        )
        out.vision_age_s = vision_age
        return self._finish(out)

    def _finish(self, out: Output) -> Output:
        t0, t1 = float(out.tau[0]), float(out.tau[1])  # scalar: np.clip costs ~5 us here
        l0, l1 = float(self._lim[0]), float(self._lim[1])
        out.saturated = np.array([abs(t0) > l0, abs(t1) > l1])
        out.tau = np.array([min(max(t0, -l0), l0), min(max(t1, -l1), l1)])
        out.in_contact = self._contact
        out.theta_hat = self.theta_hat
        if not out.hold_reason:
            out.hold_reason = self.desired_reason
        return out

    def _law(self, t: float, q: np.ndarray, qd: np.ndarray, lam: float, des: Desired) -> Output:
        # Scalar arithmetic on the 2x2 quantities: a numpy call costs ~1 us, and the law made
        # about a hundred of them per step (controller_bench: 0.16-0.22 ms then, 31-49 us now).
        c, m = self.cfg, self.model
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
        off0, off1 = float(self._offset[0]), float(self._offset[1])
        xs0 = a00 * fx + a01 * fy + bs0 + off0
        xs1 = a10 * fx + a11 * fy + bs1 + off1
        # seek: a constrained phase without contact (the tip stopped short of the wall) moves
        # the desired position's depth along the image direction into the wall at
        # seek_speed_px_s from where the designer has it, until contact (the touchdown force
        # grows with the speed at impact)
        if c.seek_speed_px_s > 0.0 and des.constrained and not self._contact:
            i0, i1 = -(a00 * n0 + a01 * n1), -(a10 * n0 + a11 * n1)  # image dir. into the wall
            k = 1.0 / math.hypot(i0, i1)
            i0, i1 = i0 * k, i1 * k
            z_sd = i0 * xsd0 + i1 * xsd1
            z_g = z_sd if self._z_seek is None else self._z_seek + c.seek_speed_px_s * dt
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
            self._z_seek = z_g
        else:
            self._z_seek = None
        aj00, aj01 = a00 * j00 + a01 * j10, a00 * j01 + a01 * j11
        aj10, aj11 = a10 * j00 + a11 * j10, a10 * j01 + a11 * j11
        vs0, vs1 = aj00 * w0 + aj01 * w1, aj10 * w0 + aj11 * w1
        if c.offset_rate_tau_s > 0.0:  # the camera's correction of the model velocity
            cap = RATE_FRACTION * math.hypot(vs0, vs1)
            r0, r1 = float(self._offset_rate[0]), float(self._offset_rate[1])
            norm = math.hypot(r0, r1)
            k = 1.0 if norm <= cap else cap / norm
            vs0, vs1 = vs0 + k * r0, vs1 + k * r1
        # visual errors and manifold, eq. (13)
        dx0, dx1 = xs0 - xsd0, xs1 - xsd1
        dxd0, dxd1 = vs0 - vsd0, vs1 - vsd1
        Ss0, Ss1 = dxd0 + c.alpha * dx0, dxd1 + c.alpha * dx1
        if self._t_start is None:  # visual t0: S_sd = S_s(t0) exp(-kappa_s (t - t0))
            self._t_start, self._S_s0 = t, (Ss0, Ss1)
        decay_s = math.exp(-c.kappa_s * (t - self._t_start))
        Ssd0, Ssd1 = self._S_s0[0] * decay_s, self._S_s0[1] * decay_s
        Sdl0, Sdl1 = Ss0 - Ssd0, Ss1 - Ssd1  # S_s_delta
        I_s, I_g = self._I_s, self._I_sgn_s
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
        constrained = self._contact and (
            des.constrained or (des.approach and c.force_from_approach)
        )
        if constrained and not self._constrained:  # t0 of the force manifold
            self._t0_F, self._dF, self._I_F, self._I_sgn_F, self._S_F0 = t, 0.0, 0.0, 0.0, 0.0
            self._engage_lam = lam  # the contact force the free law left
        self._constrained = constrained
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
                w = math.exp(-(t - self._t0_F) / c.engage_tau_s)
                lam_d = w * self._engage_lam + (1.0 - w) * lam_d
            d_lam = lam - lam_d
            self._dF += d_lam * dt
            S_Fd = self._S_F0 * math.exp(-c.kappa_F * (t - self._t0_F))
            S_Fd_dot = -c.kappa_F * S_Fd
            S_Fdelta = self._dF - S_Fd
            self._I_F += S_Fdelta * dt
            self._I_sgn_F += math.copysign(1.0, S_Fdelta) * dt if S_Fdelta else 0.0
            q_rf_dot = self._dF - S_Fd + c.gamma_F1 * self._I_F + c.gamma_F2 * self._I_sgn_F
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
        theta = self.theta_hat
        tau = Y @ theta  # (27) / (32)
        tau[0] -= self._Kd[0] * Sq0
        tau[1] -= self._Kd[1] * Sq1
        tf0 = tf1 = 0.0
        if constrained:  # J_phi+^T (-lambda_d + eta dF) + beta J_phi (tanh + eta int sgn)
            kf = -lam_d + c.eta * self._dF
            kb = b * (math.tanh(c.v_f * S_Fdelta) + c.eta * self._I_sgn_F)
            tf0, tf1 = p0 * kf + e0 * kb, p1 * kf + e1 * kb
            tau[0] += tf0
            tau[1] += tf1
        theta = theta - self._Gamma_dt * (Y.T @ S_q)  # (28) / (33)
        np.minimum(theta, THETA_MAX, out=theta)  # finite whatever the inputs did (np.clip
        np.maximum(theta, -THETA_MAX, out=theta)  # costs 4 us here, these two 1 us)
        self.theta_hat = theta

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
            delta_f=self._dF,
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
