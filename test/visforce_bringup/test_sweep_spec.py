"""Sweep specs (visforce_bringup.sweep_spec): what is drawn, reproducibly, and every bad key
named; the specs of config/sweeps/ read; make compare's draws are the compare spec's."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from visforce_bringup.sweep_report import pareto_front
from visforce_bringup.sweep_spec import (
    Dist,
    SpecError,
    SweepSpec,
    apply_values,
    estimate_from_errors,
    split_params,
)

pytestmark = pytest.mark.unit
ROOT = Path(__file__).resolve().parents[2]
SWEEPS = ROOT / "config" / "sweeps"

BASE = """
sweep:
  name: t
  task: constrained
  draws: 5
  seed: 3
  parameters:
    estimate.l1: {uniform: [-0.1, 0.1]}
    sim.lugre.Fc: {uniform: [0.8, 1.2], relative: true}
    sim.payload_kg: {normal: [0.1, 0.5], clip: [0.0, 0.2]}
    sim.jr3.force_noise_std: {choice: [0.02, 0.05]}
"""


def test_the_specs_of_config_sweeps_read():
    p1 = SweepSpec.load(SWEEPS / "paper1_mc.yaml")
    assert p1.task == "constrained" and p1.draws == 100 and p1.study is not None
    assert set(p1.study.objectives) == {"force_rms_error_N", "image_rms_error_px"}
    p2 = SweepSpec.load(SWEEPS / "paper2_mc.yaml")
    assert p2.task == "servo"
    cmp = SweepSpec.load(SWEEPS / "compare.yaml")
    assert cmp.draws == 20 and len(cmp.cases) == 20


def test_make_compare_runs_the_compare_specs_draws_which_are_its_original_ones():
    """compare.py read its draws from numpy default_rng(2024) before the spec existed: the
    spec must hold exactly those, each with noise seed j + 1."""
    from visforce_bringup.compare import compare_draws

    rng = np.random.default_rng(2024)
    original = [tuple(float(s) for s in rng.choice([-1.0, 1.0], 6)) for _ in range(20)]
    draws, seeds = compare_draws(20)
    assert draws == original
    assert seeds == list(range(1, 21))
    spec = SweepSpec.load(SWEEPS / "compare.yaml")
    for j, case in enumerate(spec.monte_carlo()):
        assert case.seed == j + 1
        assert tuple(case.params["controller.estimate_signs"]) == original[j]


def test_a_draw_depends_on_its_index_only():
    s = SweepSpec.from_yaml(BASE)
    few, many = s.monte_carlo(3), s.monte_carlo(5)
    assert [c.params for c in few] == [c.params for c in many[:3]]
    assert s.draw(4).params == many[4].params
    assert [c.seed for c in many] == [1, 2, 3, 4, 5]
    assert many[0].params != many[1].params
    other = SweepSpec.from_yaml(BASE.replace("seed: 3", "seed: 4"))
    assert other.draw(0).params != s.draw(0).params


@settings(max_examples=60, deadline=None)
@given(
    lo=st.floats(-1e3, 1e3),
    width=st.floats(0.0, 1e3),
    clip_lo=st.floats(-10.0, 0.0),
    clip_w=st.floats(0.0, 10.0),
    seed=st.integers(0, 2**31 - 1),
)
def test_draws_stay_within_their_bounds(lo, width, clip_lo, clip_w, seed):
    rng = np.random.default_rng(seed)
    u = Dist.parse({"uniform": [lo, lo + width]}, "u")
    v = u.draw(rng)
    assert lo <= v <= lo + width
    n = Dist.parse({"normal": [lo, width], "clip": [clip_lo, clip_lo + clip_w]}, "n")
    assert clip_lo <= n.draw(rng) <= clip_lo + clip_w
    c = Dist.parse({"choice": [lo, "x", [1, 2]]}, "c")
    assert c.draw(rng) in (lo, "x", [1, 2])


@pytest.mark.parametrize(
    "change, named",
    [
        (
            "  draws: 5\n",
            "  draws: 0\n",
        ),
        ("estimate.l1", "estimate.l7"),
        ("estimate.l1", "bogus.l1"),
        ("uniform: [-0.1, 0.1]", "uniform: [0.1, -0.1]"),
        ("normal: [0.1, 0.5]", "normal: [0.1, -0.5]"),
        ("relative: true", "relative: 3"),
        ("choice: [0.02, 0.05]", "choice: []"),
        ("  seed: 3\n", "  seed: 3\n  colour: red\n"),
        ("task: constrained", "task: servo"),
    ],
)
def test_a_bad_spec_is_refused_naming_the_key(change, named):
    old, new = change, named
    with pytest.raises(SpecError) as exc:
        SweepSpec.from_yaml(BASE.replace(old, new))
    msg = str(exc.value)
    assert "sweep" in msg or "estimate" in msg or "bogus" in msg


def test_the_messages_name_the_key():
    with pytest.raises(SpecError, match=r"sweep.parameters.sim.payload_kg.normal: std"):
        SweepSpec.from_yaml(BASE.replace("normal: [0.1, 0.5]", "normal: [0.1, -0.5]"))
    with pytest.raises(SpecError, match=r"sweep.colour: unknown key"):
        SweepSpec.from_yaml(BASE.replace("  seed: 3\n", "  seed: 3\n  colour: red\n"))
    with pytest.raises(
        SpecError,
        match=r"'estimate.l1': namespace 'estimate' is not one of station, servo, episode",
    ):
        SweepSpec.from_yaml(BASE.replace("task: constrained", "task: servo"))
    both = BASE + "  fixed:\n    sim.payload_kg: 0.1\n"
    with pytest.raises(SpecError, match=r"sim.payload_kg is given in two sections"):
        SweepSpec.from_yaml(both)
    cases = BASE + "  cases:\n    - {seed: 1, params: {}}\n"
    with pytest.raises(SpecError, match="either parameters"):
        SweepSpec.from_yaml(cases)


def test_values_apply_to_the_nominal_ones():
    base = {"lugre.Fc": [0.25, 0.08], "payload_kg": 0.0, "K_d": [5.3, 0.77]}
    params = {
        "sim.lugre.Fc": 1.2,
        "sim.lugre.Fc#relative": True,
        "sim.payload_kg": 0.3,
        "sim.K_d[1]": 0.5,
    }
    out = apply_values(base, split_params(params)["sim"], "sim")
    assert out["lugre.Fc"] == pytest.approx([0.3, 0.096])
    assert out["payload_kg"] == 0.3
    assert out["K_d"] == [5.3, 0.5]
    assert base["K_d"] == [5.3, 0.77]  # the nominal is not changed
    with pytest.raises(SpecError, match="sim.nope: not a parameter"):
        apply_values(base, split_params({"sim.nope": 1})["sim"], "sim")
    with pytest.raises(SpecError, match="not a vector with element 5"):
        apply_values(base, split_params({"sim.K_d[5]": 1})["sim"], "sim")


def test_estimate_errors_become_the_controllers_error_and_signs():
    from visforce_models.planar import ArmCameraModel

    errors = {"l1": 0.05, "l2": -0.1, "theta": 0.02}
    err, signs = estimate_from_errors(errors)
    m = ArmCameraModel.perturbed(err, signs)
    n = ArmCameraModel()
    assert m.l1 == pytest.approx(n.l1 * 1.05)
    assert m.l2 == pytest.approx(n.l2 * 0.9)
    assert m.theta == pytest.approx(n.theta * 1.02)
    assert m.alpha_s == pytest.approx(n.alpha_s) and m.h == pytest.approx(n.h)
    assert estimate_from_errors({}) == (0.0, (1.0,) * 6)


def test_a_study_trial_runs_the_same_draws_with_its_values():
    s = SweepSpec.load(SWEEPS / "paper1_mc.yaml")
    a = s.trial_cases(0, {"controller.alpha": 3.0})
    b = s.trial_cases(7, {"controller.alpha": 8.0})
    assert len(a) == s.study.draws_per_trial
    for x, y in zip(a, b, strict=True):
        assert x.seed == y.seed and x.draw == y.draw
        assert {k: v for k, v in x.params.items() if k != "controller.alpha"} == {
            k: v for k, v in y.params.items() if k != "controller.alpha"
        }
        assert (x.trial, y.trial) == (0, 7) and x.params["controller.alpha"] == 3.0


def test_a_grid_runs_every_draw_at_every_point():
    s = SweepSpec.from_yaml(BASE + "  grid:\n    controller.alpha: [3.0, 5.0]\n")
    cases = s.monte_carlo(2)
    assert [c.case_id for c in cases] == ["g000-d0000", "g000-d0001", "g001-d0000", "g001-d0001"]
    assert (
        cases[0].params["controller.alpha"] == 3.0 and cases[3].params["controller.alpha"] == 5.0
    )
    assert cases[0].params["estimate.l1"] == cases[2].params["estimate.l1"]


def test_the_pareto_front():
    pts = [(1.0, 5.0), (2.0, 2.0), (3.0, 3.0), (5.0, 1.0), (2.0, 2.0), (math.inf, 0.5)]
    assert pareto_front(pts) == [0, 1, 3, 4, 5]
    assert pareto_front([(1.0, 1.0), (1.0, 2.0)]) == [0]


def test_the_report_puts_a_grids_points_side_by_side(tmp_path):
    from visforce_bringup.sweep_report import write_report

    s = SweepSpec.from_yaml(BASE + "  grid:\n    controller.alpha: [3.0, 5.0]\n")
    rows = []
    for c in s.monte_carlo(2):
        good = c.grid_point == 1
        rows.append({"case_id": c.case_id, "seed": c.seed, "grid_point": c.grid_point,
                     "status": "ok", "touchdown_peak_force_N": 1.0, "separations": 0,
                     "contact_lost_steps": 0, "force_rms_error_N": 0.1 if good else 0.2 + c.draw,
                     "image_rms_error_px": 0.5, "torque_saturated_fraction": 0.0})  # fmt: skip
    text = write_report(s, rows, tmp_path).read_text()
    assert "| 0 | 3.0 | 2 | 1 / 1 | 0 / 0 | 0 / 0 | 0.7 / 1.2 | 0.5 / 0.5 | 0 / 0 | 0 |" in text
    assert "| 1 | 5.0 | 2 | 1 / 1 | 0 / 0 | 0 / 0 | 0.1 / 0.1 | 0.5 / 0.5 | 0 / 0 | 2 |" in text
    assert "2 of 4 runs meet every target." in text


def test_the_report_counts_the_targets_across_each_parameters_range(tmp_path):
    from visforce_bringup.sweep_report import write_report

    s = SweepSpec.from_yaml(BASE)
    rows = []
    for i, w in enumerate((135.7, 135.8, 136.0, 136.2, 136.3)):
        rows.append({"case_id": f"d{i:04d}", "seed": i + 1, "status": "ok", "p:sim.wall_v_px": w,
                     "p:sim.jr3.force_noise_std": 0.02, "touchdown_peak_force_N": 1.0,
                     "separations": 0, "contact_lost_steps": 0, "image_rms_error_px": 0.5,
                     "force_rms_error_N": 0.1 if w < 136.1 else 0.4,
                     "torque_saturated_fraction": 0.0})  # fmt: skip
    text = write_report(s, rows, tmp_path).read_text()
    assert "| `sim.wall_v_px` | 135.7 – 135.9 | 2 | 2 | 2 | 2 | 2 | 2 | 2 | 2 |" in text
    assert "| `sim.wall_v_px` | 135.9 – 136.1 | 1 | 1 | 1 | 1 | 1 | 1 | 1 | 1 |" in text
    assert "| `sim.wall_v_px` | 136.1 – 136.3 | 2 | 2 | 2 | 2 | 0 | 2 | 2 | 0 |" in text
    assert "sim.jr3.force_noise_std`" not in text  # a constant is no range
