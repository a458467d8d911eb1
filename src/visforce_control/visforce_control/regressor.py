"""The regressor Y of the arm's dynamics, from Pinocchio, reduced to base parameters.

``pinocchio.computeJointTorqueRegressor(model, data, q, v, a)`` gives the 2x20 Y with
rnea(q, v, a) = Y(q, v, a) pi for the 10 inertial parameters of each link. For a planar arm
most columns are zero or linearly dependent, so we keep the independent ones: QR with column
pivoting on Y stacked over random (q, v, a) picks a set of base columns whose span is the
span of all of them, and the dependent parameters fold into those (constant combinations),
which is what the adaptive law estimates. The model is built from the same MJCF the sim runs.
Evaluated at the nominal references: Y(q, q_dot_r, q_ddot_r) = H q_ddot_r + C(q, q_dot_r)
q_dot_r (+ g, zero here: the arm is horizontal).
"""

from __future__ import annotations

import numpy as np


class BaseRegressor:
    def __init__(self, seed: int = 0, samples: int = 60, tol: float = 1e-8) -> None:
        import pinocchio as pin
        from scipy.linalg import qr

        from visforce_sim.model import build_pinocchio_model

        self._pin = pin
        self.model = build_pinocchio_model()
        self.data = self.model.createData()
        rng = np.random.default_rng(seed)
        rows = []
        for _ in range(samples):
            q, v, a = (rng.uniform(-3, 3, self.model.nv) for _ in range(3))
            rows.append(pin.computeJointTorqueRegressor(self.model, self.data, q, v, a).copy())
        Y = np.vstack(rows)
        _, r, piv = qr(Y, pivoting=True, mode="economic")
        d = np.abs(np.diag(r))
        rank = int((d > tol * d[0]).sum())
        self.columns = np.sort(piv[:rank])  # base columns of the full regressor
        self.p = rank

    def __call__(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Y_b(q, v, a): 2 x p."""
        Y = self._pin.computeJointTorqueRegressor(self.model, self.data, q, v, a)
        return Y[:, self.columns]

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
