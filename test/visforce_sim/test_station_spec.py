"""The stations' one parameter table each: StationConfig (paper 1, Dean-Leon et al.) and
EyeInHandConfig (paper 2, Gans et al.) with their nested configs, and the sim nodes' PARAMS
built from them.

For each: ``from_params`` inverts ``to_params``; a dotted key sets the nested field; a value
outside a range is refused naming its dotted key, through ``from_params`` and through
``validate`` of a directly built config; the node declares exactly the table plus its own
parameters, with the defaults it had before the table existed.

Importing a node module imports rclpy, but no node is created.
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path
from typing import Any

import pytest

from visforce_runtime.spec import P, SpecError, read_params_file
from visforce_sim.eyeinhand import GOAL_Q, VELOCITY_LIMITS, EyeInHandConfig
from visforce_sim.station import StationConfig

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = [StationConfig, EyeInHandConfig]


def _beyond(p: P) -> Any:
    """A value of p's type just above its range (arrays: the first element)."""
    first = p.default[0] if p.is_array else p.default
    v = int(p.hi) + 1 if isinstance(first, int) else p.hi + max(abs(p.hi) * 1e-2, 1e-3)
    return [v, *p.default[1:]] if p.is_array else v


def _ranged(cls: type) -> list[P]:
    return [p for p in cls.params() if p.hi is not None]


def _with(cfg: Any, dotted: str, value: Any) -> Any:
    """``cfg`` with the (dotted) field set, nothing validated."""
    head, _, rest = dotted.partition(".")
    if rest:
        return dataclasses.replace(cfg, **{head: _with(getattr(cfg, head), rest, value)})
    return dataclasses.replace(cfg, **{head: tuple(value) if isinstance(value, list) else value})


# ------------------------------------------------------------------------------ the tables
#: valid values other than the defaults, top-level and nested, of every kind of field
OTHER = {
    StationConfig: {
        "model_path": "elsewhere.xml",
        "n_substeps": 2,
        "initial_q": [0.1, 2],
        "tau_limit": [5.0, 3.0],
        "encoder_counts_per_rev": 4096,
        "payload_kg": 0.5,
        "lugre.enabled": False,
        "lugre.Fs": [0.4, 0.2],
        "jr3.saturation_enabled": False,
        "jr3.filter_cutoff_hz": 50,
        "contact.coulomb": "mujoco",
        "camera.width": 320,
        "camera.O_si": [300.0, 200.0],
    },
    EyeInHandConfig: {
        "dt": 0.002,
        "initial_q": [0.1] * 6,
        "velocity_limits": [1.0] * 6,
        "render": False,
        "camera.focal_px": 500.0,
        "target.size": 0.3,
        "target.marker_size": 0.1,
    },
}


@pytest.mark.parametrize("cls", CONFIGS)
def test_from_params_inverts_to_params(cls: type) -> None:
    assert cls.from_params(cls().to_params()) == cls()
    assert list(cls().to_params()) == [p.name for p in cls.params()]
    cfg = cls.from_params(OTHER[cls], strict=True)
    out = cfg.to_params()
    assert all(out[key] == value for key, value in OTHER[cls].items())
    for p in cls.params():  # the table's types: floats stay floats, arrays become lists
        want = list if p.is_array else type(p.default)
        assert type(out[p.name]) is want, p.name
        if p.is_array:
            assert [type(x) for x in out[p.name]] == [type(x) for x in p.default], p.name
    assert cls.from_params(cfg.to_params()) == cfg != cls()


def test_dotted_keys_set_the_nested_fields() -> None:
    cfg = StationConfig.from_params(
        {"jr3.noise_enabled": False, "camera.width": 320, "lugre.sigma1": [1, 2]}
    )
    assert cfg.jr3.noise_enabled is False and cfg.camera.width == 320
    assert cfg.lugre.sigma1 == (1.0, 2.0) and all(type(x) is float for x in cfg.lugre.sigma1)
    assert cfg == StationConfig.from_params(
        {"jr3": {"noise_enabled": False}, "camera": {"width": 320}, "lugre": {"sigma1": [1, 2]}}
    )
    assert dataclasses.replace(cfg, jr3=StationConfig().jr3, camera=StationConfig().camera) == (
        StationConfig.from_params({"lugre.sigma1": [1.0, 2.0]})
    )
    eih = EyeInHandConfig.from_params({"target.size": 0.3, "camera.focal_px": 500})
    assert eih.target.size == 0.3 and eih.camera.focal_px == 500.0
    assert eih.target.marker_size == EyeInHandConfig().target.marker_size


