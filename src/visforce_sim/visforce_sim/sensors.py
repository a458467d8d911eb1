"""Sensor models of the station: quadrature encoders and the JR3 wrench sensor.

Encoders (section X: "2048 pulse encoders", read by a Sensoray 626 quadrature interface):
2048 lines x 4 edges = 8192 counts/rev, so q_meas = round(q / Delta) Delta with
Delta = 2 pi / 8192 = 0.767 mrad. A real drive gives no velocity; the simulator reports the
backward difference of successive encoder readings over the control period (a multiple of
Delta / dt = 0.767 rad/s at 1 kHz) and leaves filtering to the controller (the paper: Euler
difference then a 2nd-order Butterworth at 20 Hz).

JR3 67M25A-140-200N12 (six-axis, 67 mm, rated 200 N / 12 N m): the reading is the MuJoCo
``force`` / ``torque`` sensors at the sensor site (the wrench link 2 exerts on the probe, in the
sensor frame, which turns with link 2), plus
  - a constant bias per axis, uniform in +-1 N (forces) and +-0.05 N m (torques), drawn at
    reset (a JR3 is zeroed before contact, as in practice),
  - white Gaussian noise, sigma 0.05 N per force axis and 0.0025 N m per torque axis,
  - saturation at +-200 N and +-12 N m (the sensor's rated range),
  - optionally a 2nd-order Butterworth low-pass (the JR3 DSP's filters), cutoff in Hz,
    per-sample, direct-form II transposed, started at steady state on the first sample.
Order: true + bias + noise -> saturation -> filter. Every effect can be switched off.
Randomness comes from the numpy Generator passed in, so a seed fixes the whole sequence.

Nothing here imports rclpy.
"""

from __future__ import annotations

import math

import numpy as np

from visforce_models.filters import Butterworth2
from visforce_runtime.spec import P, specified


class Encoders:
    """Quadrature encoders on n joints with backward-difference velocity.

    Args:
        counts_per_rev: counts per revolution after x4 decoding (8192 = 2048 ppr x 4).
        n: number of joints.
    """

    def __init__(self, counts_per_rev: int = 8192, n: int = 2) -> None:
        if not (isinstance(counts_per_rev, int) and counts_per_rev > 0):
            raise ValueError(
                f"encoder_counts_per_rev must be a positive int, got {counts_per_rev!r}"
            )
        self.counts_per_rev = counts_per_rev
        #: [rad] quantisation step Delta = 2 pi / counts_per_rev
        self.delta = 2.0 * math.pi / counts_per_rev
        self.q = np.zeros(n)
        self.q_dot = np.zeros(n)

    def quantise(self, q: np.ndarray) -> np.ndarray:
        """[rad] round(q / Delta) Delta (new array)."""
        return np.rint(np.asarray(q, float) / self.delta) * self.delta

    def reset(self, q: np.ndarray) -> None:
        """Read the encoders at q, with zero velocity."""
        self.q[:] = self.quantise(q)
        self.q_dot[:] = 0.0

    def update(self, q: np.ndarray, dt: float) -> None:
        """Read the encoders at q; velocity = (q_meas - previous q_meas) / dt."""
        qm, qd, delta = self.q, self.q_dot, self.delta
        for i in range(qm.shape[0]):  # scalar: round() is round-half-even, as np.rint
            prev = float(qm[i])
            now = round(float(q[i]) / delta) * delta
            qm[i] = now
            qd[i] = (now - prev) / dt


#: JR3 67M25A-140-200N12 model parameters (see the module doc)
JR3_SPEC = (
    P("noise_enabled", True, "white Gaussian noise on the JR3 output"),
    P("force_noise_std", 0.05, "noise std per force axis", 0.0, 10.0, unit="N"),
    P("torque_noise_std", 0.0025, "noise std per torque axis", 0.0, 1.0, unit="N m"),
    P("bias_enabled", True, "a constant random bias per axis, drawn at reset"),
    P(
        "force_bias_max",
        1.0,
        "bias uniform in +-force_bias_max per force axis",
        0.0,
        50.0,
        unit="N",
    ),
    P(
        "torque_bias_max",
        0.05,
        "bias uniform in +-torque_bias_max per torque axis",
        0.0,
        5.0,
        unit="N m",
    ),
    P("saturation_enabled", True, "clip the output to the rated range"),
    P("force_limit", 200.0, "rated force range (> 0)", 0.0, 1e4, unit="N"),
    P("torque_limit", 12.0, "rated moment range (> 0)", 0.0, 1e3, unit="N m"),
    P(
        "filter_cutoff_hz",
        0.0,
        "2nd-order Butterworth low-pass cutoff on the output (0: no filter); below the "
        "Nyquist frequency of the control period",
        0.0,
        450.0,
        unit="Hz",
    ),
)


