"""Fast construction of rclpy messages: ``builder(Type)(field=value, ...)`` == ``Type(...)``.

    make_state = fastmsg.builder(VisualForceControllerState)
    msg = make_state(header=make_header(stamp=t), phase=3, x_s=np.array([u, v]), ...)

Why: a generated rclpy message builds every default field in ``__init__`` (numpy arrays, nested
messages) and then each property setter converts what it is given (``numpy.array(value,
dtype)``: a copy per fixed-size array field). Building and filling the controller's state
message that way costs over ten times what this module's builder does (docs/PERFORMANCE.md):
generated once per type from its rosidl description, it writes the slots directly and makes
defaults only for the fields not given. The 1 kHz nodes of the station build six such
messages per step.

What a builder stores is what the setters store (with ``ROS_PYTHON_CHECK_FIELDS`` unset, the
default): numbers, strings and nested messages as given; a fixed-size numeric array as a
numpy array of the field's dtype (the array passed in, **not a copy**, when it already has that
dtype and shape: hand the message arrays you do not modify afterwards, as intra-process
ownership requires anyway); a numeric sequence as an ``array.array`` of the field's typecode.
test/visforce_runtime/test_fastmsg.py checks builder and constructor give equal messages for
every type of the common packages and of visforce_msgs. A type it cannot generate (a field
name that is a Python keyword, an unknown layout) gets a builder that calls the constructor.

Nothing here imports rclpy.
"""

from __future__ import annotations

import array
import keyword
from collections.abc import Callable
from typing import Any

import numpy as np

from visforce_runtime.msgutil import MsgUtilError, class_of_type

__all__ = ["builder"]

_BUILDERS: dict[type, Callable[..., Any]] = {}


class _Unset:
    def __repr__(self) -> str:
        return "<unset>"


_UNSET = _Unset()


def _generate(cls: type) -> Callable[..., Any]:
    fields = list(cls.get_fields_and_field_types())
    slots = [s for s in cls.__slots__ if s != "_check_fields"]
    if len(fields) != len(slots) or len(fields) != len(cls.SLOT_TYPES):
        raise TypeError(f"{cls.__name__}: fields, slots and SLOT_TYPES differ")
    if any(keyword.iskeyword(f) or not f.isidentifier() for f in fields):
        raise TypeError(f"{cls.__name__}: a field name is not a plain identifier")
    default = cls()
    # generated names start with "_", which no ROS field name does
    ns: dict[str, Any] = {"_cls": cls, "_U": _UNSET, "_nd": np.ndarray, "_np": np,
                          "_aa": array.array, "_type": type, "_list": list}  # fmt: skip
    lines = [f"def make({', '.join(f'{f}=_U' for f in fields)}):"]
    lines.append("    _m = _cls.__new__(_cls)")
    lines.append("    _m._check_fields = False")
    for i, (field, slot, t) in enumerate(zip(fields, slots, cls.SLOT_TYPES, strict=True)):
        kind = type(t).__name__
        value = getattr(default, slot)
        if kind == "NamespacedType":
            ns[f"_b{i}"] = builder(class_of_type(t))
            lines.append(f"    _m.{slot} = _b{i}() if {field} is _U else {field}")
        elif isinstance(value, np.ndarray):
            ns[f"_dt{i}"], ns[f"_sh{i}"] = value.dtype, value.shape
            lines += [
                f"    if {field} is _U:",
                f"        _m.{slot} = _np.zeros(_sh{i}, _dt{i})",
                f"    elif _type({field}) is _nd and {field}.dtype == _dt{i} "
                f"and {field}.shape == _sh{i}:",
                f"        _m.{slot} = {field}",
                "    else:",
                f"        _m.{slot} = _np.array({field}, dtype=_dt{i})",
            ]
        elif isinstance(value, array.array):
            ns[f"_tc{i}"] = value.typecode
            lines += [
                f"    if {field} is _U:",
                f"        _m.{slot} = _aa(_tc{i})",
                f"    elif _type({field}) is _aa and {field}.typecode == _tc{i}:",
                f"        _m.{slot} = {field}",
                "    else:",
                f"        _m.{slot} = _aa(_tc{i}, {field})",
            ]
        elif isinstance(value, list):
            ns[f"_d{i}"] = value
            lines.append(f"    _m.{slot} = _list(_d{i}) if {field} is _U else {field}")
        elif isinstance(value, bool | int | float | str | bytes):
            ns[f"_d{i}"] = value
            lines.append(f"    _m.{slot} = _d{i} if {field} is _U else {field}")
        else:
            raise TypeError(f"{cls.__name__}.{field}: default of type {type(value).__name__}")
    lines.append("    return _m")
    src = "\n".join(lines) + "\n"
    exec(compile(src, f"<fastmsg {cls.__module__}.{cls.__name__}>", "exec"), ns)  # noqa: S102
    fn = ns["make"]
    fn.source = src  # type: ignore[attr-defined]
    return fn


def builder(cls: type) -> Callable[..., Any]:
    """The fast keyword constructor of message type ``cls`` (generated once, cached)."""
    fn = _BUILDERS.get(cls)
    if fn is None:
        try:
            fn = _generate(cls)
        except (TypeError, MsgUtilError, AttributeError, ImportError):
            fn = cls  # the constructor itself: same result, usual speed
        _BUILDERS[cls] = fn
    return fn