@pytest.mark.parametrize(
    ("cls", "p"),
    [(cls, p) for cls in CONFIGS for p in _ranged(cls)],
    ids=[f"{cls.__name__}-{p.name}" for cls in CONFIGS for p in _ranged(cls)],
)
def test_a_value_out_of_range_names_its_dotted_key(cls: type, p: P) -> None:
    bad = _beyond(p)
    name = re.escape(p.name)
    with pytest.raises(SpecError, match=rf"^{name}: value .* is outside"):
        cls.from_params({p.name: bad})
    with pytest.raises(ValueError, match=rf"^{name}\b"):
        _with(cls(), p.name, bad).validate()
    head, _, rest = p.name.partition(".")
    if rest:  # the nested config on its own (as LuGre, JR3 and the cameras validate theirs)
        with pytest.raises(ValueError, match=rf"^{name}\b"):
            _with(getattr(cls(), head), rest, bad).validate(head)


@pytest.mark.parametrize(
    ("cls", "key", "value", "words"),
    [
        (StationConfig, "jr3.nope", 1, "jr3.nope: not a parameter"),
        (StationConfig, "n_substeps", 2.0, "n_substeps: expected an integer"),
        (StationConfig, "contact.viscous_enabled", 1, "contact.viscous_enabled: expected true"),
        (StationConfig, "contact.coulomb", "pyramidal", "contact.coulomb: 'pyramidal'"),
        (StationConfig, "dt", 0.004, "dt / n_substeps"),  # cross-field: kept
        (StationConfig, "tau_limit", [0.0, 3.82], "tau_limit entries must be in"),
        (StationConfig, "wall_span", [-0.04, -0.34], "wall_span must be"),
        (StationConfig, "lugre.Fs", [0.1, 0.12], "lugre.Fs must be >= lugre.Fc"),
        (StationConfig, "lugre.sigma0", [0.0, 200.0], "lugre.sigma0 entries must be"),
        (StationConfig, "camera.h", 0.0, "camera.h must be"),
        (StationConfig, "initial_q", [0.1], "initial_q: expected 2 values"),
        (EyeInHandConfig, "target.marker_size", 0.5, r"target.marker_size must be in \[0.1"),
        (EyeInHandConfig, "camera.focal_px", 50.0, "camera.focal_px must give"),
        (EyeInHandConfig, "goal_position", [0.45, 0.0, -0.5], "goal_position/goal_rotvec"),
        (EyeInHandConfig, "render", 1, "render: expected true or false"),
    ],
)
def test_type_and_cross_field_checks_name_the_key(
    cls: type, key: str, value: Any, words: str
) -> None:
    with pytest.raises(ValueError, match=words):
        cls.from_params({key: value})
    if not key.endswith("nope"):
        with pytest.raises(ValueError, match=words.split(":")[0].split(" ")[0]):
            _with(cls(), key, value).validate()


def test_from_dict_keeps_its_semantics() -> None:
    """from_dict (YAML, Python dicts, the renderer's copy) takes integral floats for integers
    and says which key was given twice; from_params takes the ROS parameters as they are."""
    d = {"n_substeps": 2.0, "jr3": {"noise_enabled": False}, "contact.b_t": 1}
    cfg = StationConfig.from_dict(d)
    assert cfg.n_substeps == 2 and cfg.jr3.noise_enabled is False and cfg.contact.b_t == 1.0
    assert (
        StationConfig.from_dict(cfg.to_dict()) == cfg == StationConfig.from_params(cfg.to_params())
    )
    with pytest.raises(ValueError, match="twice"):
        StationConfig.from_dict({"jr3.noise_enabled": True, "jr3": {"noise_enabled": False}})
    with pytest.raises(ValueError, match="unknown key 'nope'"):
        EyeInHandConfig.from_dict({"nope": 1})