@specified(JR3_SPEC)
class JR3Params:
    """JR3 67M25A-140-200N12 model parameters (see the module doc): the fields, defaults,
    ranges and units are :data:`JR3_SPEC`."""

    def validate(self, prefix: str = "jr3", dt: float = 0.001) -> None:
        """Raise ValueError naming the first field that is malformed or out of range."""
        for p in self.SPEC:  # the table's types
            p.renamed(f"{prefix}.{p.name}").coerce(getattr(self, p.name))
        self.check_ranges(f"{prefix}.")
        for key in ("force_limit", "torque_limit"):
            v = getattr(self, key)
            if not v > 0:
                raise ValueError(f"{prefix}.{key} must be finite and > 0, got {v!r}")
        fc = self.filter_cutoff_hz
        nyquist = 0.5 / dt
        if not fc < nyquist:
            raise ValueError(
                f"{prefix}.filter_cutoff_hz must be in [0, {nyquist:g}) Hz (0 = off), got {fc!r}"
            )


class JR3:
    """The wrench sensor: bias, noise, saturation, optional low-pass (see module doc).

    Attributes:
        bias: (6,) the bias drawn at the last reset (zeros if disabled).
        wrench: (6,) last reading [fx, fy, fz, tx, ty, tz] in the sensor frame.
        saturated: (6,) bool, which axes were clipped at the last reading.
    """

    def __init__(self, params: JR3Params | None = None, dt: float = 0.001) -> None:
        self.params = params if params is not None else JR3Params()
        self.params.validate(dt=dt)
        p = self.params
        self.dt = dt
        self._std = np.array([p.force_noise_std] * 3 + [p.torque_noise_std] * 3)
        self._bias_max = np.array([p.force_bias_max] * 3 + [p.torque_bias_max] * 3)
        self._limit = np.array([p.force_limit] * 3 + [p.torque_limit] * 3)
        self._neg_limit = -self._limit
        self._abs = np.zeros(6)
        self._filter = (
            Butterworth2(p.filter_cutoff_hz, dt, 6) if p.filter_cutoff_hz > 0.0 else None
        )
        self.bias = np.zeros(6)
        self.wrench = np.zeros(6)
        self.saturated = np.zeros(6, dtype=bool)
        self._noise = np.zeros(6)
        self._raw = np.zeros(6)
        self._rng = np.random.default_rng(0)

    def reset(self, rng: np.random.Generator) -> None:
        """Draw a new bias from rng (kept for the noise too) and reset the filter."""
        self._rng = rng
        if self.params.bias_enabled:
            self.bias[:] = rng.uniform(-1.0, 1.0, 6) * self._bias_max
        else:
            self.bias[:] = 0.0
        if self._filter is not None:
            self._filter.reset()
        self.saturated[:] = False

    def measure(self, true_wrench: np.ndarray) -> np.ndarray:
        """One reading from the true (6,) wrench; returns this object's ``wrench`` buffer."""
        raw = self._raw
        np.add(true_wrench, self.bias, out=raw)
        if self.params.noise_enabled:
            self._rng.standard_normal(out=self._noise)
            self._noise *= self._std
            raw += self._noise
        if self.params.saturation_enabled:
            np.greater(np.abs(raw, out=self._abs), self._limit, out=self.saturated)
            np.minimum(raw, self._limit, out=raw)  # np.clip, without its Python wrapper
            np.maximum(raw, self._neg_limit, out=raw)
        if self._filter is not None:
            self._filter(raw, self.wrench)
        else:
            self.wrench[:] = raw
        return self.wrench
