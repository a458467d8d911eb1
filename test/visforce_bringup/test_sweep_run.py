"""One sweep case (visforce_bringup.sweep_run): the draw reaches the episode's configs, a bad
one or a non-finite plant is a failed row (never an exception), and the draw's ROS 2 parameter
file carries exactly what the episode ran with."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from visforce_bringup.sweep_run import (
    constrained_episode,
    graph_params,
    run_case,
    same_metrics,
    servo_episode,
)
from visforce_bringup.sweep_spec import Case, SweepSpec

pytestmark = pytest.mark.unit
ROOT = Path(__file__).resolve().parents[2]
SWEEPS = ROOT / "config" / "sweeps"


def _case(params: dict, seed: int = 1) -> Case:
    return Case("d0000", 0, seed, params)


def test_a_draw_reaches_the_plant_the_controller_and_the_episode():
    c = _case(
        {
            "estimate.l2": -0.08,
            "estimate.theta": 0.04,
            "sim.lugre.Fc": 1.1,
            "sim.lugre.Fc#relative": True,
            "sim.payload_kg": 0.15,
            "sim.wall_v_px": 136.2,
            "controller.K_d[1]": 0.5,
            "episode.pixel_noise_px": 0.2,
        },
        seed=7,
    )
    ep = constrained_episode(c)
    assert ep.seed == 7 and ep.pixel_noise_px == 0.2
    assert ep.station["lugre.Fc"] == pytest.approx([0.275, 0.088])
    assert ep.station["payload_kg"] == 0.15 and ep.station["wall_v_px"] == 136.2
    assert ep.controller.estimate_error == pytest.approx(0.08)
    assert ep.controller.estimate_signs == pytest.approx((0, -1, 0, 0, 0.5, 0))
    assert ep.controller.K_d[1] == 0.5
    assert ep.controller.K_d[0] == 5.3  # the rest is config/controller.yaml's


def test_an_empty_draw_is_the_config_itself():
    from visforce_bringup.compare import config_from_yaml

    ep = constrained_episode(_case({}))
    assert ep.station == {}
    assert ep.controller == config_from_yaml(ROOT / "config" / "controller.yaml")


def test_a_servo_draw_reaches_the_station_the_servo_and_the_episode():
    c = _case(
        {
            "station.target.position[2]": 0.03,
            "servo.d_star0": 0.8,
            "servo.method": "ibvs",
            "episode.focal_error": -0.02,
            "episode.pixel_noise_px": 0.3,
        }
    )
    ep = servo_episode(c)
    assert ep.station == {"target.position": [0.6, -0.19, 0.03]}
    assert ep.servo.d_star0 == 0.8 and ep.servo.method == "ibvs"
    assert ep.focal_error == -0.02 and ep.pixel_noise_px == 0.3 and ep.seed == 1


def test_a_bad_value_is_a_failed_row_naming_the_key():
    row = run_case("constrained", _case({"sim.payload_kg": -1.0}))
    assert row["status"] == "failed"
    assert "payload_kg" in row["error"]
    assert "Traceback" in row["traceback"] and row["seed"] == 1


def test_a_plant_that_goes_non_finite_is_a_failed_row(monkeypatch):
    import visforce_bringup.episode as episode

    real = episode.run_episode

    def nan_at_step_100(ec, progress=None):
        m, s = real(ec, progress)
        s["q_dot"] = s["q_dot"].copy()
        s["q_dot"][100:] = np.nan
        return m, s

    monkeypatch.setattr(episode, "run_episode", nan_at_step_100)
    row = run_case("constrained", _case({"episode.duration_s": 0.3}))
    assert row["status"] == "failed"
    assert row["error"] == "non-finite q_dot in the plant at t = 0.100 s (step 100)"
    monkeypatch.setattr(episode, "run_episode", real)
    assert run_case("constrained", _case({"episode.duration_s": 0.3}))["status"] == "ok"


def test_the_same_case_twice_gives_the_same_metrics():
    c = _case({"episode.duration_s": 0.5, "estimate.l1": 0.05})
    a, b = run_case("constrained", c), run_case("constrained", c)
    assert a["status"] == "ok" and same_metrics(a, b)
    other = run_case("constrained", _case({"episode.duration_s": 0.5, "estimate.l1": 0.05}, 2))
    assert not same_metrics(a, other)  # another noise seed


def test_the_draws_parameter_file_carries_what_the_episode_ran_with(tmp_path):
    """The file `make demo SWEEP=…` takes, overlaid on config/ as the demo does, gives the
    sim and the controller the episode's own StationConfig and ControllerConfig values."""
    import yaml

    from visforce_bringup.params_overlay import overlay_config
    from visforce_control.constrained_control import ControllerConfig
    from visforce_runtime.spec import read_params_file
    from visforce_sim.station import StationConfig

    spec = SweepSpec.load(SWEEPS / "paper1_mc.yaml")
    case = spec.draw(3)
    ep = constrained_episode(case)
    params, left = graph_params("constrained", case)
    assert left == ["episode.duration_s", "episode.pixel_noise_px"]
    f = tmp_path / "draw.yaml"
    f.write_text(yaml.safe_dump(params))
    cfg = overlay_config(ROOT / "config", f, tmp_path / "config")
    ctrl = ControllerConfig.from_params(read_params_file(cfg / "controller.yaml", "controller"),
                                        strict=False)  # fmt: skip
    assert ctrl == ep.controller
    sim = read_params_file(cfg / "sim.yaml", "sim")
    for key, value in ep.station.items():
        assert sim[key] == pytest.approx(value), key
    node_keys = {p.name for p in StationConfig.params()}
    assert set(ep.station) <= node_keys