# ------------------------------------------------------------------------------ initial_q
def test_initial_q_is_the_graphs() -> None:
    """One default: the start the sim node has always used (config/sim.yaml's, the paper's
    task start, the tip in free space at (u, v) = (230, 100) px), so the running graph, the
    in-process episode and a bare StationConfig() agree."""
    from visforce_sim.station import Station

    yaml_q = read_params_file(ROOT / "config" / "sim.yaml", "sim")["initial_q"]
    assert StationConfig().initial_q == (-2.0866, 2.3787) == tuple(yaml_q)
    st = Station(StationConfig())
    gt = st.ground_truth()
    assert not gt.in_contact and st.wall.gap(gt.tip) > 0.05
    u, v = gt.marker_pixel
    assert abs(u - 230.0) < 1.0 and abs(v - 100.0) < 1.0


# ------------------------------------------------------------------------------ the nodes
def _names(params: list[P]) -> list[str]:
    return [p.name for p in params]


def test_sim_node_params_are_the_station_table_and_its_own() -> None:
    from visforce_sim import sim_node

    spec = StationConfig.params()
    names = _names(sim_node.PARAMS)
    assert len(names) == len(set(names)), "a parameter declared twice"
    assert [p for p in sim_node.PARAMS if p.name in _names(spec)] == spec
    own = set(_names(sim_node.COMMON_PARAMS)) | {"seed", "safe.damping"}
    assert set(names) - set(_names(spec)) == own
    # the values the node declared before the table existed
    before = {
        "initial_q": (-2.0866, 2.3787),
        "jr3.noise_enabled": True,
        "jr3.force_noise_std": 0.05,
        "jr3.torque_noise_std": 0.0025,
        "jr3.bias_enabled": True,
        "jr3.force_bias_max": 1.0,
        "jr3.torque_bias_max": 0.05,
        "jr3.filter_cutoff_hz": 0.0,
        "lugre.enabled": True,
        "contact.b_t": 2.0,
        "contact.mu": 0.15,
        "contact.coulomb": "applied",
        "contact.v_slip": 0.002,
    }
    declared = {p.name: p.default for p in sim_node.PARAMS}
    assert {k: declared[k] for k in before} == before
    defaults = {p.name: p.default for p in sim_node.STATION_PARAMS}
    assert StationConfig.from_params(defaults) == StationConfig()
    sim_node.fixed_dt(defaults)
    with pytest.raises(ValueError, match=r"^dt: the sim node steps at a fixed 0.001 s"):
        sim_node.fixed_dt({**defaults, "dt": 0.002})


def test_eih_sim_node_params_are_the_station_table_and_its_own() -> None:
    from visforce_sim import eih_sim_node, sim_node
    from visforce_sim.eih_sim_node import EyeInHandSimNode

    spec = EyeInHandConfig.params()
    names = _names(eih_sim_node.PARAMS)
    assert len(names) == len(set(names)), "a parameter declared twice"
    assert [p for p in eih_sim_node.PARAMS if p.name in _names(spec)] == spec
    own = set(_names(sim_node.COMMON_PARAMS)) | {"start_from", "initial_pose_error"}
    assert set(names) - set(_names(spec)) == own
    before = {
        "initial_q": GOAL_Q,
        "acceleration_limits": (10.0,) * 6,
        "velocity_limits": VELOCITY_LIMITS,
        "camera.focal_px": 400.0,
        "target.position": (0.60, -0.19, 0.005),
        "target.rotvec": (0.0, 0.0, math.radians(-150.0)),
        "target.size": 0.2,
        "target.marker_size": 0.07,
    }
    declared = {p.name: p.default for p in eih_sim_node.PARAMS}
    assert {k: declared[k] for k in before} == before
    # the core's config: initial_q only for a start from q, render only with the camera on
    values = {p.name: list(p.default) if p.is_array else p.default for p in eih_sim_node.PARAMS}
    cfg = EyeInHandSimNode._station_config(None, values)  # type: ignore[arg-type]
    assert "initial_q" not in cfg and cfg["render"] is True
    assert EyeInHandConfig.from_params(cfg) == EyeInHandConfig()
    q0 = [0.1, -0.2, 1.7, 0.3, 1.1, -0.4]
    values.update({"start_from": "q", "initial_q": q0, "camera.enabled": False})
    cfg = EyeInHandSimNode._station_config(None, values)  # type: ignore[arg-type]
    assert cfg["initial_q"] == q0 and cfg["render"] is False
    assert EyeInHandConfig.from_params(cfg).initial_q == tuple(q0)
    with pytest.raises(ValueError, match="^dt:"):
        EyeInHandSimNode._station_config(None, {**values, "dt": 0.002})  # type: ignore[arg-type]
