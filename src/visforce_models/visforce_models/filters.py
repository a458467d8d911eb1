"""Filters the plant and the controller share.

:class:`Butterworth2` is the 2nd-order Butterworth low-pass of Dean-Leon et al., section X
("Euler difference then a 2nd-order Butterworth" on the encoders), and of the JR3's DSP. The
controller filters its velocity estimate with it; the simulated JR3 its wrench. Nothing here
imports rclpy or a simulator.
"""

from __future__ import annotations

import numpy as np


class Butterworth2:
    """2nd-order Butterworth low-pass on a vector signal, one sample at a time (DF-II-T).

    Coefficients come from ``scipy.signal.butter(2, cutoff, fs=1/dt)``; the state starts at the
    steady state of the first sample, so a constant input passes through unchanged.
    """

    def __init__(self, cutoff_hz: float, dt: float, n: int) -> None:
        from scipy.signal import butter

        b, a = butter(2, cutoff_hz, btype="low", fs=1.0 / dt)
        self.b0, self.b1, self.b2 = (float(x / a[0]) for x in b)
        self.a1, self.a2 = float(a[1] / a[0]), float(a[2] / a[0])
        self._s1 = np.zeros(n)
        self._s2 = np.zeros(n)
        self._tmp = np.zeros(n)
        self._started = False

    def reset(self) -> None:
        """Forget the state; the next sample initialises it."""
        self._started = False

    def __call__(self, x: np.ndarray, out: np.ndarray) -> np.ndarray:
        """Filter one sample x (n,) into out (n,); returns out."""
        if not self._started:
            # steady state for constant input x: y = x
            self._s2[:] = x
            self._s2 *= self.b2 - self.a2
            np.multiply(x, self.b1 - self.a1, out=self._s1)
            self._s1 += self._s2
            self._started = True
        # y = b0 x + s1 ; s1 = b1 x - a1 y + s2 ; s2 = b2 x - a2 y
        np.multiply(x, self.b0, out=self._tmp)
        self._tmp += self._s1
        np.multiply(x, self.b1, out=self._s1)
        self._s1 += self._s2
        self._s1 -= self.a1 * self._tmp
        np.multiply(x, self.b2, out=self._s2)
        self._s2 -= self.a2 * self._tmp
        out[:] = self._tmp
        return out
