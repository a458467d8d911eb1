"""Does the simulated wall hold a sliding tip at low normal force? Both Coulomb models, measured.

    visforce run visforce_sim contact_check [--seconds 2]

An ideal task-space controller (exact MuJoCo Jacobian and true velocities, no noise, no
LuGre) pushes the tip into the wall with a constant normal force F and drives it along the wall
at speed v (ramped over 0.3 s). Every physics step after the ramp starts is scored: steps
without contact, and the spread of the true normal force. The table is printed for both
values of ``contact.coulomb`` (see :class:`visforce_sim.station.ContactParams`):

* ``mujoco``: MuJoCo's soft elliptic friction cone (condim 3, solreffriction 0.3, impratio 10).
  Its regularised cone couples sliding into the normal direction: under about 1 N the tip
  lifts off for single steps every 4-8 ms, with nothing in the controller to blame.
* ``applied`` (the default): a frictionless MuJoCo contact plus the station's regularised
  Coulomb force -mu lambda_n tanh(v_t / v_slip).

The last column is the friction ratio |f_t| / lambda_n of the sliding steps (b_t = 0 here),
which is mu for both.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass

import numpy as np

from visforce_models.model import ik
from visforce_sim.station import Station, StationConfig

SETTLE_S = 0.5  # push only, before the slide starts
RAMP_S = 0.3  # sliding-speed ramp (a velocity step throws the tip off the wall)
KV = 30.0  # [N s/m] tangential velocity gain of the ideal controller


@dataclass
class SlideResult:
    lost_steps: int  # sliding steps without contact
    force_std_N: float  # std of the true normal force over the sliding steps
    friction_ratio: float  # mean |f_t| / lambda_n over sliding steps in contact


def contact_line_q(st: Station, s: float = -0.26, gap: float = 2e-5) -> np.ndarray:
    """Joint angles putting the tip centre ``gap`` [m] off the wall's contact line, at
    coordinate ``s`` [m] along the wall's tangent (base frame)."""
    w = st.wall
    p = w.normal * (w.x_w + gap) + w.tangent * s
    return ik(float(p[0]), float(p[1]))


def slide(coulomb: str, force_N: float, speed_m_s: float, seconds: float = 2.0) -> SlideResult:
    """Push with ``force_N`` and slide at ``speed_m_s`` under the ideal controller."""
    cfg = StationConfig.from_dict(
        {
            "jr3": {"noise_enabled": False, "bias_enabled": False},
            "lugre": {"enabled": False},
            "contact": {"coulomb": coulomb, "viscous_enabled": False},
        }
    )
    st = Station(cfg, seed=0)
    st.reset(q0=contact_line_q(st))
    n, t = st.wall.normal, st.wall.tangent
    fn, lost, ratio = [], 0, []
    for k in range(int(round(seconds / cfg.dt))):
        time_s = k * cfg.dt
        gt = st.ground_truth()
        J = st.tip_jacobian(gt.q)
        v_t = float(t @ (J @ gt.q_dot))
        v_ref = 0.0 if time_s < SETTLE_S else speed_m_s * min(1.0, (time_s - SETTLE_S) / RAMP_S)
        st.step(J.T @ (-force_N * n + t * KV * (v_ref - v_t)))
        if time_s < SETTLE_S:
            continue
        gt = st.ground_truth()
        fn.append(gt.normal_force)
        if not gt.in_contact:
            lost += 1
        elif time_s > SETTLE_S + RAMP_S and gt.normal_force > 0:
            ratio.append(gt.tangential_force / gt.normal_force)
    return SlideResult(lost, float(np.std(fn)), float(np.mean(ratio)) if ratio else float("nan"))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="contact_check", description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="sim time per case [s]")
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    cases = [(0.3, 0.04), (0.5, 0.02), (0.5, 0.04), (0.5, 0.08), (1.0, 0.08), (5.0, 0.08)]
    n = int(round((args.seconds - SETTLE_S) * 1000))
    print(f"[contact_check] ideal force controller, {n} sliding steps per case")
    print("| coulomb | push [N] | speed [cm/s] | steps without contact | normal force std [N] "
          "| friction ratio |")  # fmt: skip
    print("|---|---|---|---|---|---|")
    for coulomb in ("mujoco", "applied"):
        for f, v in cases:
            r = slide(coulomb, f, v, args.seconds)
            print(
                f"| {coulomb} | {f:g} | {100 * v:g} | {r.lost_steps} | {r.force_std_N:.3f} "
                f"| {r.friction_ratio:.3f} |"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
