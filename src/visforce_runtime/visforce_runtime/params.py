"""Declare a node's parameters from one table, with descriptors, ranges and live validation.

Every tunable of a visforce node is listed once, as a :class:`P`, next to the node. ``declare``
declares them with a :class:`ParameterDescriptor` (description, numeric range, read-only flag)
so that ``visforce param describe`` and rclpy's own range check work, and installs an
on-set callback that also checks choices, array lengths and finiteness, and names the
parameter and the value in the reason of a rejected set.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter


def _empty(value: Any) -> bool:
    return isinstance(value, str | list | tuple) and len(value) == 0


@dataclass(frozen=True)
class P:
    """One parameter: name, default, description, optional range/choices/length.

    :meth:`check` refuses, besides what ``lo``/``hi``, ``choices`` and ``length`` exclude,
    every non-finite number, and an empty string or array for a parameter whose default is
    not empty: ``''``/``[]`` is a value only where it is the default (or the default is a
    bare type, no value), which the description then gives its meaning ("empty: none",
    "default: all").
    """

    name: str
    default: Any
    description: str
    lo: float | None = None
    hi: float | None = None
    choices: Sequence[str] | None = None
    length: int | None = None  # exact array length, for array parameters
    read_only: bool = False

    def descriptor(self) -> ParameterDescriptor:
        d = ParameterDescriptor(description=self.description, read_only=self.read_only)
        if self.choices:
            d.additional_constraints = "one of: " + ", ".join(self.choices)
        scalar = not isinstance(self.default, list | tuple)
        if scalar and self.lo is not None and self.hi is not None:
            if isinstance(self.default, bool):
                pass
            elif isinstance(self.default, int):
                d.integer_range = [IntegerRange(from_value=int(self.lo), to_value=int(self.hi))]
            elif isinstance(self.default, float):
                d.floating_point_range = [
                    FloatingPointRange(from_value=float(self.lo), to_value=float(self.hi))
                ]
        elif not scalar and self.lo is not None:
            d.additional_constraints = f"each element in [{self.lo}, {self.hi}]"
        return d

    def check(self, value: Any) -> str | None:
        """None if ``value`` is acceptable, else a reason naming the parameter and value."""
        values = list(value) if isinstance(value, list | tuple) else [value]
        is_array = isinstance(self.default, list | tuple)
        if self.length is not None and is_array and len(values) != self.length:
            return f"{self.name}: expected {self.length} values, got {len(values)}"
        if self.choices is not None and value not in self.choices:
            return f"{self.name}: '{value}' is not one of {', '.join(self.choices)}"
        if _empty(value) and not (
            _empty(self.default) or isinstance(self.default, Parameter.Type)
        ):
            return f"{self.name}: must not be empty"
        for v in values:
            if isinstance(v, bool) or not isinstance(v, int | float):
                continue
            if not math.isfinite(v):
                return f"{self.name}: value {v} is not finite"
            if self.lo is not None and v < self.lo or self.hi is not None and v > self.hi:
                return f"{self.name}: value {v} is outside [{self.lo}, {self.hi}]"
        return None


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
        value = node.declare_parameter(s.name, default, s.descriptor()).value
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
