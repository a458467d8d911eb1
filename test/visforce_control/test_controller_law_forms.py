"""The controller's two forms of its law agree: ``VisualForceController._law`` (eqs. (10)-(33) in
numpy matrices, as the paper writes them) and ``_law_fast`` (the same on scalars, the one the
1 kHz step calls), from one generated state, in every phase the law runs in, for Theorems 1
and 2: the same Output, and the same state afterwards (manifolds' t0, integrators, theta_hat).

How the phase enters the law: contact detected (``contact``) and the designer's phase
(``des.constrained``, ``des.approach``, with ``force_from_approach``) decide whether the force
terms act; whether they acted at the previous step (``constrained``) decides whether this is
the force manifold's t0; ``t_start`` None is the visual t0; a constrained phase without contact
seeks the wall (``seek_speed_px_s``, ``z_seek``); a HOLD runs the law on the frozen reference
(no velocity, no acceleration).

Tolerance, TOL = 1e-12 relative: |a - b|_inf <= TOL * max(1, |b|_inf, ref) * k for each
signal, where the two forms round differently (numpy's matrix products against scalar sums):

* the image signals (x_s, x_s_dot, delta_x_s, delta_x_s_dot, S_s_delta, S_vs; S_s(t0), the
  integrals, z_seek) relative to the image position, ref = |x_s|_inf (some 100 px: S_s =
  delta_x_s_dot + alpha delta_x_s inherits alpha ulps of x_s), k = 1;
* the constraint and force signals relative to their size (absolute below 1), k = |J_hat| /
  |J_phi| in contact (the normalisation J_phi / |J_phi| is ill-conditioned as |J_phi| -> 0);
* the joint-space signals (q_dot_r, S_q, q_ddot_r, tau, theta_hat) relative to their size,
  k = cond(J_hat) times that (they pass through J_hat^-1: near the elbow, where |det J_hat| is
  floored at DET_MIN, cond(J_hat) reaches 1e4).

Observed over 2700 draws: at most 2.2e-14 (tau), 1e-14 (q_ddot_r), 3e-15 (the rest) of
these scales. The sign integrals jump where S_s_delta crosses zero: a draw whose S_s_delta the
two forms round to opposite sides of zero is discarded.
"""

from __future__ import annotations

import copy
import math
from dataclasses import fields, replace

import numpy as np
import pytest
from fuzz import FUZZ  # test/ is on sys.path
from hypothesis import Phase, assume, given, settings
from hypothesis import strategies as st

from visforce_control.constrained_control import (
    SEEK_DEPTH_PX,
    ControllerConfig,
    ControllerState,
    Desired,
    Output,
    VisualForceController,
)
from visforce_control.regressor import BaseRegressor

pytestmark = pytest.mark.unit
TOL = 1e-12
# name: (contact detected, the designer's phase, force_from_approach, force terms on at the
# previous step); the force terms act this step iff contact and (constrained or approach with
# force_from_approach)
PHASES = {
    "free": (False, "free", False, False),
    "free, contact detected (CONTACT, the free law)": (True, "free", False, False),
    "approach": (False, "approach", True, False),
    "approach in contact, the free law": (True, "approach", False, False),
    "approach in contact, force law t0": (True, "approach", True, False),
    "approach in contact, force law": (True, "approach", True, True),
    "constrained short of the wall (seek)": (False, "constrained", False, False),
    "constrained, force law t0": (True, "constrained", False, False),
    "constrained, force law": (True, "constrained", False, True),
}
IMAGE = {"x_s", "x_s_dot", "delta_x_s", "delta_x_s_dot", "s_s_delta", "s_vs"}
IMAGE_STATE = {"S_s0", "I_s", "I_sgn_s", "z_seek"}
JOINT = {"q_dot_r", "s_q_hat", "q_ddot_r", "tau", "theta_hat"}


@pytest.fixture(scope="module")
def regressor() -> BaseRegressor:
    return BaseRegressor()


