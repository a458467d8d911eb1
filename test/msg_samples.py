"""Random rclpy messages of every type of the common packages (for test_cdr, test_fastmsg)."""

from __future__ import annotations

import importlib
import random
import string

import numpy as np

PACKAGES = (
    "builtin_interfaces",
    "std_msgs",
    "geometry_msgs",
    "sensor_msgs",
    "rosgraph_msgs",
    "rcl_interfaces",
    "visforce_msgs",
)
INT_RANGES = {
    "uint8": (0, 255),
    "char": (0, 255),
    "int8": (-128, 127),
    "uint16": (0, 2**16 - 1),
    "int16": (-(2**15), 2**15 - 1),
    "uint32": (0, 2**32 - 1),
    "int32": (-(2**31), 2**31 - 1),
    "uint64": (0, 2**64 - 1),
    "int64": (-(2**63), 2**63 - 1),
}
NP = {
    "float": np.float32,
    "double": np.float64,
    **{k: getattr(np, k) for k in INT_RANGES if k != "char"},
}
NP["char"] = np.uint8


def _types() -> list[type]:
    out = []
    for pkg in PACKAGES:
        mod = importlib.import_module(f"{pkg}.msg")
        for name in sorted(dir(mod)):
            cls = getattr(mod, name)
            if isinstance(cls, type) and hasattr(cls, "SLOT_TYPES"):
                out.append(cls)
    return out


def _class(t) -> type:
    return getattr(importlib.import_module(".".join(t.namespaces)), t.name)


def _basic(name: str, rng: random.Random):
    if name == "boolean":
        return rng.random() < 0.5
    if name == "octet":
        return bytes([rng.randrange(256)])
    if name in ("float", "double"):
        v = rng.choice([0.0, -0.0, 1.5, rng.uniform(-1e6, 1e6), float("inf")])
        return float(np.float32(v)) if name == "float" else v
    lo, hi = INT_RANGES[name]
    return rng.choice([lo, hi, 0, rng.randint(lo, hi)])


def _text(rng: random.Random, bound: int | None) -> str:
    n = rng.randrange(0, 6 if bound is None else bound + 1)
    alphabet = string.ascii_letters + "äπ✓"
    return "".join(rng.choice(alphabet) for _ in range(n))[: bound if bound else None]


def _value(t, rng: random.Random):
    kind = type(t).__name__
    if kind == "BasicType":
        return _basic(t.typename, rng)
    if kind in ("UnboundedString", "BoundedString"):
        text = _text(rng, getattr(t, "maximum_size", None))
        while len(text.encode()) > getattr(t, "maximum_size", 1 << 30):
            text = text[:-1]
        return text
    if kind == "NamespacedType":
        return random_msg(_class(t), rng)
    if kind == "Array":
        n = t.size
    else:
        n = rng.randrange(0, 4 if kind == "UnboundedSequence" else t.maximum_size + 1)
    vt = t.value_type
    items = [_value(vt, rng) for _ in range(n)]
    if type(vt).__name__ == "BasicType" and vt.typename in NP:
        return np.array(items, dtype=NP[vt.typename]) if kind == "Array" else items
    return items


def random_msg(cls: type, rng: random.Random):
    m = cls()
    for field, t in zip(cls.get_fields_and_field_types(), cls.SLOT_TYPES, strict=True):
        setattr(m, field, _value(t, rng))
    return m


ALL = _types()
