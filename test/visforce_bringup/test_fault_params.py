"""Fault injection for parameters: every parameter of every visforce node refuses every bad
value sent through the real ROS parameter service (what ``visforce param set`` uses).

Each node is constructed once per test (camera and rendering off where a parameter allows).
Then, for every spec in the node's own ``PARAMS`` list (not a hand-written list), these are
sent one at a time to ``<node>/set_parameters``:

* out of range: below ``lo`` and above ``hi`` (integers: also the int64 ends); for arrays one
  element out of range, and a wrong length (one more, one fewer);
* NaN, +Inf and -Inf for every double and double array (in one element);
* the wrong type: a string for a number, a number for a string, a bool for a double, an
  array for a scalar and a scalar for an array, a double array for a string array, ...,
  and a set without a value (``param delete``);
* empty values: ``''`` for strings with choices, ``[]`` for arrays with a fixed length;
* a value not among ``choices``;
* for read-only parameters, also a perfectly valid value.

Each attempt must be rejected (``successful`` False) with a reason that names the parameter,
and afterwards the value read back through ``<node>/get_parameters`` and the node's own
``node.p[name]`` must be the ones from before. After that sweep, Hypothesis draws further bad
values of the same kinds (any magnitude below/above the range, any text outside the choices,
any wrong length, ...) for randomly chosen parameters.

Empty values that are accepted on purpose: an empty string or array is a value of a
parameter exactly when that parameter's default is empty, where the description gives "empty"
its meaning ("none", "default", "all"). These are (sets of them must succeed):

* arm ``robot_description_file`` (empty: the simulator's TX90; read-only, so still refused);
* designer ``task_file`` (empty: the installed paper task; read-only, so still refused);
* servo ``goal_file`` (empty: teach with servo/teach_goal), ``save_goal_file`` (empty: do
  not save the taught goal);
* sim and eye-in-hand sim ``lockstep.wait_for_topics`` (empty: no topics to wait for;
  read-only, so still refused);
* recorder ``topics`` (empty: only regex/all), ``regex`` and ``exclude_regex`` (empty: no
  regex), ``output`` (empty: the default rosbag2_<date> name);
* player ``bag`` (empty only as the unset default: the player refuses to start without one),
  ``topics`` (empty: all topics), ``regex`` (empty: no filter), ``remap`` (empty: none).

Every other empty value is refused, e.g. ``''`` for a frame id or ``[]`` for
``marker_ids``/``use_ids``.
"""

from __future__ import annotations

import math
import re
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient

T = Parameter.Type
INT64_MIN, INT64_MAX = -(2**63), 2**63 - 1
SERVICE_TIMEOUT_S = 10.0
MODEL = str(Path(__file__).resolve().parents[2] / "src/visforce_models/models/tx90_eyeinhand.xml")
NAN, INF = float("nan"), float("inf")
#: printable text for DDS strings (no NUL, valid UTF-8)
TEXT = st.text(st.characters(codec="utf-8", exclude_characters="\x00"), max_size=12)

Case = tuple[str, T, Any]  # (what is wrong, the ParameterType sent, the value sent)


# --------------------------------------------------------------------------------------------
# the bad values of a spec
# --------------------------------------------------------------------------------------------


def declared_type(spec: Any) -> T:
    """The ParameterType a spec declares (its default's, or the Type it gives)."""
    if isinstance(spec.default, T):
        return spec.default
    default = list(spec.default) if isinstance(spec.default, tuple) else spec.default
    return T.from_parameter_value(default)


def _element_type(ptype: T) -> T:
    return {T.DOUBLE_ARRAY: T.DOUBLE, T.INTEGER_ARRAY: T.INTEGER}.get(ptype, ptype)


def _below(ptype: T, lo: float) -> Any:
    if _element_type(ptype) == T.INTEGER:
        return int(lo) - 1
    return lo - max(abs(lo) * 1e-2, 1e-3)


def _above(ptype: T, hi: float) -> Any:
    if _element_type(ptype) == T.INTEGER:
        return int(hi) + 1
    return hi + max(abs(hi) * 1e-2, 1e-3)


def _ranged(spec: Any, ptype: T) -> bool:
    return ptype in (T.INTEGER, T.DOUBLE, T.INTEGER_ARRAY, T.DOUBLE_ARRAY) and (
        spec.lo is not None or spec.hi is not None
    )


def _replace(values: list, index: int, value: Any) -> list:
    out = list(values)
    out[index] = value
    return out


def _resized(values: list, n: int) -> list:
    """``n`` valid elements (the current ones, repeated)."""
    return [values[i % len(values)] for i in range(n)]