def _f(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def _or(common: st.SearchStrategy, rare: st.SearchStrategy) -> st.SearchStrategy:
    """``rare`` one time in four, else ``common``."""
    return st.integers(0, 3).flatmap(lambda k: rare if k == 0 else common)


def _off_or(lo: float, hi: float) -> st.SearchStrategy[float]:
    """0 (the addition off) or a value in [lo, hi]."""
    return _or(_f(lo, hi), st.just(0.0))


def _small() -> st.SearchStrategy[float]:
    """1e-4 to 0.05 in magnitude, either sign (a target near a manifold, not on it)."""
    return st.tuples(st.sampled_from([-1.0, 1.0]), _f(1e-4, 0.05)).map(lambda p: p[0] * p[1])


GAINS = st.fixed_dictionaries(
    {
        "K_d": st.tuples(_f(0.0, 50.0), _f(0.0, 50.0)),
        "alpha": _f(0.0, 10.0),
        "beta": _f(0.0, 3.0),
        "eta": _f(0.0, 3.0),
        "gamma_s1": _f(0.0, 5.0),
        "gamma_s2": _f(0.0, 5.0),
        "gamma_F1": _f(0.0, 5.0),
        "gamma_F2": _f(0.0, 5.0),
        "Gamma": _f(0.0, 5.0),
        "Gamma_scale": st.tuples(*[_f(0.0, 10.0)] * 4),
        "kappa_s": _f(0.0, 50.0),
        "kappa_F": _f(0.0, 50.0),
        "v_s": _f(1.0, 100.0),
        "v_f": _f(1.0, 100.0),
        "xi_f": _f(1.0, 100.0),
        "min_contact_force_N": _f(0.0, 5.0),
        "contact_force_per_px_s": _off_or(0.0, 0.1),
        "engage_tau_s": _off_or(0.01, 1.0),
        "seek_speed_px_s": _off_or(0.1, 10.0),
        "offset_rate_tau_s": st.sampled_from([0.0, 0.1]),
        "estimate_error": _f(0.0, 0.3),
        "estimate_signs": st.tuples(*[st.sampled_from([-1.0, 1.0])] * 6),
    }
)
STATE = st.fixed_dictionaries(
    {
        "normal_angle": _f(-math.pi, math.pi),
        # q2 near 0: the elbow singularity, |det J_hat| floored at DET_MIN
        "q": st.tuples(_f(-math.pi, math.pi), _or(_f(-math.pi, math.pi), _f(-3e-3, 3e-3))),
        "qd": st.tuples(_f(-3.0, 3.0), _f(-3.0, 3.0)),
        "lam": _f(-5.0, 40.0),
        "t": _f(0.3, 30.0),
        "visual_age": _or(_f(0.0, 2.0), st.none()),  # None: this step is the visual t0
        "force_age": _f(0.0, 2.0),
        "offset": st.tuples(_f(-30.0, 30.0), _f(-30.0, 30.0)),
        "offset_rate": st.tuples(_f(-50.0, 50.0), _f(-50.0, 50.0)),
        "theta_hat": st.lists(_f(-5.0, 5.0), min_size=13, max_size=13),
        "S_s0": st.tuples(_f(-50.0, 50.0), _f(-50.0, 50.0)),
        "I_s": st.tuples(_f(-1.0, 1.0), _f(-1.0, 1.0)),
        "I_sgn_s": st.tuples(_f(-1.0, 1.0), _f(-1.0, 1.0)),
        "force": st.tuples(*[_f(-1.0, 1.0)] * 4),  # dF, S_F0, I_F, I_sgn_F
        "engage_lam": _f(0.0, 10.0),
        "seek_lead": _or(_f(-1.0, 5.0), st.none()),  # z_seek - z_sd [px] (None: none yet)
        "dx_sd": st.tuples(_f(-20.0, 20.0), _f(-20.0, 20.0)),
        "x_sd_dot": st.tuples(_f(-100.0, 100.0), _f(-100.0, 100.0)),
        "x_sd_ddot": st.tuples(_f(-200.0, 200.0), _f(-200.0, 200.0)),
        "lambda_d": _f(0.0, 20.0),
        "hold": st.booleans(),  # the frozen reference of HOLD
        # sliding: S_s_delta, S_F_delta, S_q moved near these (None: as drawn, mostly far
        # out, where tanh(v_s S_s_delta) and the other tanh terms saturate)
        "slide_s": st.one_of(st.none(), st.tuples(_small(), _small())),
        "slide_F": st.one_of(st.none(), _small()),
        "slide_q": st.one_of(st.none(), st.tuples(_small(), _small())),
    }
)


def _setup(regressor, theorem: int, phase: str, gains: dict, d: dict):
    """A controller whose state is the drawn one, and the law's inputs."""
    contact, designer, from_approach, was_on = PHASES[phase]
    normal = (math.cos(d["normal_angle"]), math.sin(d["normal_angle"]))
    cfg = replace(
        ControllerConfig(),
        theorem=theorem,
        force_from_approach=from_approach,
        surface_normal=normal,
        **gains,
    )
    c = VisualForceController(cfg, regressor)
    q, qd, t = np.array(d["q"]), np.array(d["qd"]), d["t"]
    s = c._s
    s.offset, s.offset_rate = np.array(d["offset"]), np.array(d["offset_rate"])
    s.theta_hat = np.array(d["theta_hat"][: c.n_params])
    s.t_start = None if d["visual_age"] is None else t - d["visual_age"]
    s.S_s0, s.I_s, s.I_sgn_s = d["S_s0"], list(d["I_s"]), list(d["I_sgn_s"])
    s.contact, s.constrained = contact, was_on
    s.t0_F = t - d["force_age"]
    s.dF, s.S_F0, s.I_F, s.I_sgn_F = d["force"]
    s.engage_lam = d["engage_lam"]
    x_sd = c.model.image(q) + s.offset + np.array(d["dx_sd"])
    still = d["hold"]
    des = Desired(
        x_sd,
        np.zeros(2) if still else np.array(d["x_sd_dot"]),
        np.zeros(2) if still else np.array(d["x_sd_ddot"]),
        d["lambda_d"],
        0.0,
        constrained=designer == "constrained",
        approach=designer == "approach",
    )
    A, n = c.model.A, np.asarray(normal)
    into = -A @ n / np.linalg.norm(A @ n)  # the seek's image direction into the wall
    if d["seek_lead"] is not None:
        s.z_seek = float(into @ x_sd + d["seek_lead"])
        lead = d["seek_lead"] + cfg.seek_speed_px_s * cfg.dt  # z_g - z_sd this step
        assume(abs(lead) > 1e-9 and abs(lead - SEEK_DEPTH_PX) > 1e-9)  # not on a switch
    force_on = contact and (designer == "constrained" or designer == "approach" and from_approach)
    if force_on:  # both forms divide by |J_phi| (zero only with n along a stretched arm)
        assume(np.linalg.norm(n @ c.model.jacobian(q)) > 1e-6)
    qd = _slide(c, (t, q, qd, d["lam"], des), d, force_on and was_on)
    return c, (t, q, qd, d["lam"], des), force_on


def _slide(c: VisualForceController, args, d: dict, force_running: bool) -> np.ndarray:
    """Move the drawn state near the manifolds, where the law lives: S_s_delta to
    ``slide_s`` (through S_s(t0)), S_F_delta to ``slide_F`` (through S_F(t0)), S_q to
    ``slide_q`` (through q_dot), in a few rounds of the fast form on a copy of the state (the
    targets are then met to a few percent: S_q moves S_s_delta's integral). Returns q_dot."""
    t, q, qd, lam, des = args
    s, cfg = c._s, c.cfg
    decay_s = 0.0 if s.t_start is None else math.exp(-cfg.kappa_s * (t - s.t_start))
    decay_F = math.exp(-cfg.kappa_F * (t - s.t0_F)) if force_running else 0.0
    for _ in range(3):
        out, _ = _run(c, "_law_fast", s, (t, q, qd, lam, des))
        if d["slide_s"] is not None and decay_s > 1e-3:
            shift = (out.s_s_delta - np.array(d["slide_s"])) / decay_s
            s.S_s0 = tuple((np.array(s.S_s0) + shift).tolist())
        if d["slide_F"] is not None and decay_F > 1e-3:
            s.S_F0 += (out.s_f_delta - d["slide_F"]) / decay_F
        if d["slide_q"] is not None and np.max(np.abs(out.q_dot_r)) < 10.0:  # [rad/s]
            qd = out.q_dot_r + np.array(d["slide_q"])
    c._s = s
    return qd


def _run(c: VisualForceController, law: str, state: ControllerState, args) -> tuple:
    c._s = copy.deepcopy(state)
    out = getattr(c, law)(*args)
    return out, c._s


def _agree(name: str, a, b, ref: float = 0.0, k: float = 1.0) -> None:
    if b is None or isinstance(b, bool | str):
        assert a == b, (name, a, b)
        return
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape, (name, a.shape, b.shape)
    if b.size == 0:
        return
    with np.errstate(invalid="ignore"):  # inf == inf (vision_age_s)
        if np.array_equal(a, b):
            return
        err = float(np.max(np.abs(a - b)))
    tol = TOL * max(1.0, float(np.max(np.abs(b))), ref) * k
    assert err <= tol, f"{name}: the two forms differ by {err:.3e} (tolerance {tol:.3e})\n{a}\n{b}"


def _compare(c: VisualForceController, ref: tuple, fast: tuple, q: np.ndarray) -> None:
    (out_r, s_r), (out_f, s_f) = ref, fast
    J = c.model.jacobian(q)
    image = float(np.max(np.abs(out_f.x_s)))
    k_phi = 1.0  # the normalisation J_phi / |J_phi|: ill-conditioned as |J_phi| -> 0
    if s_f.constrained:
        k_phi = max(1.0, float(np.linalg.norm(J, 2) / np.linalg.norm(c._n @ J)))
    k_q = float(np.linalg.cond(J)) * k_phi

    def group(name: str) -> tuple[float, float]:
        if name in IMAGE or name in IMAGE_STATE:
            return image, 1.0
        return (0.0, k_q) if name in JOINT else (0.0, k_phi)

    for f in fields(Output):
        _agree(f.name, getattr(out_r, f.name), getattr(out_f, f.name), *group(f.name))
    for f in fields(ControllerState):
        a, b = getattr(s_r, f.name), getattr(s_f, f.name)
        if not (b is None or isinstance(b, bool | str | int | float | list | tuple | np.ndarray)):
            continue  # the filters and desired samples: not the law's
        _agree("state." + f.name, a, b, *group(f.name))


@pytest.mark.parametrize("theorem", [1, 2])
@pytest.mark.parametrize("phase", list(PHASES))
@settings(FUZZ, phases=[Phase.explicit, Phase.generate])  # no shrinking: minutes for ~70 draws
@given(gains=GAINS, drawn=STATE)
def test_matrix_and_scalar_forms_of_the_law_agree(regressor, theorem, phase, gains, drawn):
    c, args, force_on = _setup(regressor, theorem, phase, gains, drawn)
    state = c._s
    fast = _run(c, "_law_fast", state, args)
    ref = _run(c, "_law", state, args)
    S_f, S_r = fast[0].s_s_delta, ref[0].s_s_delta
    switch = (np.abs(S_f) < 1e-9) & (np.abs(S_r) < 1e-9) & (np.sign(S_f) != np.sign(S_r))
    assume(not np.any(switch))  # sgn(S_s_delta) on its switch: rounded to either side
    assert fast[1].constrained == force_on  # the phase is the one named
    assert ref[0].j_phi != (0.0, 0.0) if force_on else ref[0].j_phi == (0.0, 0.0)
    _compare(c, ref, fast, args[1])


def test_the_step_runs_the_fast_form(regressor) -> None:
    """The 1 kHz step calls _law_fast (so a reference that drifted would not be caught by the
    runtime tests): with _law_fast stubbed out, the step's torque is the stub's."""
    c = VisualForceController(replace(ControllerConfig(), init_time_s=0.0), regressor)
    q = np.array([-2.0866, 2.3787])
    x = c.model.image(q)
    c.step(0.0, q, np.zeros(3), None)
    c.vision(0.0, x)
    marker = np.array([0.123, -0.045])
    c._law_fast = lambda *a: Output(tau=marker.copy())
    c._law = lambda *a: pytest.fail("the step ran the reference form")
    out = c.step(0.001, q, np.zeros(3), Desired(x, np.zeros(2), np.zeros(2)))
    assert np.array_equal(out.tau, marker)
