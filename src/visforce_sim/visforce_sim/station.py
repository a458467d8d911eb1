"""The constrained-robot station of Dean-Leon et al. (section X) as a ROS-free MuJoCo core.

A 2-DOF direct-drive arm (Table I: m1 = 6.72 kg, m2 = 2.03 kg, l1 = 0.4 m, l2 = 0.3 m) moves in
a horizontal plane, so gravity acts along the joint axes and produces no torque. Its JR3 probe
tip slides on a steel wall; a fixed overhead camera sees a red marker on the probe. The plant
is eq. (1)::

    H q_ddot + C q_dot = tau + J_phi+^T lambda - F(q_dot, z) - J^T B_t J q_dot

with MuJoCo providing H, C and the contact force lambda (plus Coulomb contact friction, mu =
0.15), :mod:`visforce_sim.lugre` the LuGre joint friction F (eq. 29), and this module the
viscous tangential contact friction J^T B_t J q_dot, B_t = b_t t t^T (t: wall tangent, b_t =
2 N s/m by default), applied only while the tip touches the wall.

Frames: MuJoCo world z up; robot base frame (x_b) = world rotated 180 deg about x (base y =
-world y, base z down); see models/constrained_arm.xml. Everything this module returns is in
the base frame unless it says otherwise; the JR3 wrench is in the JR3 sensor frame (axes of
link 2: rotated q1 + q2 about base z).

Wall (section X-B: "the contact surface is at y = 136 pixel"): the image line v = 136 px maps
by eq. (7) to the base-plane line n . x_b = x_w with n = +x_b (into free space) and
x_w = (beta_v - 136) / |alpha_h| = 0.014755 m. x_w is the contact line of the tip CENTRE: the
wall face is at x_w - r_tip (r_tip = 5 mm), so in contact the marker pixel is v = 136 px minus
the (micrometre) penetration. Tangent t = +y_b, the direction of increasing image u. The wall
spans t . x_b in [-0.34, -0.04] m (the task moves along u = 230 -> 299 px, y_b = -0.262 ->
-0.118). Its pose is computed from the camera parameters at load and written into the model.

Timing of one :meth:`Station.step` (one control period, default 1 ms, optionally split into
``n_substeps`` physics steps): saturate the command per joint, then per physics step compute
the LuGre friction over the step at the current velocity and the contact viscous friction,
apply them through ``qfrc_applied``, ``mj_step2`` (integrate) and ``mj_forward`` at the new
state. So after a step every output describes the state at the new time ``time`` with the
torque of that step still held (a sample-and-hold drive): positions, contact, the JR3 reading.

Outputs: :meth:`joint_state` gives what a real drive gives: encoder positions (8192
counts/rev), the backward difference of successive encoder positions over the control period
as velocity (quantised, unfiltered: the controller filters), and the applied torque.
:meth:`wrench` gives the JR3 reading (bias, noise, saturation, optional filter: see
:mod:`visforce_sim.sensors`). :meth:`ground_truth` gives the truth, for tests and reports only.

Determinism: same config, seed and command sequence give bitwise identical outputs.

Nothing here imports rclpy.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from visforce_models.camera import CameraParams
from visforce_models.model import (
    BASE_BODY,
    JOINT_NAMES,
    JR3_SITE,
    MARKER_SITE,
    TIP_SITE,
    model_path,
)
from visforce_runtime.spec import P, specified

from .camera import CameraModel, CameraRenderer
from .lugre import LuGre, LuGreParams
from .sensors import JR3, Encoders, JR3Params

__all__ = [
    "CONTACT_SPEC",
    "STATION_SPEC",
    "CameraRenderer",
    "ContactParams",
    "GroundTruth",
    "Station",
    "StationConfig",
    "Wall",
]

WALL_GEOM = "wall"
TIP_GEOM = "tip"
CAMERA_NAME = "overhead"


#: Tip-wall contact parameters
CONTACT_SPEC = (
    P(
        "b_t",
        2.0,
        "viscous tangential contact friction b_t of B_t = b_t t t^T, eq. (1)",
        0.0,
        1000.0,
        unit="N s/m",
    ),
    P("viscous_enabled", True, "apply -J^T B_t J q_dot while in contact"),
    P("mu", 0.15, "Coulomb friction coefficient of the tip on the wall", 0.0, 2.0),
    P(
        "coulomb",
        "applied",
        "Coulomb friction: applied (-mu lambda_n tanh(v_t/v_slip), frictionless MuJoCo "
        "contact) or mujoco (MuJoCo's elliptic cone; lifts off when sliding under ~1 N)",
        choices=("applied", "mujoco"),
    ),
    P(
        "v_slip",
        0.002,
        "tanh speed of the applied Coulomb friction: 76 % of mu lambda_n at v_slip, 99.5 % at "
        "3 v_slip",
        1e-5,
        1.0,
        unit="m/s",
    ),
)


@specified(CONTACT_SPEC)
class ContactParams:
    """Tip-wall contact parameters: the fields, defaults, ranges and units are
    :data:`CONTACT_SPEC`.

    ``coulomb`` says how the Coulomb friction is simulated. ``"applied"`` (default): the
    station applies -mu lambda_n tanh(v_t / v_slip) t at the tip, with lambda_n the wall's
    normal force of the last physics step, and MuJoCo solves a frictionless (condim 1) normal
    contact. ``"mujoco"``: MuJoCo's soft elliptic friction cone (condim 3, the MJCF's
    solreffriction). MuJoCo's cone couples sliding into the normal direction: a tip sliding at
    a few cm/s under less than about 1 N of push lifts off the wall for single steps, every
    4-8 ms (``visforce_sim.contact_check`` prints the counts), which no controller can hold;
    the applied model does not.
    """

    def validate(self, prefix: str = "contact") -> None:
        """Raise ValueError naming the first malformed or out-of-range field."""
        for p in self.SPEC:  # the table's types
            p.renamed(f"{prefix}.{p.name}").coerce(getattr(self, p.name))
        self.check_ranges(f"{prefix}.")


#: Every parameter of the station (the nested lugre, jr3, contact and camera come from
#: LUGRE_SPEC, JR3_SPEC, CONTACT_SPEC and visforce_models.camera.CAMERA_SPEC)
STATION_SPEC = (
    P(
        "model_path",
        "",
        "MJCF file of the station (empty: the installed constrained_arm.xml)",
        read_only=True,
    ),
    P("dt", 0.001, "control period = one step (1 ms: the paper's 1 kHz)", 1e-5, 0.01, unit="s"),
    P(
        "n_substeps",
        1,
        "physics steps per control period (timestep dt / n_substeps <= 2 ms)",
        1,
        50,
    ),
    P(
        "initial_q",
        (-2.0866, 2.3787),
        "joint positions at start and reset (default: the tip in free space at (u, v) = "
        "(230, 100) px, where the paper's task starts)",
        -3.2,
        3.2,
        length=2,
        unit="rad",
    ),
    P("initial_qd", (0.0, 0.0), "joint velocities at start and reset", length=2, unit="rad/s"),
    P(
        "tau_limit",
        (7.16, 3.82),
        "torque saturation per joint (> 0): the drives' peak torques, Yaskawa SGM-08A314 "
        "(750 W, rated 2.39) and SGM-04U3B4L (400 W, rated 1.27)",
        0.0,
        100.0,
        length=2,
        unit="N m",
    ),
    P(
        "encoder_counts_per_rev",
        8192,
        "encoder counts per revolution: 2048 ppr x 4 quadrature",
        1,
        2**31 - 1,
    ),
    P("wall_v_px", 136.0, "image line v of the wall's contact line (section X-B)", unit="px"),
    P(
        "wall_span",
        (-0.34, -0.04),
        "wall extent along its tangent, (min, max) of t . x_b",
        length=2,
        unit="m",
    ),
    P(
        "payload_kg",
        0.0,
        "a point mass at the probe tip, in the plant only (an unmodelled payload between the "
        "JR3 and the wall)",
        0.0,
        5.0,
        unit="kg",
    ),
)


@specified(
    STATION_SPEC,
    nested={
        "lugre": LuGreParams,
        "jr3": JR3Params,
        "contact": ContactParams,
        "camera": CameraParams,
    },
)
class StationConfig:
    """Every parameter of the station, with the documented defaults: the fields, defaults,
    ranges and units are :data:`STATION_SPEC`, then the nested ``lugre``, ``jr3``,
    ``contact`` and ``camera`` (:class:`~visforce_sim.lugre.LuGreParams`,
    :class:`~visforce_sim.sensors.JR3Params`, :class:`ContactParams`,
    :class:`~visforce_models.camera.CameraParams`). ``params()`` gives them as ROS
    parameters, nested ones dotted (``jr3.noise_enabled``).

    ``payload_kg`` adds its mass to the plant only: the MJCF that controllers build their
    models from is unchanged. It sits between the JR3 and the wall, so the sensor feels its
    inertia, as a tool's.
    """

    def validate(self) -> None:
        """Raise ValueError naming the first malformed or out-of-range key (dotted)."""
        for p in self.SPEC:  # the table's types
            p.coerce(getattr(self, p.name))
        self.check_ranges()
        if self.dt / self.n_substeps > 0.002:
            raise ValueError(
                f"dt / n_substeps = {self.dt / self.n_substeps:g} s: the contact (solref 4 ms) "
                "needs a physics timestep <= 0.002 s"
            )
        if not all(x > 0 for x in self.tau_limit):
            raise ValueError(f"tau_limit entries must be in (0, 100] N m, got {self.tau_limit!r}")
        if not self.wall_span[0] < self.wall_span[1]:
            raise ValueError(f"wall_span must be (min, max) with min < max: {self.wall_span!r}")
        self.lugre.validate("lugre")
        self.jr3.validate("jr3", dt=self.dt)
        self.contact.validate("contact")
        self.camera.validate("camera")

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> StationConfig:
        """Build from a (nested) mapping, e.g. ROS parameters or YAML.

        Sub-sections ``lugre``, ``jr3``, ``contact``, ``camera`` are mappings, or use dotted
        keys as ROS parameter names do (``{"jr3.noise_enabled": False}``). Lists become
        tuples. Unknown keys, wrong types and out-of-range values raise ValueError naming the
        key (dotted, e.g. ``jr3.force_noise_std``).
        """
        cfg = _from_dict(cls, _nest(d), "")
        cfg.validate()
        return cfg

    def to_dict(self) -> dict[str, Any]:
        """Nested plain dict (tuples as lists), the inverse of :meth:`from_dict`."""
        return config_to_dict(self)


def config_to_dict(v: Any) -> Any:
    """A config dataclass as a nested plain dict (tuples as lists)."""
    if dataclasses.is_dataclass(v):
        return {f.name: config_to_dict(getattr(v, f.name)) for f in dataclasses.fields(v)}
    if isinstance(v, tuple):
        return list(v)
    return v


def _nest(d: Any) -> Any:
    """{"a.b": 1, "c": 2} -> {"a": {"b": 1}, "c": 2}; rejects a key given twice."""
    if not isinstance(d, Mapping):
        return d
    out: dict[str, Any] = {}
    for key, value in d.items():
        head, _, rest = str(key).partition(".")
        if rest:
            sub = out.setdefault(head, {})
            if not isinstance(sub, dict):
                raise ValueError(f"{key!r}: {head!r} is both a value and a section")
            if rest in sub:
                raise ValueError(f"key {key!r} given twice")
            sub[rest] = value
        else:
            if key in out:
                raise ValueError(f"key {key!r} given twice")
            out[key] = dict(value) if isinstance(value, Mapping) else value
    for key, value in out.items():
        if isinstance(value, dict):
            out[key] = _nest(value)
    return out


def _from_dict(cls: type, d: Mapping[str, Any], prefix: str) -> Any:
    where = prefix or "StationConfig"
    if not isinstance(d, Mapping):
        raise ValueError(f"{where}: expected a mapping of keys, got {type(d).__name__}")
    defaults = cls()
    names = [f.name for f in dataclasses.fields(cls)]
    kwargs: dict[str, Any] = {}
    for key, value in d.items():
        name = f"{prefix}.{key}" if prefix else str(key)
        if key not in names:
            raise ValueError(f"unknown key {name!r} (known in {where}: {', '.join(names)})")
        default = getattr(defaults, key)
        kwargs[key] = _coerce(name, value, default)
    return cls(**kwargs)


def _coerce(name: str, value: Any, default: Any) -> Any:
    if dataclasses.is_dataclass(default):
        return _from_dict(type(default), value, name)
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ValueError(f"{name} must be a bool (true/false), got {value!r}")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int | float) or value != int(value):
            raise ValueError(f"{name} must be an integer, got {value!r}")
        return int(value)
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"{name} must be a number, got {value!r}")
        return float(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ValueError(f"{name} must be a string, got {value!r}")
        return value
    if isinstance(default, tuple):
        if isinstance(value, str | bytes) or not isinstance(value, Sequence | np.ndarray):
            raise ValueError(f"{name} must be a list of {len(default)} numbers, got {value!r}")
        vals = list(value)
        if len(vals) != len(default):
            raise ValueError(f"{name} must have {len(default)} entries, got {len(vals)}: {vals!r}")
        out = []
        for x in vals:
            if isinstance(x, bool) or not isinstance(x, int | float | np.floating | np.integer):
                raise ValueError(f"{name} entries must be numbers, got {vals!r}")
            out.append(float(x))
        return tuple(out)
    raise ValueError(f"{name}: unsupported parameter type {type(default).__name__}")


@dataclass(frozen=True)
class Wall:
    """The steel wall in the base frame (see module doc).

    Attributes:
        x_w: [m] n . x_b of the tip CENTRE on the contact line (image line v = v_px).
        normal: (2,) unit normal n into free space (free: n . x_b > x_w).
        tangent: (2,) unit tangent t, the direction of increasing image u.
        r_tip: [m] tip sphere radius; the wall face is at n . x_b = x_w - r_tip.
        v_px: [px] the image line of the contact line.
        span: [m] (min, max) of t . x_b along the wall.
    """

    x_w: float
    normal: np.ndarray
    tangent: np.ndarray
    r_tip: float
    v_px: float
    span: tuple[float, float]

    def gap(self, x_b: np.ndarray) -> float:
        """[m] n . x_b - x_w: distance of a tip centre from the contact line (< 0: inside)."""
        return float(self.normal @ np.asarray(x_b, float)[:2] - self.x_w)


@dataclass
class GroundTruth:
    """The simulator's truth at ``time`` (for tests and reports; never for controllers).

    Attributes:
        time: [s] sim time; k: step index.
        q, q_dot: [rad], [rad/s] (2,) true joint positions and velocities.
        tip: [m] (3,) tip centre in the base frame.
        marker_pixel: [px] (2,) eq. (7) projection of the true marker position.
        in_contact: the tip geometrically touches the wall (MuJoCo contact exists).
        normal_force: [N] normal force the wall exerts on the tip (>= 0).
        tangential_force: [N] magnitude of the tangential force on the tip (Coulomb +
            viscous b_t).
        penetration: [m] tip penetration into the wall (>= 0).
        contact_force: [N] (3,) total force of the wall on the tip (Coulomb + normal +
            viscous), base frame.
        lugre_z: [rad] (2,) LuGre bristle states; lugre_friction: [N m] (2,) F of eq. (29).
        tau_applied: [N m] (2,) torque applied after saturation; saturated: (2,) bool.
        wrench_true: (6,) noise-free, bias-free JR3 force and torque (sensor frame).
    """

    time: float
    k: int
    q: np.ndarray
    q_dot: np.ndarray
    tip: np.ndarray
    marker_pixel: np.ndarray
    in_contact: bool
    normal_force: float
    tangential_force: float
    penetration: float
    contact_force: np.ndarray
    lugre_z: np.ndarray
    lugre_friction: np.ndarray
    tau_applied: np.ndarray
    saturated: np.ndarray
    wrench_true: np.ndarray


class Station:
    """MuJoCo world of the station plus its plant effects and sensors (see module doc).

    Args:
        cfg: configuration (defaults if None); validated.
        seed: seed of the numpy Generator for the JR3 bias and noise.

    Attributes:
        joint_names: ("joint1", "joint2").
        model, data: the MuJoCo model (camera and wall poses applied) and live data. Treat
            ``data`` as read-only; use :meth:`render_qpos` to hand the state to a renderer.
        camera: :class:`visforce_sim.camera.CameraModel` (eq. 7 and the pinhole camera).
        wall: :class:`Wall`.
        k: number of steps since reset.
    """

    joint_names: tuple[str, str] = JOINT_NAMES

    def __init__(self, cfg: StationConfig | None = None, seed: int = 0) -> None:
        cfg = cfg if cfg is not None else StationConfig()
        cfg.validate()
        self.cfg = cfg
        path = cfg.model_path or str(model_path())
        try:
            m = mujoco.MjModel.from_xml_path(str(path))
        except ValueError as e:
            raise ValueError(f"model_path: cannot load {path!r}: {e}") from e
        self.model = m
        self._check_model(m, path)
        m.opt.timestep = cfg.dt / cfg.n_substeps
        if cfg.payload_kg > 0.0:
            self._add_payload(m, cfg.payload_kg)
        self.data = mujoco.MjData(m)
        self._scratch = mujoco.MjData(m)
        self._tip_site = m.site(TIP_SITE).id
        self._marker_site = m.site(MARKER_SITE).id
        self._jr3_site = m.site(JR3_SITE).id
        self._tip_geom = m.geom(TIP_GEOM).id
        self._wall_geom = m.geom(WALL_GEOM).id
        self._wall_visual_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "wall_visual")

        # Base frame and marker plane, from the kinematics at q = 0.
        s = self._scratch
        mujoco.mj_kinematics(m, s)
        b = m.body(BASE_BODY).id
        self.p_wb = s.xpos[b].copy()
        self.R_wb = s.xmat[b].reshape(3, 3).copy()
        marker_b = self.R_wb.T @ (s.site_xpos[self._marker_site] - self.p_wb)
        tip_b = self.R_wb.T @ (s.site_xpos[self._tip_site] - self.p_wb)
        self.camera = CameraModel(cfg.camera, self.R_wb, self.p_wb, float(marker_b[2]))
        self.camera.apply_to_model(m, CAMERA_NAME)
        self.wall = self._place_wall(m, float(tip_b[2]))
        pair = [
            i
            for i in range(m.npair)
            if {m.pair_geom1[i], m.pair_geom2[i]} == {self._tip_geom, self._wall_geom}
        ]
        if cfg.contact.coulomb == "applied":  # frictionless contact; the station adds mu lambda_n
            m.pair_dim[pair[0]] = 1
            self._mu = float(cfg.contact.mu)
        else:
            m.pair_friction[pair[0], :2] = cfg.contact.mu
            self._mu = 0.0
        self._v_slip = float(cfg.contact.v_slip)
        self._cf = np.zeros(6)
        m.actuator_ctrlrange[:] = np.column_stack([-np.array(cfg.tau_limit), cfg.tau_limit])

        self.lugre = LuGre(cfg.lugre)
        self.encoders = Encoders(cfg.encoder_counts_per_rev)
        self.jr3 = JR3(cfg.jr3, cfg.dt)
        self._lim = (float(cfg.tau_limit[0]), float(cfg.tau_limit[1]))
        self._tau_applied = np.zeros(2)
        self._saturated = np.zeros(2, dtype=bool)
        self._jacp = np.zeros((3, m.nv))
        self._jt = np.zeros(m.nv)
        self._tangent_w = self.R_wb @ np.array([self.wall.tangent[0], self.wall.tangent[1], 0.0])
        self._normal3 = np.array([self.wall.normal[0], self.wall.normal[1], 0.0])
        self._f_t = 0.0  # [N] tangential force applied on the tip along t (viscous and
        # applied Coulomb), last step
        self._b_t = cfg.contact.b_t if cfg.contact.viscous_enabled else 0.0
        self._h = cfg.dt / cfg.n_substeps
        self._seed = int(seed)
        self.k = 0
        self.reset(seed)

    # ------------------------------------------------------------------ construction helpers
    @staticmethod
    def _check_model(m: mujoco.MjModel, path: str) -> None:
        if m.nq != 2 or m.nv != 2 or m.nu != 2:
            raise ValueError(f"model_path: {path!r} must have 2 joints and 2 actuators")
        for i, name in enumerate(JOINT_NAMES):
            if m.joint(i).name != name:
                raise ValueError(f"model_path: joint {i} of {path!r} must be named {name!r}")
        for kind, names in (
            ("site", (TIP_SITE, MARKER_SITE, JR3_SITE)),
            ("geom", (TIP_GEOM, WALL_GEOM)),
            ("camera", (CAMERA_NAME,)),
        ):
            for name in names:
                try:
                    getattr(m, kind)(name)
                except KeyError as e:
                    raise ValueError(f"model_path: {path!r} has no {kind} {name!r}") from e
        if m.nsensordata != 6 or m.sensor_adr[1] != 3:
            raise ValueError(f"model_path: {path!r} must have a force then a torque sensor")

    @staticmethod
    def _add_payload(m: mujoco.MjModel, mass: float) -> None:
        """A point mass at the tip site, lumped into the tip's body (mass, COM, inertia)."""
        b = int(m.site_bodyid[m.site(TIP_SITE).id])
        m0, c0 = float(m.body_mass[b]), m.body_ipos[b].copy()
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, m.body_iquat[b])
        R = R.reshape(3, 3)
        I0 = R @ np.diag(m.body_inertia[b]) @ R.T  # about c0, body axes
        p = m.site_pos[m.site(TIP_SITE).id].copy()
        c = (m0 * c0 + mass * p) / (m0 + mass)

        def shift(mm: float, r: np.ndarray) -> np.ndarray:  # parallel axis: mm (|r|^2 I - r r^T)
            return mm * (float(r @ r) * np.eye(3) - np.outer(r, r))

        inertia = I0 + shift(m0, c0 - c) + shift(mass, p - c)
        w, V = np.linalg.eigh(inertia)
        if np.linalg.det(V) < 0:
            V[:, 0] = -V[:, 0]
        q = np.zeros(4)
        mujoco.mju_mat2Quat(q, V.ravel())
        m.body_mass[b] = m0 + mass
        m.body_ipos[b] = c
        m.body_inertia[b] = w
        m.body_iquat[b] = q
        mujoco.mj_setConst(m, mujoco.MjData(m))

    def _place_wall(self, m: mujoco.MjModel, tip_z_b: float) -> Wall:
        """Compute the wall from eq. (7) and the image line; write its pose into the model."""
        p = self.cfg.camera
        c, s = math.cos(p.theta), math.sin(p.theta)
        sg = math.copysign(1.0, p.alpha_h)
        normal = -sg * np.array([s, c])  # -grad v / |grad v|: towards smaller v
        tangent = sg * np.array([c, -s])  # grad u direction along the line
        beta_v = float(p.beta_s[1])
        x_w = (beta_v - self.cfg.wall_v_px) / abs(p.alpha_h)
        r_tip = float(m.geom_size[self._tip_geom, 0])
        lo, hi = self.cfg.wall_span
        ex = self.R_wb @ np.array([normal[0], normal[1], 0.0])
        ez = np.array([0.0, 0.0, 1.0])
        ey = np.cross(ez, ex)
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, np.column_stack([ex, ey, ez]).ravel())
        # the collision box and the slab the camera sees: the same face, their own thickness
        for g in (self._wall_geom, self._wall_visual_geom):
            if g < 0:
                continue
            half = m.geom_size[g].copy()  # (thickness/2 along n, length/2 along t, height/2)
            half[1] = 0.5 * (hi - lo)
            centre_b2 = normal * (x_w - r_tip - half[0]) + tangent * (0.5 * (lo + hi))
            # keep the MJCF's vertical placement of the box relative to the tip plane
            z_off_w = float(m.geom_pos[g, 2]) - float((self.R_wb @ np.array([0, 0, tip_z_b]))[2])
            centre_w = self.p_wb + self.R_wb @ np.array([centre_b2[0], centre_b2[1], tip_z_b])
            centre_w[2] += z_off_w
            m.geom_pos[g] = centre_w
            m.geom_quat[g] = quat
            m.geom_size[g] = half
            m.geom_rbound[g] = float(np.linalg.norm(half))
            m.geom_aabb[g] = np.concatenate([np.zeros(3), half])
        return Wall(
            x_w=float(x_w),
            normal=normal,
            tangent=tangent,
            r_tip=r_tip,
            v_px=float(self.cfg.wall_v_px),
            span=(float(lo), float(hi)),
        )

    # ------------------------------------------------------------------ simulation
    @property
    def time(self) -> float:
        """[s] sim time, k dt since the last reset (computed, so it never drifts; MuJoCo's
        ``data.time`` accumulates rounding: 100 steps give 0.10000000000000007)."""
        return self.k * self.cfg.dt

    def reset(self, seed: int | None = None, q0=None, qd0=None) -> None:
        """Restart at t = 0: joints at q0 / qd0 (default cfg.initial_q / initial_qd), relaxed
        LuGre bristles, a new JR3 bias from ``seed`` (default: the last seed used, so
        ``reset()`` replays the same noise)."""
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
                raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
            self._seed = int(seed)
        q0 = self._vec2("q0", self.cfg.initial_q if q0 is None else q0)
        qd0 = self._vec2("qd0", self.cfg.initial_qd if qd0 is None else qd0)
        lo, hi = self.model.jnt_range[:, 0], self.model.jnt_range[:, 1]
        if np.any(q0 < lo) or np.any(q0 > hi):
            raise ValueError(
                f"q0 {q0.tolist()} outside the joint ranges {self.model.jnt_range.tolist()}"
            )
        m, d = self.model, self.data
        self.rng = np.random.default_rng(self._seed)
        mujoco.mj_resetData(m, d)
        # views of MjData's fixed buffers (each attribute access builds a new view)
        self._qpos, self._qvel, self._ctrl = d.qpos, d.qvel, d.ctrl
        self._qfa, self._sensordata = d.qfrc_applied, d.sensordata
        d.qpos[:] = q0
        d.qvel[:] = qd0
        mujoco.mj_forward(m, d)
        self.lugre.reset()
        self.encoders.reset(d.qpos)
        self.jr3.reset(self.rng)
        self.jr3.measure(d.sensordata)
        self._tau_applied[:] = 0.0
        self._saturated[:] = False
        self._f_t = 0.0
        self.k = 0

    @staticmethod
    def _vec2(name: str, v) -> np.ndarray:
        try:
            a = np.array(v, dtype=float)
        except (TypeError, ValueError) as e:
            raise ValueError(f"{name} must be 2 finite numbers, got {v!r}") from e
        if a.shape != (2,) or not (math.isfinite(a[0]) and math.isfinite(a[1])):
            raise ValueError(f"{name} must be 2 finite numbers, got {v!r}")
        return a

    def step(self, tau: np.ndarray) -> None:
        """Advance one control period with joint torques ``tau`` [N m] (2,).

        Saturates tau per joint at ``tau_limit`` (see ``ground_truth().saturated``), applies
        LuGre friction (eq. 29) and the viscous contact friction, and integrates.

        Raises:
            ValueError: tau is not 2 finite numbers (the watchdog should have caught it).
        """
        a = np.asarray(tau, dtype=float)
        if a.shape != (2,) or not (math.isfinite(a[0]) and math.isfinite(a[1])):
            raise ValueError(f"tau must be 2 finite joint torques [N m], got {tau!r}")
        # 2-vectors: scalar arithmetic (the same IEEE operations a ufunc does, a tenth of the
        # cost), and MuJoCo's arrays through views bound once at reset
        m, d = self.model, self.data
        qvel, ctrl, qfa = self._qvel, self._ctrl, self._qfa
        x0, x1 = float(a[0]), float(a[1])
        l0, l1 = self._lim
        t0 = min(max(x0, -l0), l0)
        t1 = min(max(x1, -l1), l1)
        ta, sat = self._tau_applied, self._saturated
        ta[0], ta[1] = t0, t1
        sat[0], sat[1] = t0 != x0, t1 != x1
        h, b_t = self._h, self._b_t
        for _ in range(self.cfg.n_substeps):
            F = self.lugre.step(qvel, h)
            f0, f1 = -float(F[0]), -float(F[1])
            if (b_t > 0.0 or self._mu > 0.0) and d.ncon > 0:
                # -J^T B_t J q_dot, B_t = b_t t t^T: J^T t (b_t t . J q_dot), eq. (1); and
                # the regularised Coulomb force -mu lambda_n tanh(v_t / v_slip) along t
                mujoco.mj_jacSite(m, d, self._jacp, None, self._tip_site)
                np.dot(self._tangent_w, self._jacp, out=self._jt)
                j0, j1 = float(self._jt[0]), float(self._jt[1])
                xd_t = float(self._jt @ qvel)  # BLAS dot: a scalar sum differs in the last bit
                f_t = -b_t * xd_t
                if self._mu > 0.0:
                    mujoco.mj_contactForce(m, d, 0, self._cf)
                    f_t -= self._mu * float(self._cf[0]) * math.tanh(xd_t / self._v_slip)
                self._f_t = f_t
                f0 += f_t * j0
                f1 += f_t * j1
            else:
                self._f_t = 0.0
            ctrl[0], ctrl[1] = t0, t1
            qfa[0], qfa[1] = f0, f1
            mujoco.mj_step2(m, d)
            mujoco.mj_forward(m, d)
        self.k += 1
        self.encoders.update(self._qpos, self.cfg.dt)
        self.jr3.measure(self._sensordata)

    # ------------------------------------------------------------------ outputs
    def joint_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q_dot, effort): encoder positions [rad], encoder-differenced velocity [rad/s]
        (backward difference over the control period, unfiltered), applied torque [N m]."""
        return (
            self.encoders.q.copy(),
            self.encoders.q_dot.copy(),
            self._tau_applied.copy(),
        )

    def wrench(self) -> tuple[np.ndarray, np.ndarray]:
        """JR3 reading (force [N] (3,), torque [N m] (3,)) in the sensor frame.

        Convention (MuJoCo force/torque sensors): the wrench link 2 exerts on the probe,
        about the sensor origin. Pushing on the wall with force F_push (on the wall) reads
        about +F_push once the bias is removed; zero the sensor before contact.
        """
        w = self.jr3.wrench
        return w[:3].copy(), w[3:].copy()

    def sensor_rotation(self) -> np.ndarray:
        """(3, 3) rotation of the JR3 sensor frame in the base frame (true, at ``time``)."""
        R_ws = self.data.site_xmat[self._jr3_site].reshape(3, 3)
        return self.R_wb.T @ R_ws

    def instabilities(self) -> dict[str, int]:
        """How often MuJoCo found this plant's state non-finite or unbounded (bad qpos, qvel
        or qacc) and reset it, since the model was made: {warning name: count}, empty when
        never. A reset is silent in the state (the arm jumps back), so a run that reports
        one did not simulate its whole task."""
        warn = self.data.warning
        out = {}
        for w in (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
                  mujoco.mjtWarning.mjWARN_BADQACC):  # fmt: skip
            n = int(warn[int(w)].number)
            if n:
                out[w.name] = n
        return out

    def render_qpos(self) -> np.ndarray:
        """Copy of qpos, for a :class:`CameraRenderer` in another thread."""
        return self.data.qpos.copy()

    def ground_truth(self) -> GroundTruth:
        """The true state at ``time`` (see :class:`GroundTruth`)."""
        m, d = self.model, self.data
        tip_b = self.R_wb.T @ (d.site_xpos[self._tip_site] - self.p_wb)
        marker_b = self.R_wb.T @ (d.site_xpos[self._marker_site] - self.p_wb)
        in_contact = d.ncon > 0
        fn = ft = pen = 0.0
        f_tip_w = np.zeros(3)
        if in_contact:
            con = d.contact[0]
            cf = np.zeros(6)
            mujoco.mj_contactForce(m, d, 0, cf)
            frame = con.frame.reshape(3, 3)  # rows: normal (geom[0] -> geom[1]), tangents
            f_on_2 = frame.T @ cf[:3]  # force geom[0] exerts on geom[1], world
            f_tip_w = -f_on_2 if con.geom[0] == self._tip_geom else f_on_2
            fn = float(cf[0])
            pen = max(0.0, -float(con.dist))
        f_tip_w = f_tip_w + self._f_t * self._tangent_w
        f_tip_b = self.R_wb.T @ f_tip_w
        n3 = self._normal3
        if in_contact:
            r = f_tip_b - (f_tip_b @ n3) * n3
            ft = math.sqrt(float(r @ r))  # np.linalg.norm's own formula, without its checks
        return GroundTruth(
            time=self.time,
            k=self.k,
            q=d.qpos.copy(),
            q_dot=d.qvel.copy(),
            tip=tip_b,
            marker_pixel=self.camera.project(marker_b[:2]),
            in_contact=bool(in_contact),
            normal_force=fn,
            tangential_force=ft,
            penetration=pen,
            contact_force=f_tip_b,
            lugre_z=self.lugre.z.copy(),
            lugre_friction=self.lugre.friction.copy(),
            tau_applied=self._tau_applied.copy(),
            saturated=self._saturated.copy(),
            wrench_true=d.sensordata[:6].copy(),
        )

    # ------------------------------------------------------------------ kinematics helpers
    def _kin(self, q) -> mujoco.MjData:
        s = self._scratch
        s.qpos[:] = self._vec2("q", q)
        mujoco.mj_kinematics(self.model, s)
        mujoco.mj_comPos(self.model, s)
        return s

    def tip_position(self, q) -> np.ndarray:
        """[m] (3,) tip centre in the base frame at joint positions q (MuJoCo kinematics)."""
        s = self._kin(q)
        return self.R_wb.T @ (s.site_xpos[self._tip_site] - self.p_wb)

    def tip_jacobian(self, q) -> np.ndarray:
        """(2, 2) base-frame planar Jacobian J(q) of the tip, x_b_dot = J q_dot (eq. 6)."""
        s = self._kin(q)
        jacp = np.zeros((3, self.model.nv))
        mujoco.mj_jacSite(self.model, s, jacp, None, self._tip_site)
        return (self.R_wb.T @ jacp)[:2].copy()

    def marker_pixel(self, q) -> np.ndarray:
        """[px] (2,) eq. (7) pixel of the marker at joint positions q."""
        s = self._kin(q)
        mb = self.R_wb.T @ (s.site_xpos[self._marker_site] - self.p_wb)
        return self.camera.project(mb[:2])
