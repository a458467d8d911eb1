"""Declare a node's parameters from one table, with descriptors, ranges and live validation.

Every tunable of a visforce node is listed once, as a :class:`~visforce_runtime.spec.P` in its
core config's table (:mod:`visforce_runtime.spec`) or next to the node. ``declare``
declares them with a :class:`ParameterDescriptor` (description, numeric range, read-only flag)
so that ``visforce param describe`` and rclpy's own range check work, and installs an
on-set callback that also checks choices, array lengths and finiteness, and names the
parameter and the value in the reason of a rejected set.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from visforce_runtime.spec import P

__all__ = ["P", "declare", "descriptor"]


def descriptor(p: P) -> ParameterDescriptor:
    """The ROS descriptor of a table row: description (with its unit), numeric range,
    choices, read-only flag."""
    text = f"{p.description} [{p.unit}]" if p.unit else p.description
    d = ParameterDescriptor(description=text, read_only=p.read_only)
    if p.choices:
        d.additional_constraints = "one of: " + ", ".join(p.choices)
    scalar = not isinstance(p.default, list | tuple)
    if scalar and p.lo is not None and p.hi is not None:
        if isinstance(p.default, bool):
            pass
        elif isinstance(p.default, int):
            d.integer_range = [IntegerRange(from_value=int(p.lo), to_value=int(p.hi))]
        elif isinstance(p.default, float):
            d.floating_point_range = [
                FloatingPointRange(from_value=float(p.lo), to_value=float(p.hi))
            ]
    elif not scalar and p.lo is not None:
        d.additional_constraints = f"each element in [{p.lo}, {p.hi}]"
    return d


def _integers_as_floats(overrides: dict, name: str, default: Any) -> None:
    """``-p x:=6`` for a float parameter (or ``[20, 4]`` for a float array) arrives as an
    integer; rclpy would refuse the node's start. Give it the declared float type."""
    given = overrides.get(name)
    if given is None:
        return
    if isinstance(default, float) and given.type_ == Parameter.Type.INTEGER:
        overrides[name] = Parameter(name, Parameter.Type.DOUBLE, float(given.value))
    elif (
        isinstance(default, list)
        and default
        and all(isinstance(x, float) for x in default)
        and given.type_ == Parameter.Type.INTEGER_ARRAY
    ):
        overrides[name] = Parameter(
            name, Parameter.Type.DOUBLE_ARRAY, [float(x) for x in given.value]
        )


def _names(name: str, reason: str) -> bool:
    """``name`` appears in ``reason`` as a whole (dotted) name."""
    return re.search(rf"(?<![\w.]){re.escape(name)}(?!\.?\w)", reason) is not None


def _name_refused_parameters(node: Node) -> None:
    """rclpy refuses a value of the wrong type ("Wrong parameter type, expected ...") or a set
    without a value ("Static parameter cannot be undeclared") before any on-set callback runs,
    and without naming the parameter. Prefix those reasons with its name, as ours are."""
    apply = getattr(node, "_apply_descriptor", None)
    if apply is None or getattr(apply, "names_the_parameter", False):
        return

    def apply_naming(parameter: Parameter, *args: Any, **kwargs: Any) -> SetParametersResult:
        result = apply(parameter, *args, **kwargs)
        if not result.successful and not _names(parameter.name, result.reason or ""):
            result.reason = f"{parameter.name}: {result.reason}"
        return result

    apply_naming.names_the_parameter = True  # type: ignore[attr-defined]
    node._apply_descriptor = apply_naming  # type: ignore[method-assign]


def declare(
    node: Node,
    specs: Sequence[P],
    on_change: Callable[[dict[str, Any]], str | None] | None = None,
) -> dict[str, Any]:
    """Declare ``specs`` on ``node``; return {name: value}. Values from a params file or
    ``-p`` are validated too: a bad one raises ValueError naming it (the node refuses to
    start rather than run with it).

    ``on_change(new_values)`` is called after a live set passed every check; it may return a
    reason string to reject the change (e.g. a combination that is invalid).
    """
    by_name = {s.name: s for s in specs}
    values: dict[str, Any] = {}
    overrides = getattr(node, "_parameter_overrides", {})  # from -p / --params-file
    for s in specs:
        default = list(s.default) if isinstance(s.default, tuple) else s.default
        _integers_as_floats(overrides, s.name, default)
        value = node.declare_parameter(s.name, default, descriptor(s)).value
        if isinstance(value, list | tuple) or hasattr(value, "tolist"):
            value = list(value)
        reason = s.check(value)
        if reason:
            raise ValueError(f"parameter {reason}")
        values[s.name] = value

    def _on_set(params: list[Parameter]) -> SetParametersResult:
        changed: dict[str, Any] = {}
        for p in params:
            spec = by_name.get(p.name)
            if spec is None:
                continue
            value = (
                list(p.value)
                if hasattr(p.value, "__len__") and not isinstance(p.value, str)
                else p.value
            )
            if spec.read_only:
                return SetParametersResult(successful=False, reason=f"{p.name} is read-only")
            reason = spec.check(value)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
            changed[p.name] = value
        if changed and on_change is not None:
            reason = on_change(changed)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        values.update(changed)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(_on_set)
    _name_refused_parameters(node)
    return values
