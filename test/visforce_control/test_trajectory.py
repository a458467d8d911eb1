"""Unit tests of the trajectory designer core (visforce_control.trajectory): smoothness, the
paper's task timings, and that every validation failure names its field (no ROS)."""

from __future__ import annotations

import copy
import math
import time
from pathlib import Path

import pytest
import yaml

from visforce_control.trajectory import (
    MAX_HOLD_S,
    PHASE_APPROACH,
    PHASE_CONSTRAINED,
    PHASE_FREE,
    PHASE_IDLE,
    Limits,
    Task,
    TaskError,
    blend,
    extrapolate,
    idle_sample,
)

pytestmark = pytest.mark.unit
ROOT = Path(__file__).resolve().parents[2]
PAPER = (ROOT / "config" / "tasks" / "paper_constrained.yaml").read_text()
START = (230.0, 100.0)  # where the sim's tool tip starts


# a four-segment task for the validation tests (their segment indices refer to it)
FOUR = """
task:
  name: four_segments
  surface: {v_px: 136.0, tolerance_px: 0.5, overshoot_max_px: 3.0}
  start: current
  segments:
    - {name: approach, type: free, duration_s: 3.0, to: [230.0, 136.0]}
    - {name: settle, type: approach, duration_s: 2.0, to: [230.0, 136.0]}
    - {name: push_out, type: constrained, duration_s: 3.0, to: [299.0, 136.0],
       force_N: [0.0, 5.0]}
    - {name: push_back, type: constrained, duration_s: 4.0, to: [230.0, 136.0],
       force_N: [5.0, 7.5]}
"""


def paper_doc() -> dict:
    """The four-segment task as a document, for editing."""
    return yaml.safe_load(FOUR)


@pytest.fixture(scope="module")
def paper():
    return Task.from_yaml(PAPER).bind(START)


def test_phase_constants_match_the_message() -> None:
    from visforce_msgs.msg import VisualForceTrajectory as M

    assert (PHASE_IDLE, PHASE_FREE, PHASE_APPROACH, PHASE_CONSTRAINED) == (
        M.PHASE_IDLE,
        M.PHASE_FREE,
        M.PHASE_APPROACH,
        M.PHASE_CONSTRAINED,
    )


def test_blend_is_the_quintic_and_its_derivatives() -> None:
    for tau in (0.1, 0.37, 0.5, 0.9):
        s, ds, dds = blend(tau)
        assert s == pytest.approx(10 * tau**3 - 15 * tau**4 + 6 * tau**5, abs=1e-12)
        h = 1e-6
        assert ds == pytest.approx((blend(tau + h)[0] - blend(tau - h)[0]) / (2 * h), rel=1e-6)
        fd = (blend(tau + h)[1] - blend(tau - h)[1]) / (2 * h)
        assert dds == pytest.approx(fd, rel=1e-5, abs=1e-6)
    assert blend(0.0) == (0.0, 0.0, 0.0) and blend(1.0) == (1.0, 0.0, 0.0)


def test_paper_task_timings(paper) -> None:
    task = paper.task
    assert task.name == "paper_constrained" and paper.duration_s == 12.0
    times = (0.0, 2.4, 2.5, 3.4, 3.5, 4.9, 5.0, 7.9, 8.0, 11.9, 12.0)
    assert [paper.sample(t).phase for t in times] == [1, 1, 2, 2, 2, 2, 3, 3, 3, 3, 3]
    s0 = paper.sample(0.0)
    assert s0.x_sd == START and s0.x_sd_dot == (0.0, 0.0) and s0.lambda_d == 0.0
    # free motion stops 1.4 px short of the surface, the approach 0.1 px short, then on it
    assert paper.sample(2.5).x_sd == pytest.approx((230.0, 134.6), abs=1e-12)
    assert paper.sample(3.5).x_sd == pytest.approx((230.0, 135.9), abs=1e-12)
    s5 = paper.sample(5.0)
    assert s5.x_sd == pytest.approx((230.0, 136.0), abs=1e-12) and s5.lambda_d == 0.0
    s8 = paper.sample(8.0)
    assert s8.x_sd == pytest.approx((299.0, 136.0), abs=1e-12)
    assert s8.lambda_d == pytest.approx(5.0, abs=1e-12)
    s12 = paper.sample(12.0)
    assert s12.x_sd == (230.0, 136.0) and s12.lambda_d == 7.5
    assert paper.sample(6.5).lambda_d == pytest.approx(2.5)  # the blend's midpoint
    assert paper.sample(10.0).x_sd[0] == pytest.approx((299 + 230) / 2)
    late = paper.sample(30.0)  # after the end: hold it, same phase, zero rates
    assert late.phase == PHASE_CONSTRAINED and late.x_sd == (230.0, 136.0)
    assert late.x_sd_dot == late.x_sd_ddot == (0.0, 0.0) and late.lambda_d_dot == 0.0
    assert late.lambda_d == 7.5
    for t in (0.0, 2.5, 3.5, 5.0, 8.0, 12.0):  # every junction is at rest
        s = paper.sample(t)
        assert max(map(abs, s.x_sd_dot + s.x_sd_ddot)) < 1e-9 and abs(s.lambda_d_dot) < 1e-9


