"""The eye-in-hand control side's parameter tables: ServoConfig (the laws of Gans et al.) and
MapperConfig (eq. 3's camera twist to joint velocities), and the servo and arm nodes' PARAMS
built from them.

For each: ``from_params`` inverts ``to_params``; a value outside a range is refused naming
it; the node declares the table (the servo: its gains once per law, ``use_ids`` in its ROS
form) plus its own parameters, with the defaults it had before the table existed.

Importing a node module imports rclpy, but no node is created.
"""

from __future__ import annotations

import dataclasses
import re
from typing import Any

import pytest

from visforce_control.arm import MapperConfig
from visforce_control.servo.session import ServoConfig
from visforce_runtime.spec import P, SpecError

pytestmark = pytest.mark.unit

CONFIGS = [ServoConfig, MapperConfig]
#: ServoConfig.RANGES as it was written out before the table existed
SERVO_RANGES = {
    "k": (1e-3, 100.0),
    "k_xi": (1e-3, 1000.0),
    "k_v": (0.0, 100.0),
    "gamma_theta": (0.0, 1000.0),
    "gamma_d": (0.0, 1000.0),
    "d_star": (1e-3, 100.0),
    "theta0": (1e-3, 1000.0),
    "d_star0": (1e-3, 100.0),
    "min_points": (4, 1000),
    "max_speed_m_s": (1e-3, 10.0),
    "max_rate_rad_s": (1e-3, 20.0),
    "max_gap_s": (1e-3, 10.0),
}


def _beyond(p: P) -> Any:
    return int(p.hi) + 1 if isinstance(p.default, int) else p.hi + max(abs(p.hi) * 1e-2, 1e-3)


def _ranged(cls: type) -> list[P]:
    return [p for p in cls.params() if p.hi is not None]


@pytest.mark.parametrize("cls", CONFIGS)
def test_from_params_inverts_to_params(cls: type) -> None:
    assert cls.from_params(cls().to_params()) == cls()
    other = {
        ServoConfig: {"method": "pbvs", "k": 0.5, "min_points": 5, "use_ids": [0, 5, 11, 14, 2]},
        MapperConfig: {"max_damping": 0.1, "limit_margin_rad": 0.0},
    }[cls]
    cfg = cls.from_params(other)
    assert cfg != cls() and all(cfg.to_params()[k] == v for k, v in other.items())
    assert cls.from_params(cfg.to_params()) == cfg


def test_servo_ranges_come_from_the_table() -> None:
    assert ServoConfig.RANGES == SERVO_RANGES
    assert ServoConfig().use_ids == () and ServoConfig.from_params({"use_ids": []}).use_ids == ()


@pytest.mark.parametrize(
    ("cls", "p"),
    [(cls, p) for cls in CONFIGS for p in _ranged(cls)],
    ids=[f"{cls.__name__}-{p.name}" for cls in CONFIGS for p in _ranged(cls)],
)
def test_a_value_out_of_range_names_its_key(cls: type, p: P) -> None:
    bad = _beyond(p)
    with pytest.raises(SpecError, match=rf"^{re.escape(p.name)}: value .* is outside"):
        cls.from_params({p.name: bad})
    with pytest.raises(ValueError, match=rf"^{re.escape(p.name)}\b"):
        dataclasses.replace(cls(), **{p.name: bad}).validate()


@pytest.mark.parametrize(
    ("cfg", "words"),
    [
        (ServoConfig(method="vs3d"), "method: 'vs3d' is not one of"),
        (ServoConfig(min_points=4.0), "min_points: expected an integer"),  # type: ignore
        (ServoConfig(homography_all_points=1), "homography_all_points: expected true"),
        (ServoConfig(k=2.0, k_v=0.6), r"k_v: 0.6 violates eq. \(33\)"),
        (MapperConfig(max_damping=True), "max_damping: expected a number"),  # type: ignore
        (MapperConfig(limit_margin_rad=float("nan")), "limit_margin_rad: value nan"),
    ],
)
def test_type_and_cross_field_checks_name_the_field(cfg: Any, words: str) -> None:
    with pytest.raises(ValueError, match=words):
        cfg.validate()


def test_mapper_fields_keep_their_order() -> None:
    """sipvs_episode builds MapperConfig positionally."""
    assert MapperConfig(0.1, 0.2, 0.3) == MapperConfig(
        manipulability_threshold=0.1, max_damping=0.2, limit_margin_rad=0.3
    )


# ------------------------------------------------------------------------------ the nodes
def test_servo_node_params_are_the_servo_table() -> None:
    from visforce_control import servo_node

    declared = {p.name: p for p in servo_node.PARAMS}
    assert len(declared) == len(servo_node.PARAMS), "a parameter declared twice"
    gains = {g for gs in servo_node.GAIN_KEYS.values() for g in gs}
    assert gains == {"k", "k_xi", "k_v", "gamma_theta", "gamma_d"}
    expected = set()
    for s in ServoConfig.params():
        if s.name in gains:  # one per law that has it, the law's name in front
            for m, gs in servo_node.GAIN_KEYS.items():
                if s.name in gs:
                    d = declared[f"{m}.{s.name}"]
                    assert d == dataclasses.replace(
                        s, name=d.name, description=f"{m}: {s.description}"
                    )
                    expected.add(d.name)
        elif s.name == "use_ids":  # [-1]: all (a ROS array cannot default to empty)
            d = declared["use_ids"]
            assert d.default == [-1] and (d.lo, d.hi) == (-1, 100000)
            expected.add("use_ids")
        else:
            assert declared[s.name] == s, s.name
            expected.add(s.name)
    own = {"goal_file", "save_goal_file", "teach_first_frame", "frame_id"}
    assert set(declared) == expected | own
    # the defaults the node declared before: ServoConfig's (gains the same for every law)
    assert all(declared[f"{m}.k"].default == 1.2 for m in servo_node.GAIN_KEYS)
    assert declared["sipvs.gamma_d"].default == 1.0 and declared["ibvs.k_v"].default == 0.4


def test_arm_node_params_are_the_mapper_table_and_its_own() -> None:
    from visforce_control import arm_node

    names = [p.name for p in arm_node.PARAMS]
    assert len(names) == len(set(names)), "a parameter declared twice"
    spec = MapperConfig.params()
    assert [p for p in arm_node.PARAMS if p.name in {s.name for s in spec}] == spec
    assert set(names) - {s.name for s in spec} == {
        "clock_mode",
        "joint_names",
        "robot_description_file",
        "camera_frame",
        "velocity_limit",
        "servo_delay_s",
        "sync_timeout_s",
        "twist_timeout_s",
        "joint_limit_policy",
        "limit_tolerance_rad",
    }
    defaults = {p.name: p.default for p in arm_node.PARAMS}
    assert (
        defaults["manipulability_threshold"],
        defaults["max_damping"],
        defaults["limit_margin_rad"],
    ) == (0.02, 0.05, 0.02)
