"""One declarative parameter table per core config, in the spirit of ros2_controllers'
``generate_parameter_library``. Nothing here imports rclpy: a core imports this module.

A table is a sequence of :class:`P` (name, default, description, range, unit, choices, array
length). :func:`specified` turns a class holding only methods into a frozen dataclass whose
fields, defaults and range checks all come from the table::

    CONTROLLER_SPEC = (
        P("beta", 0.1, "force-reference gain of eq. (12)", 0.0, 10.0),
        P("K_d", (20.0, 1.65), "damping gain of eq. (27)", 0.0, 500.0, unit="N m s/rad"),
    )

    @specified(CONTROLLER_SPEC)
    class ControllerConfig:
        def validate(self) -> None:   # optional: cross-field checks after the table's
            self.check_ranges()
            ...

From the same table come the node's declared parameters (:meth:`params`, handed to
``visforce_runtime.params.declare``, which builds the ROS descriptors), the conversion of a
parameter dict or a ``ros__parameters`` YAML file into the config (:meth:`from_params`,
:func:`read_params_file`), the YAML defaults check and the parameter table in ``docs/``
(:func:`markdown_table`). Nested configs (``jr3.noise_enabled``) are fields whose type is
another specified class: ``specified(TABLE, nested={"jr3": JR3Params})``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

__all__ = [
    "P",
    "SpecError",
    "flatten",
    "markdown_table",
    "read_params_file",
    "specified",
]

T = TypeVar("T")


class SpecError(ValueError):
    """A value, a key or a file does not fit the table; the message names the key."""


def _empty(value: Any) -> bool:
    return isinstance(value, str | list | tuple) and len(value) == 0


@dataclass(frozen=True)
class P:
    """One parameter: name, default, description, optional range, unit, choices, length.

    ``default`` fixes the type: bool, int, float, str, or a tuple/list of numbers (an array
    parameter; ``length`` its exact length, if fixed). ``lo``/``hi`` bound a number or every
    element of an array. :meth:`check` refuses, besides what ``lo``/``hi``, ``choices`` and
    ``length`` exclude, every non-finite number, and an empty string or array where the
    default is not empty: ``''``/``[]`` is a value only where it is the default (or the
    default is a bare type, no value), which the description then gives its meaning.
    """

    name: str
    default: Any
    description: str
    lo: float | None = None
    hi: float | None = None
    choices: Sequence[str] | None = None
    length: int | None = None  # exact array length, for array parameters
    read_only: bool = False
    unit: str = ""

    @property
    def is_array(self) -> bool:
        return isinstance(self.default, list | tuple)

    def check(self, value: Any) -> str | None:
        """None if ``value`` is acceptable, else a reason naming the parameter and value."""
        values = list(value) if isinstance(value, list | tuple) else [value]
        if self.length is not None and self.is_array and len(values) != self.length:
            return f"{self.name}: expected {self.length} values, got {len(values)}"
        if self.choices is not None and value not in self.choices:
            return f"{self.name}: '{value}' is not one of {', '.join(self.choices)}"
        bare_type = isinstance(self.default, type) or type(self.default).__name__ == "Type"
        if _empty(value) and not (_empty(self.default) or bare_type):
            return f"{self.name}: must not be empty"
        for v in values:
            if isinstance(v, bool) or not isinstance(v, int | float):
                continue
            if not math.isfinite(v):
                return f"{self.name}: value {v} is not finite"
            if self.lo is not None and v < self.lo or self.hi is not None and v > self.hi:
                return f"{self.name}: value {v} is outside [{self.lo}, {self.hi}]"
        return None

    def coerce(self, value: Any) -> Any:
        """``value`` in the table's type: arrays as tuples, an int where a float is declared
        as a float; a value of another type raises :class:`SpecError` naming the parameter."""
        d = self.default
        if self.is_array:
            if not isinstance(value, list | tuple) and not hasattr(value, "tolist"):
                raise SpecError(f"{self.name}: expected an array, got {value!r}")
            items = list(value.tolist() if hasattr(value, "tolist") else value)
            for kind, what in ((str, "strings"), (bool, "true or false")):
                if d and all(isinstance(x, kind) for x in d):  # a string or bool array
                    if not all(isinstance(x, kind) for x in items):
                        raise SpecError(f"{self.name}: expected {what}, got {value!r}")
                    return tuple(items)
            floats = bool(d) and all(isinstance(x, float) for x in d)
            out = []
            for x in items:
                if isinstance(x, bool) or not isinstance(x, int | float):
                    raise SpecError(f"{self.name}: expected numbers, got {value!r}")
                out.append(float(x) if floats else x)
            return tuple(out)
        if isinstance(d, bool):
            if not isinstance(value, bool):
                raise SpecError(f"{self.name}: expected true or false, got {value!r}")
            return value
        if isinstance(d, int):
            if isinstance(value, bool) or not isinstance(value, int):
                raise SpecError(f"{self.name}: expected an integer, got {value!r}")
            return value
        if isinstance(d, float):
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise SpecError(f"{self.name}: expected a number, got {value!r}")
            return float(value)
        if isinstance(d, str):
            if not isinstance(value, str):
                raise SpecError(f"{self.name}: expected a string, got {value!r}")
            return value
        return value

    def renamed(self, name: str) -> P:
        return dataclasses.replace(self, name=name)


def _python_type(p: P) -> Any:
    if p.is_array:
        return tuple
    return type(p.default)


def specified(
    table: Sequence[P], nested: Mapping[str, type] | None = None
) -> Callable[[type[T]], type[T]]:
    """Class decorator: a frozen dataclass whose fields are ``table`` (then ``nested``).

    The class gains ``SPEC`` (the table), ``NESTED``, :meth:`check_ranges`, ``validate``
    (= ``check_ranges`` unless the class defines its own), :meth:`params`, :meth:`from_params`
    and :meth:`to_params`. ``RANGES`` maps each numeric name to ``(lo, hi)``.
    """
    nested = dict(nested or {})
    names = [p.name for p in table]
    if len(set(names)) != len(names) or set(names) & set(nested):
        raise SpecError(f"duplicate names in the table: {names + list(nested)}")

    def decorate(cls: type[T]) -> type[T]:
        annotations: dict[str, Any] = {}
        for p in table:
            if "." in p.name:
                raise SpecError(f"{p.name}: a field name has no dots (use nested=)")
            annotations[p.name] = _python_type(p)
            default = tuple(p.default) if p.is_array else p.default
            setattr(cls, p.name, default)
        for key, sub in nested.items():
            annotations[key] = sub
            setattr(cls, key, dataclasses.field(default_factory=sub))
        cls.__annotations__ = {**annotations, **getattr(cls, "__annotations__", {})}
        cls.SPEC = tuple(table)  # type: ignore[attr-defined]
        cls.NESTED = nested  # type: ignore[attr-defined]
        cls.RANGES = {  # type: ignore[attr-defined]
            p.name: (p.lo, p.hi) for p in table if p.lo is not None and p.hi is not None
        }

        def check_ranges(self: Any, prefix: str = "") -> None:
            """Raise :class:`SpecError` naming the first field outside the table."""
            for p in table:
                reason = p.renamed(prefix + p.name).check(getattr(self, p.name))
                if reason:
                    raise SpecError(reason)
            for key in nested:
                sub = getattr(self, key)
                if hasattr(sub, "check_ranges"):
                    sub.check_ranges(prefix + key + ".")

        cls.check_ranges = check_ranges  # type: ignore[attr-defined]
        if "validate" not in cls.__dict__:
            cls.validate = check_ranges  # type: ignore[attr-defined]
        cls.params = classmethod(_params)  # type: ignore[attr-defined]
        cls.from_params = classmethod(_from_params)  # type: ignore[attr-defined]
        cls.to_params = _to_params  # type: ignore[attr-defined]
        return dataclasses.dataclass(frozen=True)(cls)

    return decorate


def _params(cls: Any, prefix: str = "") -> list[P]:
    """The table as ROS parameters, nested ones with dotted names (``jr3.noise_enabled``)."""
    out = [p.renamed(prefix + p.name) for p in cls.SPEC]
    for key, sub in cls.NESTED.items():
        if hasattr(sub, "params"):
            out += sub.params(prefix + key + ".")
    return out


def flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"jr3": {"noise": 1}}`` -> ``{"jr3.noise": 1}`` (dotted keys pass through)."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, Mapping):
            out.update(flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _from_params(cls: Any, values: Mapping[str, Any], *, strict: bool = True) -> Any:
    """The config from a (nested or dotted) parameter mapping; missing keys take the table's
    defaults. ``strict``: a key the table does not know raises :class:`SpecError` naming it
    (a node passes ``strict=False`` with its whole parameter dict, which holds other keys)."""
    flat = flatten(values)
    by_name = {p.name: p for p in cls.params()}
    if strict:
        unknown = sorted(set(flat) - set(by_name))
        if unknown:
            raise SpecError(f"{unknown[0]}: not a parameter of {cls.__name__}")
    return _build(cls, flat, "")


def _build(cls: Any, flat: Mapping[str, Any], prefix: str) -> Any:
    kwargs: dict[str, Any] = {}
    for p in cls.SPEC:
        key = prefix + p.name
        if key in flat:
            value = p.renamed(key).coerce(flat[key])
            reason = p.renamed(key).check(value)
            if reason:
                raise SpecError(reason)
            kwargs[p.name] = value
    for key, sub in cls.NESTED.items():
        if hasattr(sub, "SPEC"):
            kwargs[key] = _build(sub, flat, prefix + key + ".")
    cfg = cls(**kwargs)
    if not prefix:
        cfg.validate()
    return cfg


def _to_params(self: Any, prefix: str = "") -> dict[str, Any]:
    """The config as a flat parameter dict (dotted nested names, arrays as lists)."""
    out: dict[str, Any] = {}
    for p in self.SPEC:
        v = getattr(self, p.name)
        out[prefix + p.name] = list(v) if isinstance(v, tuple) else v
    for key in self.NESTED:
        sub = getattr(self, key)
        if hasattr(sub, "to_params"):
            out.update(sub.to_params(prefix + key + "."))
    return out


def read_params_file(path: str | Path, node: str) -> dict[str, Any]:
    """The ``ros__parameters`` of node ``node`` in a ROS 2 parameter file, flat and dotted,
    with rcl's matching: the sections ``/**``, ``node``, ``/node`` and ``/ns/node`` that apply
    (in file order, later ones override), nested mappings as dotted names. Raises
    :class:`SpecError` naming the file for malformed YAML or a section without
    ``ros__parameters``."""
    import yaml

    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise SpecError(f"{path}: {exc}") from None
    if not isinstance(doc, Mapping):
        raise SpecError(f"{path}: the top level must be a mapping of node names")
    base = node.rsplit("/", 1)[-1]
    out: dict[str, Any] = {}
    for key, section in doc.items():
        k = str(key)
        if not (k in ("/**", base, "/" + base) or k.endswith("/" + base)):
            continue
        if not isinstance(section, Mapping) or "ros__parameters" not in section:
            raise SpecError(f"{path}: section {k!r} has no ros__parameters")
        out.update(flatten(section["ros__parameters"] or {}))
    return out


def _fmt(v: Any) -> str:
    if isinstance(v, tuple | list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        return f"'{v}'" if v == "" else v
    return str(v).lower() if isinstance(v, bool) else str(v)


def markdown_table(params: Iterable[P]) -> str:
    """A Markdown table (name, default, range, unit, description) of ``params``."""
    rows = [
        "| name | default | range | unit | description |",
        "|---|---|---|---|---|",
    ]
    for p in params:
        if p.choices:
            rng = " / ".join(p.choices)
        elif p.lo is not None or p.hi is not None:
            rng = f"[{_fmt(p.lo)}, {_fmt(p.hi)}]"
        else:
            rng = ""
        if p.read_only:
            rng = (rng + " " if rng else "") + "(read-only)"
        desc = p.description.replace("|", "\\|")
        if type(p.default).__name__ == "Type":  # rclpy's Parameter.Type: a type, no value
            default = f"unset ({p.default.name.lower().replace('_', ' ')})"
        else:
            default = f"`{_fmt(p.default)}`"
        rows.append(f"| `{p.name}` | {default} | {rng} | {p.unit} | {desc} |")
    return "\n".join(rows) + "\n"
