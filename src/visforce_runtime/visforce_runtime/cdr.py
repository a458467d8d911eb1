"""A fast CDR encoder for rclpy messages: ``serialize_message`` in pure Python, per type.

    enc = cdr.encoder(JointState)        # None if the type has a field kind it does not cover
    data = enc(msg)                      # bytes a deserializer reads as serialize_message's

Why: ``rclpy.serialization.serialize_message`` converts the whole Python message into a C
message (one property call and often one malloc per field), serializes that and frees it. In
the station's container (one thread, every message of every 1 kHz topic serialized for the
recorder, ``visforce_runtime.intra``) that was about a quarter of the step
(docs/PERFORMANCE.md). This module generates, once per
type, a Python function from the type's rosidl description (``__slots__``, ``SLOT_TYPES``)
that reads the slots directly and packs runs of fixed-layout fields with one precompiled
``struct`` call.

The encoding is XCDR1 little-endian (the ``CDR_LE`` encapsulation rmw_fastrtps writes, header
``00 01 00 00``): every primitive aligned to its size (at most 8) from the start of the payload
after the 4-byte header; strings as uint32 length (with the NUL) + bytes + NUL; sequences as
uint32 count + elements; fixed arrays as their elements; nested messages inline. Padding bytes
are zeros (rmw leaves them uninitialised), so the bytes can differ from ``serialize_message``'s
there, and rmw's may run a few reserved bytes past the end, which readers ignore.
test/visforce_runtime/test_cdr.py checks that both decode to the same message, for random
messages of every type of the graph and of the common packages.

Covered: every basic type but ``long double`` and ``wchar``; strings (not wstrings); fixed
arrays, bounded and unbounded sequences of those and of messages. Anything else makes
:func:`encoder` return None (callers then use ``serialize_message``); a value the generated
code cannot pack (a wrong array length, an out-of-range int) raises ValueError naming the
type, where ``serialize_message`` raises too or, for a fixed array of the wrong length,
aborts the whole process.

Nothing here imports rclpy at module level (only :func:`serialize`'s fallback does).
"""

from __future__ import annotations

import array
import struct
import sys
from collections.abc import Callable
from typing import Any

import numpy as np

from visforce_runtime.msgutil import MsgUtilError, class_of_type

__all__ = ["encoder", "serialize"]

# basic type -> (struct code, size, numpy dtype for fixed arrays, array typecode of sequences)
_BASIC: dict[str, tuple[str, int, str | None, str | None]] = {
    "boolean": ("?", 1, None, None),
    "octet": ("c", 1, None, None),
    "char": ("B", 1, "uint8", "B"),
    "uint8": ("B", 1, "uint8", "B"),
    "int8": ("b", 1, "int8", "b"),
    "uint16": ("H", 2, "uint16", "H"),
    "int16": ("h", 2, "int16", "h"),
    "uint32": ("I", 4, "uint32", "I"),
    "int32": ("i", 4, "int32", "i"),
    "uint64": ("Q", 8, "uint64", "Q"),
    "int64": ("q", 8, "int64", "q"),
    "float": ("f", 4, "float32", "f"),
    "double": ("d", 8, "float64", "d"),
}
_PAD = tuple(b"\0" * n for n in range(8))
_U32 = struct.Struct("<I")
_ENCODERS: dict[type, Callable[[Any], bytes] | None] = {}


class UnsupportedTypeError(Exception):
    """The type has a field kind this encoder does not cover."""


def _fixed(value: Any, dtype: np.dtype, n: int) -> bytes:
    if type(value) is np.ndarray and value.dtype == dtype and value.shape == (n,):
        return value.tobytes()  # what rosidl's setters store
    a = np.asarray(value, dtype=dtype)
    if a.shape != (n,):
        raise ValueError(f"array of {n} expected, got shape {a.shape}")
    return a.tobytes()


def _seq(value: Any, typecode: str, size: int) -> bytes:
    if isinstance(value, array.array) and value.typecode == typecode:
        return value.tobytes()
    if isinstance(value, np.ndarray):
        return np.asarray(value, dtype=f"<{typecode}").tobytes()
    a = array.array(typecode, value)
    if a.itemsize != size:
        raise ValueError(f"array typecode {typecode!r} is not {size} bytes here")
    return a.tobytes()


def _bools(value: Any, n: int | None) -> bytes:
    out = bytes(bool(x) for x in value)
    if n is not None and len(out) != n:
        raise ValueError(f"array of {n} expected, got {len(out)}")
    return out