def _flat(s) -> list[float]:
    return [*s.x_sd, *s.x_sd_dot, *s.x_sd_ddot, s.lambda_d, s.lambda_d_dot]


def test_c2_continuity_at_junctions_and_bounded_jerk(paper) -> None:
    eps = 1e-7
    for tj in (2.5, 3.5, 5.0, 8.0, 12.0):
        before, after = paper.sample(tj - eps), paper.sample(tj + eps)
        for a, b in zip(_flat(before), _flat(after), strict=True):
            assert abs(a - b) < 1e-4, (tj, _flat(before), _flat(after))
    # derivatives are the derivatives: finite differences of x and lambda match, and the
    # jerk (difference of accelerations) is bounded everywhere, across junctions too
    h = 1e-4
    jerk_max = 0.0
    t = h
    while t < 12.5:
        sm, s, sp = paper.sample(t - h), paper.sample(t), paper.sample(t + h)
        for i in range(2):
            assert (sp.x_sd[i] - sm.x_sd[i]) / (2 * h) == pytest.approx(s.x_sd_dot[i], abs=1e-3)
            assert (sp.x_sd_dot[i] - sm.x_sd_dot[i]) / (2 * h) == pytest.approx(
                s.x_sd_ddot[i], abs=1e-2
            )
            jerk_max = max(jerk_max, abs(sp.x_sd_ddot[i] - sm.x_sd_ddot[i]) / (2 * h))
        assert (sp.lambda_d - sm.lambda_d) / (2 * h) == pytest.approx(s.lambda_d_dot, abs=1e-4)
        t += 0.01
    # the quintic's jerk peaks at 60 |dx| / T^3: 60 * 69 / 27 = 153 px/s^3 on push_out
    assert jerk_max < 60 * 69 / 27 + 1.0, jerk_max


def test_explicit_start_and_endpoints_exact() -> None:
    doc = paper_doc()
    doc["task"]["start"] = [250.0, 90.0]
    traj = Task.from_dict(doc).bind((1.0, 2.0))  # an explicit start ignores the argument
    assert traj.start == (250.0, 90.0) and traj.sample(0.0).x_sd == (250.0, 90.0)
    assert traj.sample(3.0).x_sd == (230.0, 136.0)
    assert traj.sample(-1.0).x_sd == (250.0, 90.0)


def test_start_current_needs_a_position_and_checks_it() -> None:
    task = Task.from_yaml(PAPER)
    assert task.starts_at_current
    with pytest.raises(TaskError, match="unknown") as err:
        task.bind(None)
    assert err.value.field == "start"
    with pytest.raises(TaskError, match=r"start: .*outside the 640x480 image"):
        task.bind((-5.0, 100.0))


def test_idle_sample() -> None:
    s = idle_sample(None)
    assert s.phase == PHASE_IDLE and s.x_sd == (0.0, 0.0) and s.lambda_d == 0.0
    assert idle_sample((3, 4)).x_sd == (3.0, 4.0)


