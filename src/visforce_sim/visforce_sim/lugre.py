"""LuGre dynamic joint friction, eq. (29) of Dean-Leon et al. (section IX), per joint.

    F     = sigma0 z + sigma1 z_dot + sigma2 q_dot
    z_dot = q_dot - sigma0 h(q_dot) z
    h     = |q_dot| / (alpha0 + alpha1 exp(-(q_dot / q_dot_s)^2))

with alpha0 = F_c (Coulomb level) and alpha0 + alpha1 = F_s (stiction level). At a constant
velocity v the bristles settle at z_ss = sgn(v) g(v) / sigma0, g(v) = F_c + (F_s - F_c)
exp(-(v/v_s)^2), so F_ss = sgn(v) g(v) + sigma2 v (the Stribeck curve). Below breakaway the
bristles behave as a spring: F ~ sigma0 (q - q_0).

Integration. For a step of length dt the velocity is held (it comes from the physics state at
the start of the step), so the z equation is linear, z_dot = q_dot - a z with
a = sigma0 h(q_dot), and is integrated EXACTLY:
z(t + dt) = z_ss + (z - z_ss) exp(-a dt), z_ss = q_dot / a (z(t + dt) = z + q_dot dt if a = 0).
This is unconditionally stable (sigma0 |v| dt / F_c reaches 100s for realistic sigma0; explicit
Euler would blow up). The friction is then evaluated at the end of the step, with z_dot taken
from the ODE there: F = sigma0 z(t + dt) + sigma1 (q_dot - a z(t + dt)) + sigma2 q_dot.

Defaults (plausible for the paper's Yaskawa direct drives, no gearbox; per joint 1, 2):
sigma0 = 200 N m/rad bristle stiffness (pre-sliding up to about F_s / sigma0 = 1.75 / 0.6 mrad),
sigma1 = 4.0 / 1.0 N m s/rad micro-damping, sigma2 = 0.15 / 0.05 N m s/rad viscous,
F_c = 0.25 / 0.08 N m, F_s = 0.35 / 0.12 N m, q_dot_s = 0.02 rad/s Stribeck velocity.
With the arm's inertias (joint 1: 0.67 to 1.1 kg m^2, joint 2: 0.066 kg m^2) the bristle mode
is 2 to 9 Hz, omega dt < 0.06 at 1 ms: numerically stable. sigma1 sets its damping ratio,
zeta = (sigma1 + sigma2) / (2 sqrt(sigma0 I)): 4.0 / 1.0 give zeta of about 0.15 on both
joints. (sigma1 = 0.5 gives zeta of about 0.02 on joint 1: the open-loop arm then rings for
seconds and ratchets forward under a constant torque below breakaway.)

Nothing here imports rclpy.
"""

from __future__ import annotations

import math

import numpy as np

from visforce_runtime.spec import P, specified

#: Per-joint LuGre parameters (eq. 29); every array has one entry per joint (1, 2)
LUGRE_SPEC = (
    P("enabled", True, "LuGre dynamic friction at both joints, eq. (29) (false: none at all)"),
    P(
        "sigma0",
        (200.0, 200.0),
        "bristle stiffness sigma_0 (> 0)",
        0.0,
        1e6,
        length=2,
        unit="N m/rad",
    ),
    P("sigma1", (4.0, 1.0), "bristle damping sigma_1", 0.0, 1e4, length=2, unit="N m s/rad"),
    P("sigma2", (0.15, 0.05), "viscous friction sigma_2", 0.0, 1e3, length=2, unit="N m s/rad"),
    P("Fc", (0.25, 0.08), "Coulomb friction alpha_0 (> 0)", 0.0, 100.0, length=2, unit="N m"),
    P("Fs", (0.35, 0.12), "stiction alpha_0 + alpha_1 (>= Fc)", 0.0, 100.0, length=2, unit="N m"),
    P("qd_s", (0.02, 0.02), "Stribeck velocity q_dot_s (> 0)", 0.0, 100.0, length=2, unit="rad/s"),
)