def test_a_compare_spec_case_is_compares_own_episode():
    """`visforce sweep config/sweeps/compare.yaml` runs, draw for draw, the episode of make
    compare's row "Theorem 2 (config)" (the same config, signs and seed; 1 s of it here)."""
    from dataclasses import replace

    from visforce_bringup.compare import compare_draws, config_from_yaml
    from visforce_bringup.episode import EpisodeConfig, run_episode

    spec = SweepSpec.load(SWEEPS / "compare.yaml")
    draws, seeds = compare_draws(20)
    tuned = config_from_yaml(ROOT / "config" / "controller.yaml")
    for j in (0, 13):
        case = spec.draw(j)
        ours = constrained_episode(case)
        theirs = EpisodeConfig(controller=replace(tuned, estimate_signs=draws[j]), seed=seeds[j])
        assert ours == theirs
        short = {**case.params, "episode.duration_s": 1.0}
        row = run_case("constrained", Case(case.case_id, j, case.seed, short))
        m, _ = run_episode(replace(theirs, duration_s=1.0))
        assert same_metrics(row, {"status": "ok", "metrics": m})


def test_a_plant_that_mujoco_resets_is_a_failed_row(monkeypatch, tmp_path):
    """MuJoCo resets a state it finds non-finite (the arm jumps back, no NaN is left to see):
    the station reports it, and the row fails naming it."""
    import mujoco

    monkeypatch.chdir(tmp_path)  # MuJoCo writes its warnings to ./MUJOCO_LOG.TXT

    from visforce_sim.station import Station

    real_step = Station.step

    def poisoned(self, tau):
        if getattr(self, "_k", 0) == 50:
            self.data.qvel[:] = np.nan  # what a diverging integration leaves
        self._k = getattr(self, "_k", 0) + 1
        real_step(self, tau)

    monkeypatch.setattr(Station, "step", poisoned)
    row = run_case("constrained", _case({"episode.duration_s": 0.2}))
    assert row["status"] == "failed"
    assert row["error"].startswith("the plant went non-finite and MuJoCo reset it (mjWARN_BAD")
    assert mujoco.mjtWarning.mjWARN_BADQVEL.name in row["error"] or "BADQACC" in row["error"]
