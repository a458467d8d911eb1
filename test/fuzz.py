"""Hypothesis strategies for hostile ROS messages, built from each type's own fields.

``messages(Type)`` draws a message of ``Type`` whose every field is filled from its IDL type
(``SLOT_TYPES``), with the values a broken or hostile publisher sends:

* floats: NaN, +-Inf, +-1e308, huge and tiny finite values, -0.0, ordinary numbers;
* integers: the ends of their range, 0 and anything between;
* sequences: empty, short, the expected length and long (up to ``max_len``); fixed-size
  arrays keep their size (rclpy refuses anything else);
* strings: empty, unknown names, non-ASCII text;
* stamps (``builtin_interfaces/Time`` anywhere in the message): 0, the far past and future.

``overrides`` fixes or constrains fields by dotted name (``{"header.stamp": st.just(t)}``)
so that a test can aim the garbage at one field at a time. ``bad_floats()`` and friends are
the building blocks for hand-written cases.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from msg_samples import INT_RANGES as _SAMPLE_RANGES  # test/ is on sys.path

INT_RANGES = {**_SAMPLE_RANGES, "byte": (0, 255), "octet": (0, 255)}
NP_DTYPES = {
    "float": np.float32,
    "double": np.float64,
    "char": np.uint8,
    **{k: getattr(np, k) for k in INT_RANGES if k not in ("char", "byte", "octet")},
}
MAX_LEN = 40  # longest sequence drawn (long enough to be "too many" for every topic here)
NS = 1_000_000_000
#: the fault suites' Hypothesis settings: the same examples every run, one node per test
FUZZ = settings(
    max_examples=20,
    deadline=None,
    database=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


def stamp_ns(msg: Any) -> int:
    """[ns] a stamped message's header stamp."""
    return msg.header.stamp.sec * NS + msg.header.stamp.nanosec


def set_stamp(msg: Any, ns: int) -> None:
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(ns), NS)


def finite(xs) -> bool:
    return all(math.isfinite(x) for x in xs)


def bad_floats(width: int = 64) -> st.SearchStrategy[float]:
    """Non-finite and extreme values, weighted against ordinary ones."""
    big = 3.0e38 if width == 32 else 1.0e308
    special = st.sampled_from([float("nan"), float("inf"), float("-inf"), big, -big, -0.0])
    ordinary = st.floats(-1e6, 1e6, allow_nan=False, width=width)
    extreme = st.floats(allow_nan=False, allow_infinity=False, width=width)
    return st.one_of(special, ordinary, extreme)


def any_int(typename: str) -> st.SearchStrategy[int]:
    lo, hi = INT_RANGES[typename]
    return st.one_of(st.sampled_from([lo, hi, 0]), st.integers(lo, hi))


def any_text(max_size: int | None = None) -> st.SearchStrategy[str]:
    names = st.sampled_from(["", "joint1", "joint_1", "jointX", "rgb8", "mono16", "??", "π"])
    text = st.text(max_size=8 if max_size is None else min(max_size, 8))
    strategy = st.one_of(names, text)
    if max_size is not None:
        strategy = strategy.filter(lambda s: len(s.encode()) <= max_size)
    return strategy


def stamps() -> st.SearchStrategy[Any]:
    """builtin_interfaces/Time: zero, the far past, now-ish, the far future."""
    from builtin_interfaces.msg import Time

    sec = st.one_of(st.sampled_from([0, 1, 2**31 - 1, -(2**31)]), st.integers(-(2**31), 2**31 - 1))
    nsec = st.one_of(st.sampled_from([0, 999_999_999]), st.integers(0, 999_999_999))
    return st.builds(Time, sec=sec, nanosec=nsec)


def _class(t) -> type:
    return getattr(importlib.import_module(".".join(t.namespaces)), t.name)


def _value(t, path: str, overrides: Mapping[str, st.SearchStrategy], max_len: int):
    if path in overrides:
        return overrides[path]
    kind = type(t).__name__
    if kind == "BasicType":
        name = t.typename
        if name == "boolean":
            return st.booleans()
        if name == "octet":
            return st.binary(min_size=1, max_size=1)
        if name in ("float", "double"):
            return bad_floats(32 if name == "float" else 64)
        return any_int(name)
    if kind in ("UnboundedString", "BoundedString"):
        return any_text(getattr(t, "maximum_size", None))
    if kind == "NamespacedType":
        if t.namespaces == ["builtin_interfaces", "msg"] and t.name == "Time":
            return stamps()
        return messages(_class(t), overrides, max_len, _prefix=path)
    vt = t.value_type
    item = _value(vt, path + "[]", overrides, max_len)
    if kind == "Array":
        lists = st.lists(item, min_size=t.size, max_size=t.size)
    else:
        bound = t.maximum_size if kind == "BoundedSequence" else max_len
        lists = st.lists(item, max_size=bound)
    if type(vt).__name__ == "BasicType" and vt.typename in NP_DTYPES:
        dtype = NP_DTYPES[vt.typename]
        if kind == "Array":
            return lists.map(lambda xs: np.array(xs, dtype=dtype))
        if vt.typename in ("float", "double"):  # rclpy keeps these as array.array
            return lists
    if type(vt).__name__ == "BasicType" and vt.typename == "octet":
        return st.binary(max_size=max_len)  # bytes sequence (e.g. Image.data)
    return lists


def messages(
    cls: type,
    overrides: Mapping[str, st.SearchStrategy] | None = None,
    max_len: int = MAX_LEN,
    _prefix: str = "",
) -> st.SearchStrategy[Any]:
    """A message of ``cls`` with every field drawn as the module doc says."""
    overrides = overrides or {}
    fields = {}
    for name, t in zip(cls.get_fields_and_field_types(), cls.SLOT_TYPES, strict=True):
        path = f"{_prefix}.{name}" if _prefix else name
        fields[name] = _value(t, path, overrides, max_len)
    return st.fixed_dictionaries(fields).map(lambda kw: _build(cls, kw))


def _build(cls: type, kw: dict) -> Any:
    msg = cls()
    for k, v in kw.items():
        setattr(msg, k, v)
    return msg