def _octets(value: Any, n: int | None) -> bytes:
    out = value if isinstance(value, bytes | bytearray) else b"".join(value)
    if n is not None and len(out) != n:
        raise ValueError(f"array of {n} expected, got {len(out)}")
    return bytes(out)


class _Gen:
    """Source code of one encoding function; tracks the payload offset's known alignment."""

    def __init__(self) -> None:
        self.lines: list[str] = []
        self.consts: dict[str, Any] = {
            "_PAD": _PAD,
            "_U32": _U32,
            "_fixed": _fixed,
            "_seq": _seq,
            "_bools": _bools,
            "_octets": _octets,
        }
        self.k, self.off = 8, 0  # offset = off (mod k); k = 1: unknown
        self.group: list[tuple[str, str | None]] = []  # pending (struct code, expr); pad: None
        self.n = 0
        self.indent = "    "

    def tmp(self, stem: str) -> str:
        self.n += 1
        return f"_{stem}{self.n}"

    def emit(self, line: str) -> None:
        self.lines.append(self.indent + line)

    def flush(self) -> None:
        if not self.group:
            return
        fmt = "<" + "".join(code for code, _ in self.group)
        name = self.tmp("S")
        self.consts[name] = struct.Struct(fmt)
        args = ", ".join(expr for _, expr in self.group if expr is not None)
        self.emit(f"buf += {name}.pack({args})")
        self.group = []

    def align(self, size: int) -> None:
        """Pad to a multiple of ``size``: statically when the offset is known well enough."""
        if self.k >= size:
            pad = (-self.off) % size
            if pad:
                self.group.append(("x" * pad, None))
            self.off = (self.off + pad) % self.k
        else:
            self.flush()
            self.emit(f"buf += _PAD[(4 - len(buf)) % {size}]")
            self.k, self.off = size, 0

    def advance(self, nbytes: int) -> None:
        self.off = (self.off + nbytes) % self.k

    def unknown(self, k: int = 1) -> None:
        self.k, self.off = k, 0

    def primitive(self, code: str, size: int, expr: str) -> None:
        self.align(size)
        self.group.append((code, expr))
        self.advance(size)

    def raw(self, expr: str) -> None:
        self.flush()
        self.emit(f"buf += {expr}")


def _members(msg_type: type) -> list[tuple[str, Any]]:
    slots = [s for s in msg_type.__slots__ if s != "_check_fields"]
    types = msg_type.SLOT_TYPES
    if len(slots) != len(types):
        raise UnsupportedTypeError(f"{msg_type.__name__}: slots and SLOT_TYPES differ")
    return list(zip(slots, types, strict=True))


def _struct(g: _Gen, msg_type: type, obj: str) -> None:
    members = _members(msg_type)
    if not members:  # a message of constants only: IDL's one-byte placeholder member
        g.primitive("B", 1, "0")
    for slot, t in members:
        _field(g, t, f"{obj}.{slot}")


def _field(g: _Gen, t: Any, expr: str) -> None:
    kind = type(t).__name__
    if kind == "BasicType":
        if t.typename not in _BASIC:
            raise UnsupportedTypeError(f"basic type {t.typename}")
        code, size, _, _ = _BASIC[t.typename]
        g.primitive(code, size, expr)
    elif kind in ("UnboundedString", "BoundedString"):
        _string(g, expr, getattr(t, "maximum_size", None))
    elif kind == "NamespacedType":
        var = g.tmp("m")
        g.flush()
        g.emit(f"{var} = {expr}")
        _struct(g, class_of_type(t), var)
    elif kind == "Array":
        _array(g, t.value_type, expr, t.size)
    elif kind in ("UnboundedSequence", "BoundedSequence"):
        _array(g, t.value_type, expr, None, getattr(t, "maximum_size", None))
    else:
        raise UnsupportedTypeError(f"field kind {kind}")


def _string(g: _Gen, expr: str, bound: int | None = None) -> None:
    var = g.tmp("s")
    g.flush()
    g.emit(f"{var} = {expr}.encode()")
    if bound is not None:  # as serialize_message, which refuses an over-long bounded string
        g.emit(f"if len({var}) > {bound}:")
        g.emit(f"    raise ValueError('string longer than its bound {bound}')")
    g.primitive("I", 4, f"len({var}) + 1")
    g.flush()
    g.emit(f"buf += {var}")
    g.emit("buf += b'\\0'")
    g.unknown()