def wrong_types(ptype: T, current: Any) -> list[Case]:
    """Values of another type (right length for arrays, so the type is the only fault)."""
    n = len(current) if isinstance(current, list) and current else 2
    by_type: dict[T, list[tuple[T, Any]]] = {
        T.DOUBLE: [(T.STRING, "1.0"), (T.BOOL, True), (T.INTEGER, 1), (T.DOUBLE_ARRAY, [1.0])],
        T.INTEGER: [(T.STRING, "1"), (T.DOUBLE, 1.0), (T.BOOL, True), (T.INTEGER_ARRAY, [1])],
        T.BOOL: [(T.STRING, "true"), (T.INTEGER, 1), (T.DOUBLE, 1.0), (T.BOOL_ARRAY, [True])],
        T.STRING: [(T.INTEGER, 1), (T.DOUBLE, 1.0), (T.BOOL, True), (T.STRING_ARRAY, ["a"])],
        T.DOUBLE_ARRAY: [
            (T.STRING, "[1.0]"),
            (T.DOUBLE, 1.0),
            (T.INTEGER_ARRAY, [1] * n),
            (T.STRING_ARRAY, ["1.0"] * n),
            (T.BOOL_ARRAY, [True] * n),
        ],
        T.INTEGER_ARRAY: [
            (T.STRING, "[1]"),
            (T.INTEGER, 1),
            (T.DOUBLE_ARRAY, [1.0] * n),
            (T.STRING_ARRAY, ["1"] * n),
            (T.BOOL_ARRAY, [True] * n),
        ],
        T.STRING_ARRAY: [
            (T.STRING, "a"),
            (T.DOUBLE_ARRAY, [1.0] * n),
            (T.INTEGER_ARRAY, [1] * n),
            (T.BOOL_ARRAY, [True] * n),
        ],
    }
    cases = [(f"wrong type {t.name}", t, v) for t, v in by_type[ptype]]
    return [*cases, ("no value (param delete)", T.NOT_SET, None)]


def empty_allowed(spec: Any) -> bool:
    """'' or [] is a value of this parameter: its default is empty (see the module doc)."""
    if spec.choices or spec.length:
        return False
    default = spec.default
    return isinstance(default, T) or (isinstance(default, str | list | tuple) and not default)


def valid_other(spec: Any, ptype: T, current: Any) -> Any:
    """A value that passes every check but differs from ``current`` (for read-only specs)."""
    if ptype == T.BOOL:
        return not current
    if ptype == T.STRING:
        return next(c for c in spec.choices if c != current) if spec.choices else current + "x"
    if ptype in (T.INTEGER, T.DOUBLE):
        other = spec.hi if spec.hi is not None and spec.hi != current else spec.lo
        return int(other) if ptype == T.INTEGER else float(other)
    raise AssertionError(f"{spec.name}: no valid other value for a read-only {ptype}")


