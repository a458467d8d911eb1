"""The trackers' parameter tables: TrackerConfig (the tool-tip marker of Dean-Leon et al.,
section X-A) and PointTrackerConfig (the ArUco corners of the eye-in-hand target), and the
tracker nodes' PARAMS built from them.

For each: ``from_params`` inverts ``to_params``; a value outside a range is refused naming
it, through ``from_params`` and through ``validate``; the node declares exactly the table
plus its own parameters, with the defaults it had before the table existed.

Importing a node module imports rclpy, but no node is created.
"""

from __future__ import annotations

import dataclasses
import re
from typing import Any

import pytest

from visforce_runtime.spec import P, SpecError
from visforce_vision.marker_tracker import TrackerConfig
from visforce_vision.point_tracker import PointTrackerConfig

pytestmark = pytest.mark.unit

CONFIGS = [TrackerConfig, PointTrackerConfig]
#: the node parameters as they were declared before the tables: name -> (default, lo, hi)
BEFORE = {
    TrackerConfig: {
        "h_lo": (170, 0, 179),
        "h_hi": (10, 0, 179),
        "s_min": (120, 0, 255),
        "v_min": (120, 0, 255),
        "mono_min": (200, 0, 255),
        "weight_floor": (20, 0, 254),
        "min_area": (6, 1, 100000),
        "roi_size": (64, 8, 4096),
        "expected_area_px": (0.0, 0.0, 1e6),
    },
    PointTrackerConfig: {
        "marker_ids": ((0, 1, 2, 3), 0, 999),
        "dictionary": ("DICT_4X4_50", None, None),
        "win_size": (15, 5, 101),
        "pyr_levels": (3, 0, 8),
        "lk_iterations": (30, 1, 1000),
        "lk_epsilon": (0.01, 1e-6, 10.0),
        "lk_min_eig": (1e-4, 0.0, 1.0),
        "fb_max_px": (0.5, 1e-3, 1000.0),
        "motion_max_px": (1.0, 0.0, 1000.0),
        "border_px": (3, 0, 100),
        "redetect_period": (5, 0, 100000),
        "lost_redetect_period": (1, 1, 100000),
        "replace_px": (0.05, 0.0, 1000.0),
        "refine_edges": (True, None, None),
        "edge_max_shift_px": (2.0, 0.01, 100.0),
    },
}


def _beyond(p: P) -> Any:
    first = p.default[0] if p.is_array else p.default
    v = int(p.hi) + 1 if isinstance(first, int) else p.hi + max(abs(p.hi) * 1e-2, 1e-3)
    return [v, *p.default[1:]] if p.is_array else v


def _ranged(cls: type) -> list[P]:
    return [p for p in cls.params() if p.hi is not None]


@pytest.mark.parametrize("cls", CONFIGS)
def test_from_params_inverts_to_params(cls: type) -> None:
    assert cls.from_params(cls().to_params()) == cls()
    other = {
        TrackerConfig: {"h_lo": 160, "roi_size": 40, "expected_area_px": 50},
        PointTrackerConfig: {"marker_ids": [2, 0], "dictionary": "DICT_5X5_100", "win_size": 21},
    }[cls]
    cfg = cls.from_params(other)
    assert cfg != cls() and all(cfg.to_params()[k] == v for k, v in other.items())
    assert cls.from_params(cfg.to_params()) == cfg
    assert type(cfg.to_params()[next(iter(other))]) is type(next(iter(other.values())))


@pytest.mark.parametrize(
    ("cls", "p"),
    [(cls, p) for cls in CONFIGS for p in _ranged(cls)],
    ids=[f"{cls.__name__}-{p.name}" for cls in CONFIGS for p in _ranged(cls)],
)
def test_a_value_out_of_range_names_its_key(cls: type, p: P) -> None:
    bad = _beyond(p)
    with pytest.raises(SpecError, match=rf"^{re.escape(p.name)}: value .* is outside"):
        cls.from_params({p.name: bad})
    bad = tuple(bad) if isinstance(bad, list) else bad
    with pytest.raises(ValueError, match=rf"^{re.escape(p.name)}\b"):
        dataclasses.replace(cls(), **{p.name: bad}).validate()


@pytest.mark.parametrize(
    ("cfg", "words"),
    [
        (TrackerConfig(s_min=120.0), "s_min: expected an integer"),  # type: ignore
        (TrackerConfig(expected_area_px=float("inf")), "expected_area_px: value inf"),
        (PointTrackerConfig(win_size=16), "win_size: 16 must be odd"),
        (PointTrackerConfig(replace_px=True), "replace_px: expected a number"),  # type: ignore
        (PointTrackerConfig(marker_ids=(0, 50)), "marker_ids: 50 is not a marker of"),
        (PointTrackerConfig(dictionary="DICT_9X9_1"), "dictionary: 'DICT_9X9_1' is not one"),
    ],
)
def test_type_and_cross_field_checks_name_the_field(cfg: Any, words: str) -> None:
    with pytest.raises(ValueError, match=words):
        cfg.validate()


@pytest.mark.parametrize(
    ("module", "cls", "own"),
    [
        ("visforce_vision.tracker_node", TrackerConfig, {"marker_id", "debug_image"}),
        ("visforce_vision.point_tracker_node", PointTrackerConfig, {"debug_image"}),
    ],
)
def test_node_params_are_the_table_and_its_own(module: str, cls: type, own: set) -> None:
    import importlib

    node = importlib.import_module(module)
    names = [p.name for p in node.PARAMS]
    assert len(names) == len(set(names)), "a parameter declared twice"
    spec = cls.params()
    assert [p for p in node.PARAMS if p.name in {s.name for s in spec}] == spec
    assert set(names) - {s.name for s in spec} == own | {"sched_priority"}
    assert {s.name for s in spec} == node.CONFIG_KEYS
    declared = {p.name: (p.default, p.lo, p.hi) for p in node.PARAMS}
    assert {k: declared[k] for k in BEFORE[cls]} == BEFORE[cls]
    node_defaults = {p.name: p.default for p in node.PARAMS}
    assert cls.from_params(node_defaults, strict=False) == cls()