def _array(g: _Gen, vt: Any, expr: str, n: int | None, bound: int | None = None) -> None:
    """A fixed array (n elements) or a sequence (n None: uint32 count first; at most
    ``bound`` elements if it is bounded)."""
    var = g.tmp("a")
    g.flush()
    g.emit(f"{var} = {expr}")
    if bound is not None:
        g.emit(f"if len({var}) > {bound}:")
        g.emit(f"    raise ValueError('sequence longer than its bound {bound}')")
    if n is None:
        g.primitive("I", 4, f"len({var})")
    vkind = type(vt).__name__
    if vkind == "BasicType" and vt.typename in ("boolean", "octet"):
        fn = "_bools" if vt.typename == "boolean" else "_octets"
        g.raw(f"{fn}({var}, {n})")
        if n is None:
            g.unknown()
        else:
            g.advance(n)
        return
    if vkind == "BasicType":
        if vt.typename not in _BASIC:
            raise UnsupportedTypeError(f"basic type {vt.typename}")
        _, size, dtype, typecode = _BASIC[vt.typename]
        if n is not None:
            g.align(size)
            name = g.tmp("dt")
            g.consts[name] = np.dtype(dtype).newbyteorder("<")
            g.raw(f"_fixed({var}, {name}, {n})")
            g.advance(n * size)
            return
        # sequence: the elements are aligned only when there are any
        g.flush()
        if size > 4:
            g.emit(f"if {var}:")
            g.emit(f"    buf += _PAD[(4 - len(buf)) % {size}]")
        g.raw(f"_seq({var}, {typecode!r}, {size})")
        g.unknown(min(4, size))
        return
    # strings or messages: one element at a time, alignment known only at run time
    item = g.tmp("e")
    g.flush()
    g.emit(f"for {item} in {var}:")
    inner = _Gen()
    inner.consts = g.consts
    inner.n = g.n
    inner.indent = g.indent + "    "
    inner.unknown()
    if type(vt).__name__ in ("UnboundedString", "BoundedString"):
        _string(inner, item, getattr(vt, "maximum_size", None))
    elif type(vt).__name__ == "NamespacedType":
        _struct(inner, class_of_type(vt), item)
    else:
        raise UnsupportedTypeError(f"array of {type(vt).__name__}")
    inner.flush()
    g.lines.extend(inner.lines)
    g.n = inner.n
    if n is not None:
        g.emit(f"if len({var}) != {n}:")
        g.emit(f"    raise ValueError('array of {n} expected')")
    g.unknown()


def _generate(msg_type: type) -> Callable[[Any], bytes]:
    g = _Gen()
    g.emit("buf = bytearray(b'\\x00\\x01\\x00\\x00')")
    _struct(g, msg_type, "m")
    g.flush()
    g.emit("return bytes(buf)")
    src = "def encode(m):\n" + "\n".join(g.lines) + "\n"
    namespace = dict(g.consts)
    exec(
        compile(src, f"<cdr encoder {msg_type.__module__}.{msg_type.__name__}>", "exec"), namespace
    )  # noqa: S102
    fn = namespace["encode"]
    fn.source = src  # type: ignore[attr-defined]
    return fn


def encoder(msg_type: type) -> Callable[[Any], bytes] | None:
    """The encoding function of ``msg_type`` (cached), or None where it is not covered."""
    if msg_type in _ENCODERS:
        return _ENCODERS[msg_type]
    fn = None
    if sys.byteorder == "little":
        try:
            fn = _generate(msg_type)
        except (UnsupportedTypeError, MsgUtilError, AttributeError, ImportError):
            fn = None
    _ENCODERS[msg_type] = fn
    return fn


def serialize(msg: Any) -> bytes:
    """CDR bytes of ``msg``: the generated encoder, else ``serialize_message``.

    Raises:
        ValueError: a field value the type cannot hold (a fixed array of the wrong length, an
            int out of range, a str where a number goes): with an encoder this is an error,
            not a fallback, since ``serialize_message`` aborts the process on some of them.
    """
    fn = encoder(type(msg))
    if fn is None:
        from rclpy.serialization import serialize_message

        return serialize_message(msg)
    try:
        return fn(msg)
    except (struct.error, ValueError, TypeError, AttributeError, OverflowError) as exc:
        name = f"{type(msg).__module__.split('.')[0]}/{type(msg).__name__}"
        raise ValueError(f"cannot serialize a {name}: {exc}") from exc