def test_extrapolate_is_a_second_order_hold(paper) -> None:
    # mid push_out (5-8 s): 4 ms ahead the hold is off by O(jerk dt^3 / 6) only
    for t in (5.7, 6.5, 9.3):
        s, later = paper.sample(t), paper.sample(t + 0.004)
        e = extrapolate(s, 0.004)
        assert e.phase == s.phase and e.x_sd != s.x_sd
        assert max(abs(a - b) for a, b in zip(e.x_sd, later.x_sd, strict=True)) < 1e-4
        assert max(abs(a - b) for a, b in zip(e.x_sd_dot, later.x_sd_dot, strict=True)) < 0.05
        assert abs(e.lambda_d - later.lambda_d) < 1e-3
        # a plain zero-order hold would be off by the motion of 4 ms
        assert abs(s.x_sd[0] - later.x_sd[0]) > 100 * abs(e.x_sd[0] - later.x_sd[0])
    assert extrapolate(paper.sample(6.0), -1.0) == paper.sample(6.0)
    far = extrapolate(paper.sample(6.0), 10.0)  # clamped to MAX_HOLD_S
    assert far == extrapolate(paper.sample(6.0), MAX_HOLD_S)
    idle = idle_sample((1.0, 2.0))
    assert extrapolate(idle, 0.01) == idle


def _edit(path: str, value):
    """The paper task with the field at ``path`` (dotted, [i] for lists) set to ``value``
    (``...`` deletes it)."""
    doc = paper_doc()
    keys = path.replace("[", ".").replace("]", "").split(".")
    node = doc
    for k in keys[:-1]:
        node = node[int(k)] if k.isdigit() else node[k]
    last = int(keys[-1]) if keys[-1].isdigit() else keys[-1]
    if value is ...:
        del node[last]
    else:
        node[last] = value
    return doc


BAD = [
    # (edit path, value, expected field, text in the message)
    ("task.segments[2].to", [700.0, 136.0], "task.segments[2].to", "outside the 640x480 image"),
    ("task.segments[0].to", [230.0, -1.0], "task.segments[0].to", "outside the 640x480 image"),
    ("task.segments[1].duration_s", 0.0, "task.segments[1].duration_s", "must be > 0"),
    ("task.segments[1].duration_s", -2, "task.segments[1].duration_s", "must be > 0"),
    ("task.segments[1].duration_s", "2 s", "task.segments[1].duration_s", "expected a number"),
    ("task.segments[1].duration_s", True, "task.segments[1].duration_s", "expected a number"),
    ("task.segments[1].duration_s", math.nan, "task.segments[1].duration_s", "finite"),
    ("task.segments[0].type", "jump", "task.segments[0].type", "'jump' is not one of"),
    ("task.segments[0].to", [230.0], "task.segments[0].to", "expected a list of 2 numbers"),
    ("task.segments[0].to", [230.0, "x"], "task.segments[0].to[1]", "expected a number"),
    ("task.segments[0].durations", 1.0, "task.segments[0]", "unknown key 'durations'"),
    ("task.colour", "red", "task", "unknown key 'colour'"),
    ("task.surface.width_px", 3.0, "task.surface", "unknown key 'width_px'"),
    ("task.segments[0].duration_s", ..., "task.segments[0].duration_s", "is required"),
    ("task.name", "", "task.name", "non-empty string"),
    ("task.start", "here", "task.start", "expected 'current' or [u, v]"),
    ("task.start", [700.0, 100.0], "task.start", "outside the 640x480 image"),
    ("task.segments", [], "task.segments", "non-empty list"),
    ("task.surface.v_px", 900.0, "task.surface.v_px", "outside the image rows"),
    ("task.surface.tolerance_px", -1.0, "task.surface.tolerance_px", "outside [0, 50]"),
    # reach: u = 330 on the surface is 0.055 m from the base, inside the inner limit
    ("task.segments[2].to", [330.0, 136.0], "task.segments[2].to", "out of reach"),
    # u = 320 on the surface: r = 0.077 m, also unreachable; far corner r = 0.92 m
    ("task.segments[0].to", [0.0, 0.0], "task.segments[0].to", "out of reach"),
    # constrained segments on the surface; nothing deeper than the overshoot
    ("task.segments[2].to", [299.0, 130.0], "task.segments[2].to", "not on the surface line"),
    ("task.segments[0].to", [230.0, 140.0], "task.segments[0].to", "inside the surface"),
    ("task.segments[2].force_N", [0.0, -1.0], "task.segments[2].force_N[1]", "outside [0, 15"),
    ("task.segments[2].force_N", [0.0, 50.0], "task.segments[2].force_N[1]", "outside [0, 15"),
    ("task.segments[2].force_N", ..., "task.segments[2].force_N", "required for a constrained"),
    ("task.segments[3].force_N", [4.0, 7.5], "task.segments[3].force_N[0]", "continuous"),
    ("task.segments[2].force_N", [1.0, 5.0], "task.segments[2].force_N[0]", "continuous"),
    ("task.segments[0].force_N", [0.0, 1.0], "task.segments[0].force_N", "only constrained"),
    ("task.surface", ..., "task.segments[1].type", "needs task.surface"),
]