@specified(LUGRE_SPEC)
class LuGreParams:
    """Per-joint LuGre parameters (eq. 29): the fields, defaults, ranges and units are
    :data:`LUGRE_SPEC`."""

    def validate(self, prefix: str = "lugre", n: int = 2) -> None:
        """Raise ValueError naming the first field that is malformed or out of range."""
        for p in self.SPEC:  # the table's types
            p.renamed(f"{prefix}.{p.name}").coerce(getattr(self, p.name))
        for key, strict in (
            ("sigma0", True),
            ("sigma1", False),
            ("sigma2", False),
            ("Fc", True),
            ("Fs", True),
            ("qd_s", True),
        ):
            v = getattr(self, key)
            if len(v) != n:
                raise ValueError(f"{prefix}.{key} must have {n} entries, got {v!r}")
            for x in v:
                ok = math.isfinite(x) and (x > 0.0 if strict else x >= 0.0)
                if not ok:
                    rel = ">" if strict else ">="
                    raise ValueError(f"{prefix}.{key} entries must be finite and {rel} 0: {v!r}")
        if n == 2:  # the table's bounds, for the station's two joints
            self.check_ranges(f"{prefix}.")
        for i in range(n):
            if self.Fs[i] < self.Fc[i]:
                raise ValueError(
                    f"{prefix}.Fs must be >= {prefix}.Fc per joint: Fs={self.Fs!r}, Fc={self.Fc!r}"
                )


class LuGre:
    """Stateful LuGre friction for n joints, integrated exactly per step (see module doc).

    Attributes:
        z: [rad] (n,) bristle states.
        z_dot: [rad/s] (n,) bristle rates at the end of the last step.
        friction: [N m] (n,) friction torques F of the last step (to be SUBTRACTED from the
            joint torques).
    """

    def __init__(self, params: LuGreParams | None = None, n: int = 2) -> None:
        self.params = params if params is not None else LuGreParams()
        self.params.validate(n=n)
        self.n = n
        p = self.params
        self._s0 = [float(x) for x in p.sigma0]
        self._s1 = [float(x) for x in p.sigma1]
        self._s2 = [float(x) for x in p.sigma2]
        self._a0 = [float(x) for x in p.Fc]
        self._a1 = [float(fs - fc) for fs, fc in zip(p.Fs, p.Fc, strict=True)]
        self._vs = [float(x) for x in p.qd_s]
        self.z = np.zeros(n)
        self.z_dot = np.zeros(n)
        self.friction = np.zeros(n)

    @property
    def enabled(self) -> bool:
        """Whether friction is applied at all."""
        return self.params.enabled

    def reset(self, z0: np.ndarray | None = None) -> None:
        """Set the bristle states (default: relaxed, z = 0) and clear F."""
        self.z[:] = 0.0 if z0 is None else np.asarray(z0, float)
        self.z_dot[:] = 0.0
        self.friction[:] = 0.0

    def g(self, i: int, v: float) -> float:
        """[N m] alpha0 + alpha1 exp(-(v / v_s)^2) of joint i (eq. 29 denominator)."""
        r = v / self._vs[i]
        return self._a0[i] + self._a1[i] * math.exp(-r * r)

    def step(self, q_dot: np.ndarray, dt: float) -> np.ndarray:
        """Advance z over dt at the held velocity q_dot; return F (n,) at the end of the step.

        The returned array is this object's ``friction`` buffer (overwritten next step).
        """
        if not self.params.enabled:
            return self.friction
        z, zd, F = self.z, self.z_dot, self.friction
        for i in range(self.n):
            v = float(q_dot[i])
            s0 = self._s0[i]
            a = s0 * abs(v) / self.g(i, v)  # sigma0 h(q_dot)
            zi = float(z[i])
            if a > 0.0:
                z_ss = v / a
                zi = z_ss + (zi - z_ss) * math.exp(-a * dt)
            else:
                zi = zi + v * dt
            zdi = v - a * zi
            z[i] = zi
            zd[i] = zdi
            F[i] = s0 * zi + self._s1[i] * zdi + self._s2[i] * v  # eq. (29)
        return F

    def steady_state(self, v: np.ndarray) -> np.ndarray:
        """[N m] steady-state friction at constant velocities v (n,): sgn(v) g(v) + sigma2 v."""
        v = np.asarray(v, float)
        out = np.zeros(self.n)
        for i in range(self.n):
            vi = float(v[i])
            sign = (vi > 0) - (vi < 0)
            out[i] = sign * self.g(i, vi) + self._s2[i] * vi
        return out
