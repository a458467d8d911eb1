"""The regressor y_r of the arm's dynamics, eq. (25) of Dean-Leon et al., from Pinocchio.

``pinocchio.computeJointTorqueRegressor(model, data, q, v, a)`` gives the 2x20 matrix W with
rnea(q, v, a) = H(q) a + C(q, v) v + g(q) = W(q, v, a) pi, for the 10 inertial parameters pi
of each link. For a planar arm most columns are zero or linearly dependent, so we keep the
independent ones: QR with column pivoting on W stacked over random (q, v, a) picks a set of
base columns whose span is the span of all of them; the dependent parameters fold into those
(constant combinations), which is what the adaptive law estimates (theta_b). The model is
built from the same MJCF the sim runs.

The paper's parametrisation (eq. 25, and the passivity argument behind Theorems 1 and 2)
needs the *mixed* Coriolis term,

    y_r(q, q_dot, q_dot_r, q_ddot_r) theta_b = H(q) q_ddot_r + C(q, q_dot) q_dot_r + g(q),

with C from the Christoffel symbols (so that H_dot - 2C is skew-symmetric). Pinocchio's
regressor evaluated at (q, q_dot_r, q_ddot_r) gives C(q, q_dot_r) q_dot_r instead. With
Christoffel symbols, c(a, b) = C(q, a) b is a symmetric bilinear form in (a, b), so the
polarisation identity gives it from three evaluations of W, exactly:

    c(a, b) = [c(a + b, a + b) - c(a - b, a - b)] / 4
    y_r = W(q, 0, q_ddot_r) + [W(q, q_dot + q_dot_r, 0) - W(q, q_dot - q_dot_r, 0)] / 4

(the gravity columns cancel in the difference, and appear once through the first term).
:meth:`BaseRegressor.y_r_reference` is that form as written; :meth:`BaseRegressor.y_r`, on the
1 kHz path, folds the acceleration into the first velocity term, since W is linear in the
acceleration and a symmetric form needs only the difference,

    y_r = [W(q, q_dot + q_dot_r, 4 q_ddot_r) - W(q, q_dot - q_dot_r, 0)] / 4 + W(q, 0, 0),

and skips W(q, 0, 0) when gravity has no torque on the arm (horizontal, as here): two
evaluations into preallocated buffers (``test/visforce_control/test_regressor.py`` checks the
two agree).
Nothing here imports rclpy.
"""

from __future__ import annotations

import numpy as np


class BaseRegressor:
    """Base-parameter regressors of the 2-DOF arm (Pinocchio, built from the station MJCF)."""

    def __init__(self, seed: int = 0, samples: int = 60, tol: float = 1e-8) -> None:
        import pinocchio as pin
        from scipy.linalg import qr

        from visforce_models.model import build_pinocchio_model

        self._pin = pin
        self.model = build_pinocchio_model()
        self.data = self.model.createData()
        rng = np.random.default_rng(seed)
        rows = []
        for _ in range(samples):
            q, v, a = (rng.uniform(-3, 3, self.model.nv) for _ in range(3))
            rows.append(pin.computeJointTorqueRegressor(self.model, self.data, q, v, a).copy())
        W = np.vstack(rows)
        _, r, piv = qr(W, pivoting=True, mode="economic")
        d = np.abs(np.diag(r))
        rank = int((d > tol * d[0]).sum())
        self.columns = np.sort(piv[:rank])  # base columns of the full regressor
        self.p = rank
        nv = self.model.nv
        self._zero = np.zeros(nv)
        self._vp, self._vm, self._a4 = np.zeros(nv), np.zeros(nv), np.zeros(nv)
        self._W = np.zeros((nv, W.shape[1]))
        self._Y = np.zeros((nv, rank))
        # gravity's columns: needed only if gravity has a torque on the joints
        self._gravity = any(
            np.any(pin.computeJointTorqueRegressor(self.model, self.data, q, 0 * q, 0 * q))
            for q in (rng.uniform(-3, 3, nv) for _ in range(5))
        )

    def __call__(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """W_b(q, v, a), 2 x p: W_b theta_b = H(q) a + C(q, v) v + g(q) (Pinocchio's rnea)."""
        W = self._pin.computeJointTorqueRegressor(self.model, self.data, q, v, a)
        return W[:, self.columns]

    def y_r_reference(
        self, q: np.ndarray, q_dot: np.ndarray, q_dot_r: np.ndarray, q_ddot_r: np.ndarray
    ) -> np.ndarray:
        """y_r of eq. (25) by the polarisation identity as written (three evaluations)."""
        q_dot, q_dot_r = np.asarray(q_dot, float), np.asarray(q_dot_r, float)
        return self(q, self._zero, q_ddot_r) + 0.25 * (
            self(q, q_dot + q_dot_r, self._zero) - self(q, q_dot - q_dot_r, self._zero)
        )

    def y_r(self, q: np.ndarray, q_dot, q_dot_r, q_ddot_r) -> np.ndarray:
        """y_r of eq. (25), 2 x p: y_r theta_b = H(q) q_ddot_r + C(q, q_dot) q_dot_r + g(q),
        C from the Christoffel symbols (see the module doc). The result is a buffer that the
        next call overwrites."""
        pin, model, data = self._pin, self.model, self.data
        vp, vm, a4, W = self._vp, self._vm, self._a4, self._W
        for i in range(vp.shape[0]):
            vp[i] = q_dot[i] + q_dot_r[i]
            vm[i] = q_dot[i] - q_dot_r[i]
            a4[i] = 4.0 * q_ddot_r[i]
        np.copyto(W, pin.computeJointTorqueRegressor(model, data, q, vp, a4))
        np.subtract(W, pin.computeJointTorqueRegressor(model, data, q, vm, self._zero), out=W)
        W *= 0.25
        if self._gravity:
            W += pin.computeJointTorqueRegressor(model, data, q, self._zero, self._zero)
        return np.take(W, self.columns, axis=1, out=self._Y)

    def true_parameters(self) -> np.ndarray:
        """The base parameters of the MJCF model itself (for tests): least squares of rnea."""
        pin = self._pin
        rng = np.random.default_rng(1)
        Ys, taus = [], []
        for _ in range(30):
            q, v, a = (rng.uniform(-3, 3, self.model.nv) for _ in range(3))
            Ys.append(self(q, v, a))
            taus.append(pin.rnea(self.model, self.data, q, v, a).copy())
        return np.linalg.lstsq(np.vstack(Ys), np.concatenate(taus), rcond=None)[0]