@pytest.mark.parametrize("path,value,field,text", BAD, ids=[f"{b[0]}={b[1]!r}" for b in BAD])
def test_each_validation_failure_names_its_field(path, value, field, text) -> None:
    with pytest.raises(TaskError) as err:
        Task.from_dict(_edit(path, value))
    assert err.value.field == field, str(err.value)
    assert str(err.value).startswith(field + ": ") and text in str(err.value), str(err.value)


def test_path_through_the_singularity_region_is_rejected() -> None:
    # both ends are fine (|sin q2| ~ 0.65) but the straight line between them passes near the
    # base, where the elbow folds (r < |l1 - l2| + margin), or with a lower margin, near
    # q2 = pi where |sin q2| < 0.05
    doc = paper_doc()
    doc["task"]["segments"].append({"type": "free", "duration_s": 2.0, "to": [480.0, 100.0]})
    doc["task"]["segments"][3]["force_N"] = [5.0, 0.0]
    with pytest.raises(TaskError, match=r"the path from \(230.0, 136.0\) to \(480.0, 100.0\)"):
        Task.from_dict(doc)
    with pytest.raises(TaskError) as err:
        Task.from_dict(doc, Limits(reach_margin_m=0.0))
    assert err.value.field == "task.segments[4]" and "singularity" in str(err.value)
    # a path along the outer rim: r of the far point near l1 + l2
    doc = paper_doc()
    doc["task"]["start"] = [230.0, 100.0]
    doc["task"]["segments"][0]["to"] = [10.0, 10.0]  # r = 0.77 m > 0.695
    with pytest.raises(TaskError, match="out of reach") as err:
        Task.from_dict(doc)
    assert err.value.field == "task.segments[0].to"


def test_force_must_end_at_zero_before_free_motion() -> None:
    doc = paper_doc()
    doc["task"]["segments"].append({"type": "free", "duration_s": 2.0, "to": [230.0, 120.0]})
    with pytest.raises(TaskError, match="end the constrained segment at 0 N") as err:
        Task.from_dict(doc)
    assert err.value.field == "task.segments[4].type"
    doc["task"]["segments"][3]["force_N"] = [5.0, 0.0]
    traj = Task.from_dict(doc).bind(START)
    assert traj.sample(14.0).x_sd == (230.0, 120.0) and traj.sample(14.0).phase == PHASE_FREE


def test_constrained_start_must_be_on_the_surface() -> None:
    doc = paper_doc()
    doc["task"]["segments"][1]["to"] = [230.0, 120.0]  # settle above the surface
    with pytest.raises(TaskError, match="must start on the surface") as err:
        Task.from_dict(doc)
    assert err.value.field == "task.segments[2]"


def test_yaml_errors() -> None:
    with pytest.raises(TaskError, match=r"^yaml: not valid YAML at line 2, column 9"):
        Task.from_yaml("task:\n  name: : x\n")
    with pytest.raises(TaskError, match=r"^yaml: the document is empty"):
        Task.from_yaml("")
    with pytest.raises(TaskError, match=r"^\(document\): expected a mapping"):
        Task.from_yaml("- 1\n- 2\n")
    with pytest.raises(TaskError, match=r"^task.segments: expected a non-empty list"):
        Task.from_yaml("task: {name: a, segments: 3}")


def test_validation_does_not_mutate_and_is_quick() -> None:
    doc = paper_doc()
    before = copy.deepcopy(doc)
    t0 = time.perf_counter()
    Task.from_dict(doc)
    assert time.perf_counter() - t0 < 0.5
    assert doc == before
