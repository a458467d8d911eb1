"""The non-adaptive baseline of ``make compare``: PD on the image position, PI on the force.

Same sensing, camera/encoder fusion, phases and safety as
:class:`~visforce_control.constrained_control.VisualForceController` (it subclasses it); only
the law differs. The image error is mapped to the base plane through the *estimated* camera
(Delta x_b = A_hat^-1 Delta x_s) and a Cartesian PD acts through J_hat^T. In contact the PD's
normal component is removed and a PI force loop along the wall normal pushes with
lambda_d + k_pf (lambda_d - lambda) + k_if int (lambda_d - lambda). No model, no adaptation.
"""

from __future__ import annotations

import numpy as np

from visforce_control.constrained_control import Output, VisualForceController

KP_B, KV_B = 1500.0, 60.0  # [N/m], [N s/m] Cartesian PD on the image error
KP_F, KI_F = 0.5, 8.0  # force PI
JOINT_DAMPING = np.array([1.0, 0.1])  # [N m s/rad]


class BaselineController(VisualForceController):
    def reset(self) -> None:
        super().reset()
        self._I_f = 0.0

    def _law(self, t, q, qd, lam, des) -> Output:
        m = self.model
        J = m.jacobian(q)
        x_s = m.image(q) + self._s.offset
        x_s_dot = m.A @ J @ qd
        dx, dxd = x_s - des.x_sd, x_s_dot - des.x_sd_dot
        A_inv = np.linalg.inv(m.A)
        F = -(KP_B * (A_inv @ dx) + KV_B * (A_inv @ dxd))  # Cartesian PD [N], base frame
        d_lam = 0.0
        if des.constrained:
            n = self._n
            F = F - (F @ n) * n  # tangential part only
            lam_d = max(des.lambda_d, self.cfg.min_contact_force_N)
            d_lam = lam - lam_d
            self._I_f += -d_lam * self.cfg.dt
            push = lam_d - KP_F * d_lam + KI_F * self._I_f
            F = F - push * n  # the tip pushes on the wall along -n
        else:
            self._I_f = 0.0
        self._s.constrained = des.constrained
        tau = J.T @ F - JOINT_DAMPING * qd
        return Output(
            tau=tau,
            x_s=x_s,
            x_s_dot=x_s_dot,
            delta_x_s=dx,
            delta_x_s_dot=dxd,
            lambda_meas=lam,
            delta_lambda=d_lam,
        )

    _law_fast = _law  # one form: the step calls _law_fast