def cases(spec: Any, ptype: T, current: Any) -> list[Case]:
    """The deterministic bad values of one spec."""
    out: list[Case] = []
    scalar = ptype in (T.INTEGER, T.DOUBLE)
    array = ptype in (T.INTEGER_ARRAY, T.DOUBLE_ARRAY, T.STRING_ARRAY)
    if _ranged(spec, ptype) and scalar:
        if spec.lo is not None:
            out.append(("below lo", ptype, _below(ptype, spec.lo)))
        if spec.hi is not None:
            out.append(("above hi", ptype, _above(ptype, spec.hi)))
        if ptype == T.INTEGER:
            out += [("int64 min", ptype, INT64_MIN), ("int64 max", ptype, INT64_MAX)]
        else:
            out += [("-1e308", ptype, -1e308), ("1e308", ptype, 1e308)]
    if _ranged(spec, ptype) and array and current:
        if spec.lo is not None:
            out.append(("element below lo", ptype, _replace(current, 0, _below(ptype, spec.lo))))
        if spec.hi is not None:
            out.append(("element above hi", ptype, _replace(current, -1, _above(ptype, spec.hi))))
    if ptype == T.DOUBLE:
        out += [("NaN", ptype, NAN), ("+Inf", ptype, INF), ("-Inf", ptype, -INF)]
    if ptype == T.DOUBLE_ARRAY and current:
        out += [
            ("element NaN", ptype, _replace(current, 0, NAN)),
            ("element +Inf", ptype, _replace(current, -1, INF)),
            ("element -Inf", ptype, _replace(current, len(current) // 2, -INF)),
        ]
    if array and spec.length:
        out += [
            ("one element too many", ptype, _resized(current, spec.length + 1)),
            ("one element too few", ptype, _resized(current, spec.length - 1)),
        ]
    if array and not empty_allowed(spec):
        out.append(("empty array", ptype, []))
    if ptype == T.STRING and not empty_allowed(spec):
        out.append(("empty string", ptype, ""))
    if spec.choices:
        first = spec.choices[0]
        for bad in (first.upper(), first + " ", " " + first, first[:-1], "none_of_these"):
            if bad not in spec.choices:
                out.append(("not among choices", ptype, bad))
    out += wrong_types(ptype, current)
    if spec.read_only:
        out.append(
            ("valid value for a read-only parameter", ptype, valid_other(spec, ptype, current))
        )
    return out


def _out_of_range(ptype: T, spec: Any) -> st.SearchStrategy[Any]:
    """Any value below lo or above hi, of the element type."""
    parts = []
    if _element_type(ptype) == T.INTEGER:
        if spec.lo is not None and int(spec.lo) > INT64_MIN:
            parts.append(st.integers(INT64_MIN, int(spec.lo) - 1))
        if spec.hi is not None and int(spec.hi) < INT64_MAX:
            parts.append(st.integers(int(spec.hi) + 1, INT64_MAX))
    else:
        finite = {"allow_nan": False, "allow_infinity": False}
        if spec.lo is not None:
            parts.append(st.floats(max_value=float(spec.lo), exclude_max=True, **finite))
        if spec.hi is not None:
            parts.append(st.floats(min_value=float(spec.hi), exclude_min=True, **finite))
    return st.one_of(parts)


def strategy(spec: Any, ptype: T, current: Any) -> st.SearchStrategy[Case]:
    """Bad values of the same kinds as :func:`cases`, of any magnitude."""
    kinds: list[st.SearchStrategy[Case]] = [st.sampled_from(cases(spec, ptype, current))]
    scalar = ptype in (T.INTEGER, T.DOUBLE)
    array = ptype in (T.INTEGER_ARRAY, T.DOUBLE_ARRAY, T.STRING_ARRAY)
    if _ranged(spec, ptype) and scalar:
        kinds.append(_out_of_range(ptype, spec).map(lambda v: ("out of range", ptype, v)))
    if _ranged(spec, ptype) and array and current:
        kinds.append(
            st.tuples(st.integers(0, len(current) - 1), _out_of_range(ptype, spec)).map(
                lambda iv: ("element out of range", ptype, _replace(current, *iv))
            )
        )
    if ptype == T.DOUBLE_ARRAY and current:
        kinds.append(
            st.tuples(st.integers(0, len(current) - 1), st.sampled_from([NAN, INF, -INF])).map(
                lambda iv: ("element not finite", ptype, _replace(current, *iv))
            )
        )
    if array and spec.length and current:
        kinds.append(
            st.integers(0, 3 * spec.length)
            .filter(lambda n: n != spec.length and (n or not empty_allowed(spec)))
            .map(lambda n: ("wrong length", ptype, _resized(current, n)))
        )
    if spec.choices:
        kinds.append(
            TEXT.filter(lambda s: s not in spec.choices).map(
                lambda s: ("not among choices", ptype, s)
            )
        )
    if ptype in (T.INTEGER, T.DOUBLE, T.BOOL, T.DOUBLE_ARRAY, T.INTEGER_ARRAY):
        kinds.append(TEXT.map(lambda s: ("wrong type STRING", T.STRING, s)))
    if ptype == T.STRING:
        numbers = st.one_of(
            st.integers(INT64_MIN, INT64_MAX).map(lambda v: (T.INTEGER, v)),
            st.floats().map(lambda v: (T.DOUBLE, v)),
        )
        kinds.append(numbers.map(lambda tv: (f"wrong type {tv[0].name}", *tv)))
    if ptype == T.STRING_ARRAY:
        kinds.append(
            st.lists(st.floats(), min_size=1, max_size=8).map(
                lambda v: ("wrong type DOUBLE_ARRAY", T.DOUBLE_ARRAY, v)
            )
        )
    return st.one_of(kinds)


# --------------------------------------------------------------------------------------------
# the node under test, through its parameter services
# --------------------------------------------------------------------------------------------


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return type(a) is type(b) and a == b


def _plain(value: Any) -> Any:
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return [_plain(v) for v in value]  # array.array, numpy arrays, tuples


def names(name: str, reason: str) -> bool:
    """``name`` appears in ``reason`` as a whole (dotted) name, not inside a longer one."""
    return re.search(rf"(?<![\w.]){re.escape(name)}(?!\.?\w)", reason) is not None


class Target:
    """A node under test, its spec list and a parameter client on a probe node."""

    def __init__(self, ros, node, specs: list) -> None:
        self.node, self.specs = node, list(specs)
        self.fqn = node.get_fully_qualified_name()
        self.probe = ros.node("fault_params_probe")
        self.client = AsyncParameterClient(self.probe, self.fqn)
        assert self.client.wait_for_services(
            SERVICE_TIMEOUT_S
        ), f"{self.fqn}: no parameter services"
        missing = [s.name for s in self.specs if not node.has_parameter(s.name)]
        assert not missing, f"{self.fqn}: specs not declared: {missing}"
        described = self._call(self.client.describe_parameters([s.name for s in self.specs]))
        self.types = {
            s.name: T(d.type) for s, d in zip(self.specs, described.descriptors, strict=True)
        }
        for s in self.specs:
            assert self.types[s.name] == declared_type(s), (s.name, self.types[s.name])
            assert bool(described.descriptors[self.specs.index(s)].read_only) == s.read_only
        self.initial = self.get_all()
        self.initial_p = {s.name: _plain(node.p[s.name]) for s in self.specs}
        for s in self.specs:
            assert _same(self.initial[s.name], self.initial_p[s.name]), s.name

    def _call(self, future, timeout: float = SERVICE_TIMEOUT_S) -> Any:
        done = threading.Event()
        future.add_done_callback(lambda _: done.set())
        assert done.wait(timeout) or future.done(), f"{self.fqn}: no answer in {timeout} s"
        return future.result()

    def get_all(self) -> dict[str, Any]:
        return {s.name: self.get(s.name) for s in self.specs}

    def get(self, name: str) -> Any:
        """The value through get_parameters; None for a parameter declared without one (the
        service then answers with no values at all)."""
        values = self._call(self.client.get_parameters([name])).values
        assert len(values) <= 1, (name, values)
        return _plain(parameter_value_to_python(values[0])) if values else None

    def set(self, name: str, ptype: T, value: Any):
        param = Parameter(name, ptype, value)
        (result,) = self._call(self.client.set_parameters([param])).results
        return result

    def attempt(self, spec: Any, case: Case) -> str | None:
        """Send one bad value; None if it was refused cleanly, else what went wrong."""
        kind, ptype, value = case
        what = f"{self.fqn} {spec.name} ({kind}: {ptype.name} {value!r})"
        result = self.set(spec.name, ptype, value)
        problems = []
        if result.successful:
            problems.append("accepted")
        elif not names(spec.name, result.reason):
            problems.append(f"reason does not name the parameter: {result.reason!r}")
        after = self.get(spec.name)
        if not _same(after, self.initial[spec.name]):
            problems.append(f"get_parameters now {after!r}, was {self.initial[spec.name]!r}")
        now_p = _plain(self.node.p[spec.name])
        if not _same(now_p, self.initial_p[spec.name]):
            problems.append(f"node.p now {now_p!r}, was {self.initial_p[spec.name]!r}")
        if problems and result.successful:  # put the value back for the other attempts
            self.set(spec.name, self.types[spec.name], self.initial[spec.name])
        return f"{what}: {'; '.join(problems)}" if problems else None

    def accepts_empty(self, spec: Any) -> str | None:
        """An empty value documented as meaningful is taken (and then the old one again)."""
        ptype = self.types[spec.name]
        empty = "" if ptype == T.STRING else []
        result = self.set(spec.name, ptype, empty)
        if not result.successful:
            return f"{self.fqn} {spec.name}: empty refused: {result.reason!r}"
        if self.initial[spec.name] is not None:
            back = self.set(spec.name, ptype, self.initial[spec.name])
            assert back.successful, (spec.name, back.reason)
        else:  # a default without a value cannot be set again: [] is the value from now on
            self.initial[spec.name] = self.get(spec.name)
            self.initial_p[spec.name] = _plain(self.node.p[spec.name])
            assert self.initial[spec.name] == self.initial_p[spec.name] == [], spec.name
        return None

    def sweep(self) -> list[str]:
        """Every deterministic bad value of every spec; the problems found."""
        problems = []
        for spec in self.specs:
            ptype = self.types[spec.name]
            for case in cases(spec, ptype, self.initial[spec.name]):
                problem = self.attempt(spec, case)
                if problem:
                    problems.append(problem)
            if empty_allowed(spec) and not spec.read_only:
                problem = self.accepts_empty(spec)
                if problem:
                    problems.append(problem)
        return problems

    def fuzz(self, max_examples: int) -> None:
        """Hypothesis: random specs, random bad values of any magnitude."""

        @settings(max_examples=max_examples, deadline=None, database=None)
        @given(data=st.data())
        def run(data: st.DataObject) -> None:
            spec = data.draw(st.sampled_from(self.specs), label="spec")
            ptype = self.types[spec.name]
            case = data.draw(strategy(spec, ptype, self.initial[spec.name]), label="case")
            problem = self.attempt(spec, case)
            assert problem is None, problem

        run()


def check_node(ros, node, specs: list, max_examples: int = 40) -> None:
    target = Target(ros, node, specs)
    problems = target.sweep()
    assert not problems, f"{len(problems)} bad values not refused cleanly:\n" + "\n".join(problems)
    target.fuzz(max_examples)
    # and nothing else moved: every value as before, through the service and in node.p
    after = target.get_all()
    assert all(_same(after[s.name], target.initial[s.name]) for s in specs), after
    assert all(_same(_plain(node.p[s.name]), target.initial_p[s.name]) for s in specs)


@pytest.fixture(autouse=True)
def _no_discovery(monkeypatch: pytest.MonkeyPatch) -> None:
    """No DDS discovery at all (before ``ros`` creates its context): the node and the probe
    share that context's one participant and match without it, and no node of another test
    run (domain ids repeat across concurrent runs) can answer our parameter service calls."""
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF")


# --------------------------------------------------------------------------------------------
# the nodes (each constructed once, camera and rendering off)
# --------------------------------------------------------------------------------------------


def _controller(ros, tmp_path: Path):
    from visforce_control.controller_node import PARAMS, ControllerNode

    return ControllerNode(context=ros.context), PARAMS


def _designer(ros, tmp_path: Path):
    from visforce_control.designer_node import PARAMS, DesignerNode

    # ticks on /clock only: no 1 kHz wall timer competing with the parameter services
    overrides = [Parameter("sim_clock", value=True)]
    return DesignerNode(context=ros.context, parameter_overrides=overrides), PARAMS


def _servo(ros, tmp_path: Path):
    from visforce_control.servo_node import PARAMS, ServoNode

    return ServoNode(context=ros.context, namespace="/eih"), PARAMS


def _arm(ros, tmp_path: Path):
    from visforce_control.arm_node import PARAMS, ArmNode

    overrides = [Parameter("robot_description_file", value=MODEL)]
    return ArmNode(context=ros.context, namespace="/eih", parameter_overrides=overrides), PARAMS


def _sim(ros, tmp_path: Path):
    from visforce_sim.sim_node import SimNode

    overrides = [Parameter("camera.enabled", value=False)]
    return SimNode(context=ros.context, parameter_overrides=overrides), SimNode.PARAMS


def _eih_sim(ros, tmp_path: Path):
    from visforce_sim.eih_sim_node import EyeInHandSimNode

    overrides = [Parameter("camera.enabled", value=False)]
    node = EyeInHandSimNode(context=ros.context, namespace="/eih", parameter_overrides=overrides)
    return node, EyeInHandSimNode.PARAMS


def _tracker(ros, tmp_path: Path):
    from visforce_vision.tracker_node import PARAMS, TrackerNode

    return TrackerNode(context=ros.context), PARAMS


def _point_tracker(ros, tmp_path: Path):
    from visforce_vision.point_tracker_node import PARAMS, PointTrackerNode

    return PointTrackerNode(context=ros.context, namespace="/eih"), PARAMS


def _recorder(ros, tmp_path: Path):
    from visforce_cli.recorder_node import PARAMS, Recorder

    overrides = [
        Parameter("topics", value=["/fault_params_nobody"]),
        Parameter("output", value=str(tmp_path / "recorded")),
    ]
    return Recorder(context=ros.context, parameter_overrides=overrides), PARAMS


def _player(ros, tmp_path: Path):
    from visforce_cli import bagio
    from visforce_cli.player_node import PARAMS, Player

    bagio.BagWriter(tmp_path / "empty_bag").close()
    overrides = [Parameter("bag", value=str(tmp_path / "empty_bag"))]
    return Player(context=ros.context, parameter_overrides=overrides), PARAMS


NODES: dict[str, Callable[[Any, Path], tuple[Any, list]]] = {
    "controller": _controller,
    "designer": _designer,
    "servo": _servo,
    "arm": _arm,
    "sim": _sim,
    "eih_sim": _eih_sim,
    "tracker": _tracker,
    "point_tracker": _point_tracker,
    "recorder": _recorder,
    "player": _player,
}


@pytest.mark.node
@pytest.mark.timeout(60)
@pytest.mark.parametrize("which", list(NODES))
def test_every_parameter_refuses_every_bad_value(ros, tmp_path: Path, which: str) -> None:
    node, specs = NODES[which](ros, tmp_path)
    ros.add(node)
    check_node(ros, node, specs)
