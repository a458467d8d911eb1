"""Reader of the ROS 2 YAML launch format (``*.launch.yaml``), without ROS.

This is the functional core of ``visforce launch``: it turns a launch file and ``name:=value``
overrides into a list of :class:`NodeSpec` (package, executable and the exact ROS arguments of
each node). It starts nothing and never imports rclpy. The format is the one ``ros2 launch``
reads through ``launch_yaml``/``launch_ros``, so one file serves both::

    launch:
    - arg: {name: rate, default: "5.0", description: "talker rate [Hz]"}
    - node:
        pkg: visforce_cli
        exec: talker
        name: talker
        namespace: /demo
        output: screen
        args: "--foo"
        param:
        - {name: rate_hz, value: $(var rate)}
        - {from: $(find-pkg-share visforce_bringup)/config/talker.yaml}
        remap:
        - {from: chatter, to: /demo/words}

Actions: ``arg`` (name, default, description), ``let`` (name, value), ``node`` (pkg, exec,
name, namespace, param, remap, args, ros_args, output, env, launch-prefix, exec_name, cwd),
``include`` (file, arg), ``group`` (a list of actions, or scoped/forwarding/keep/children),
``push_ros_namespace`` (namespace), ``set_env``/``unset_env`` and ``log`` (message). Every
action takes the ``if``/``unless`` conditions. Substitutions: ``$(var NAME)``,
``$(env NAME [default])``, ``$(optenv NAME [default])``, ``$(find-pkg-share PKG)``,
``$(find-pkg-prefix PKG)``, ``$(find-exec NAME)``, ``$(dirname)``, ``$(filename)``,
``$(anon NAME)``, ``$(not X)``, ``$(and X Y)``, ``$(or X Y)``, ``$(equals X Y)``; they nest
and take quoted arguments (``$(env 'MY VAR' 'a default')``).

Parameter values follow ``ros2 launch``: a string is read as YAML after substitution (so
``"5.0"`` is a double and ``"'5.0'"`` a string), numbers, booleans and lists keep their YAML
type; each becomes ``-p name:=value`` with YAML rendering (``true``, ``[1.0, 2.0]``,
``'text'``). ``{from: FILE}`` becomes ``--params-file FILE`` after checking that FILE is YAML
with a ``ros__parameters`` section. Note that rcl gives ``-p`` values precedence over
parameter files whatever their order.

Differences from ``ros2 launch``: a relative ``include`` file is resolved against the including
file's directory; ``args``/``ros_args``/``launch-prefix`` strings are split like a shell
command line (quotes group words; substituted values are never split). Anything not listed
above (``respawn``, ``executable``, ``$(eval ...)``...) is refused with an error naming it
rather than silently ignored.
"""

from __future__ import annotations

import math
import os
import re
import secrets
import shlex
import shutil
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import yaml

from visforce_cli import executables

OUTPUTS = ("screen", "log", "both")
_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_NS_RE = re.compile(r"^(/|(/[A-Za-z_][A-Za-z0-9_]*)+)$")
_SUB_NAME_RE = re.compile(r"[A-Za-z0-9_-]+")
_MAX_INCLUDE_DEPTH = 32


class LaunchError(ValueError):
    """The launch description cannot be loaded; the message names the file, key and value."""


# ---- substitutions ----------------------------------------------------------------------


@dataclass(frozen=True)
class Sub:
    """One ``$(name arg ...)`` substitution; each argument is itself a list of parts."""

    name: str
    args: tuple[tuple[str | Sub, ...], ...] = ()


Part = str | Sub


def parse_substitutions(text: str) -> list[Part]:
    """Split ``text`` into literal strings and :class:`Sub` items; raises :class:`LaunchError`."""
    parts: list[Part] = []
    buf: list[str] = []
    i = 0
    while i < len(text):
        if text.startswith("$(", i):
            if buf:
                parts.append("".join(buf))
                buf = []
            sub, i = _parse_sub(text, i + 2)
            parts.append(sub)
        else:
            buf.append(text[i])
            i += 1
    if buf:
        parts.append("".join(buf))
    return parts


def _parse_sub(s: str, i: int) -> tuple[Sub, int]:
    start = i - 2
    while i < len(s) and s[i].isspace():
        i += 1
    m = _SUB_NAME_RE.match(s, i)
    if not m:
        raise LaunchError(f"substitution at column {start + 1} of {s!r} has no name")
    name = m.group(0)
    i = m.end()
    args: list[tuple[Part, ...]] = []
    while True:
        if i >= len(s):
            raise LaunchError(f"unterminated substitution '$({name}' in {s!r} (missing ')')")
        if s[i] == ")":
            return Sub(name, tuple(args)), i + 1
        if not s[i].isspace():
            raise LaunchError(f"expected a space or ')' after '$({name}' in {s!r}, got {s[i]!r}")
        while i < len(s) and s[i].isspace():
            i += 1
        if i < len(s) and s[i] != ")":
            arg, i = _parse_arg(s, i)
            args.append(arg)


def _append(parts: list[Part], item: Part) -> None:
    if isinstance(item, str) and parts and isinstance(parts[-1], str):
        parts[-1] += item
    elif item != "":
        parts.append(item)


def _parse_arg(s: str, i: int) -> tuple[tuple[Part, ...], int]:
    parts: list[Part] = []
    while i < len(s) and not s[i].isspace() and s[i] != ")":
        if s.startswith("$(", i):
            sub, i = _parse_sub(s, i + 2)
            _append(parts, sub)
        elif s[i] in "'\"":
            quote = s[i]
            i += 1
            while True:
                if i >= len(s):
                    raise LaunchError(f"unterminated quote {quote} in {s!r}")
                if s[i] == quote:
                    i += 1
                    break
                if s.startswith("$(", i):
                    sub, i = _parse_sub(s, i + 2)
                    _append(parts, sub)
                else:
                    _append(parts, s[i])
                    i += 1
        else:
            _append(parts, s[i])
            i += 1
    return tuple(parts), i


def parse_bool(text: str, what: str) -> bool:
    """``true``/``false``/``1``/``0`` (any case) as a bool; anything else is an error."""
    low = text.strip().lower()
    if low in ("true", "1"):
        return True
    if low in ("false", "0"):
        return False
    raise LaunchError(f"{what} must be true, false, 1 or 0, got {text!r}")


# ---- parameter values -------------------------------------------------------------------


def yaml_quote(text: str) -> str:
    """``text`` as a YAML single-quoted scalar (always read back as that string)."""
    return "'" + text.replace("'", "''") + "'"


def interpret_text(text: str) -> Any:
    """A string parameter value read as YAML, as ``ros2 launch`` does: ``"5"`` -> 5.

    Text that is not a YAML scalar or list (a mapping, ``null``, empty, invalid YAML) stays
    the string it is.
    """
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        return text
    if value is None or isinstance(value, dict):
        return text
    if isinstance(value, list) and any(isinstance(v, (list, dict)) or v is None for v in value):
        return text
    if not isinstance(value, (bool, int, float, str, list)):
        return text  # e.g. a YAML date: keep what the user wrote
    return value


def _render_scalar(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return ".nan"
        if math.isinf(value):
            return ".inf" if value > 0 else "-.inf"
        return repr(value)
    return yaml_quote(str(value))


def render_param_value(value: Any, what: str = "parameter") -> str:
    """Typed value -> the YAML text for ``-p name:=TEXT`` (true, 3, 2.5, 'text', [1, 2]).

    Lists must be non-empty and of one type (integers mixed with floats become floats), as
    ROS 2 parameters require; other values raise :class:`LaunchError` naming ``what``.
    """
    if isinstance(value, (bool, int, float, str)):
        return _render_scalar(value)
    if isinstance(value, (list, tuple)):
        if not value:
            raise LaunchError(f"{what}: an empty list has no parameter type")
        kinds = set()
        for v in value:
            if isinstance(v, bool):
                kinds.add("bool")
            elif isinstance(v, int):
                kinds.add("int")
            elif isinstance(v, float):
                kinds.add("float")
            elif isinstance(v, str):
                kinds.add("str")
            else:
                raise LaunchError(
                    f"{what}: list items must be bool, int, float or string, got {v!r}"
                )
        if kinds == {"int", "float"}:
            value = [float(v) for v in value]
        elif len(kinds) > 1:
            raise LaunchError(
                f"{what}: list items must all have one type, got {', '.join(sorted(kinds))}"
                f" in {value!r}"
            )
        return "[" + ", ".join(_render_scalar(v) for v in value) + "]"
    raise LaunchError(
        f"{what}: value must be a string, number, boolean or list, got "
        f"{type(value).__name__} {value!r}"
    )


def _has_ros_parameters(node: Any, depth: int = 0) -> bool:
    if not isinstance(node, dict) or depth > 16:
        return False
    return any(
        k == "ros__parameters" or _has_ros_parameters(v, depth + 1) for k, v in node.items()
    )


def check_params_file(path: str, what: str = "parameter file") -> None:
    """Raise :class:`LaunchError` unless ``path`` is a YAML file with ``ros__parameters``."""
    if not os.path.isfile(path):
        raise LaunchError(f"{what}: '{path}' does not exist or is not a file")
    try:
        with open(path, encoding="utf-8") as fh:
            data = yaml.safe_load(fh)
    except yaml.YAMLError as exc:
        raise LaunchError(f"{what}: '{path}' is not valid YAML: {exc}") from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise LaunchError(f"{what}: cannot read '{path}': {exc}") from exc
    if not _has_ros_parameters(data):
        raise LaunchError(
            f"{what}: '{path}' has no 'ros__parameters' section (expected e.g. "
            "'/**:\\n  ros__parameters:\\n    name: value')"
        )


# ---- the launch description -------------------------------------------------------------


@dataclass
class ArgSpec:
    """A declared launch argument."""

    name: str
    default: str | None
    description: str
    where: str


@dataclass
class NodeSpec:
    """Everything needed to start one node; :meth:`command` gives its argv."""

    package: str
    executable: str
    where: str
    name: str | None = None
    namespace: str | None = None
    arguments: list[str] = field(default_factory=list)
    ros_arguments: list[str] = field(default_factory=list)  # -r/-p/--params-file, in order
    extra_ros_args: list[str] = field(default_factory=list)  # the `ros_args` attribute
    output: str = "log"
    env: dict[str, str] = field(default_factory=dict)  # full environment of the process
    prefix: list[str] = field(default_factory=list)
    cwd: str | None = None
    label: str = ""  # unique name used to prefix output lines

    def command(self, executable_path: str) -> list[str]:
        """argv: ``[prefix...] EXE [args...] --ros-args -r __node:=N -r __ns:=/NS ...``."""
        ros: list[str] = []
        if self.name:
            ros += ["-r", f"__node:={self.name}"]
        if self.namespace:
            ros += ["-r", f"__ns:={self.namespace}"]
        ros += self.ros_arguments + self.extra_ros_args
        cmd = [*self.prefix, executable_path, *self.arguments]
        return cmd + (["--ros-args", *ros] if ros else [])


@dataclass
class LaunchDescription:
    """A loaded launch file: the nodes to start, declared arguments and log messages."""

    file: str
    nodes: list[NodeSpec]
    arguments: list[ArgSpec]
    messages: list[str]
    unused_overrides: list[str]


@dataclass
class _Scope:
    file: str
    vars: dict[str, str]
    env: dict[str, str]
    namespace: str = ""

    def copy(self) -> _Scope:
        return _Scope(self.file, dict(self.vars), dict(self.env), self.namespace)


_COMMON = ("if", "unless")
_ACTION_KEYS: dict[str, tuple[str, ...]] = {
    "arg": ("name", "default", "description"),
    "let": ("name", "value"),
    "node": (
        "pkg",
        "exec",
        "name",
        "namespace",
        "param",
        "remap",
        "args",
        "ros_args",
        "output",
        "env",
        "launch-prefix",
        "exec_name",
        "cwd",
    ),
    "include": ("file", "arg"),
    "group": ("scoped", "forwarding", "keep", "children"),
    "push_ros_namespace": ("namespace",),
    "set_env": ("name", "value"),
    "unset_env": ("name",),
    "log": ("message",),
}
_ALIASES = {
    "push-ros-namespace": "push_ros_namespace",
    "set-env": "set_env",
    "unset-env": "unset_env",
    "executable_name": "exec_name",
}
_UNSUPPORTED = {
    "respawn",
    "respawn_delay",
    "shell",
    "emulate_tty",
    "sigterm_timeout",
    "sigkill_timeout",
    "on_exit",
    "executable",
    "composable_node",
    "node_container",
    "load_composable_node",
    "set_parameter",
    "set_parameters_from_file",
    "set_remap",
    "timer",
}
SUBSTITUTIONS = (
    "var",
    "env",
    "optenv",
    "find-pkg-share",
    "find-pkg-prefix",
    "find-exec",
    "dirname",
    "filename",
    "anon",
    "not",
    "and",
    "or",
    "equals",
)


class _Loader:
    def __init__(
        self,
        overrides: Mapping[str, str],
        env: Mapping[str, str],
        find_share: Callable[[str], str],
        find_prefix: Callable[[str], str],
        lenient: bool = False,
    ) -> None:
        self.lenient = lenient
        self.overrides = dict(overrides)
        self.env = dict(env)
        self.find_share = find_share
        self.find_prefix = find_prefix
        self.nodes: list[NodeSpec] = []
        self.arguments: list[ArgSpec] = []
        self.messages: list[str] = []
        self.declared: set[str] = set()
        self.anon: dict[str, str] = {}
        self.files: list[str] = []

    # -- substitution evaluation --

    def subst(self, value: Any, scope: _Scope, where: str) -> str:
        """Evaluate the substitutions of a string attribute (numbers/bools become text)."""
        if isinstance(value, bool):
            return "true" if value else "false"
        if isinstance(value, (int, float)):
            return str(value)
        if not isinstance(value, str):
            raise LaunchError(f"{where}: expected a string, got {type(value).__name__} {value!r}")
        try:
            return self.eval_parts(parse_substitutions(value), scope)
        except LaunchError as exc:
            raise LaunchError(f"{where}: {exc}") from None

    def eval_parts(self, parts: list[Part] | tuple[Part, ...], scope: _Scope) -> str:
        return "".join(p if isinstance(p, str) else self.eval_sub(p, scope) for p in parts)

    def eval_sub(self, sub: Sub, scope: _Scope) -> str:
        args = [self.eval_parts(a, scope) for a in sub.args]
        name = sub.name

        def arity(lo: int, hi: int) -> None:
            if not lo <= len(args) <= hi:
                want = str(lo) if lo == hi else f"{lo} to {hi}"
                raise LaunchError(f"$({name}) takes {want} argument(s), got {len(args)}")

        if name == "var":
            arity(1, 1)
            if args[0] not in scope.vars:
                known = ", ".join(sorted(scope.vars)) or "none"
                raise LaunchError(
                    f"$(var {args[0]}): no launch argument or variable '{args[0]}' is defined"
                    f" here (defined: {known})"
                )
            return scope.vars[args[0]]
        if name in ("env", "optenv"):
            arity(1, 2)
            if args[0] in scope.env:
                return scope.env[args[0]]
            if len(args) == 2:
                return args[1]
            if name == "optenv":
                return ""
            raise LaunchError(
                f"$(env {args[0]}): environment variable '{args[0]}' is not set "
                f"(give a default: $(env {args[0]} DEFAULT))"
            )
        if name in ("find-pkg-share", "find-pkg-prefix"):
            arity(1, 1)
            try:
                finder = self.find_share if name == "find-pkg-share" else self.find_prefix
                return finder(args[0])
            except LookupError as exc:
                raise LaunchError(f"$({name} {args[0]}): {exc}") from None
        if name == "find-exec":
            arity(1, 1)
            found = shutil.which(args[0], path=scope.env.get("PATH"))
            if not found:
                raise LaunchError(f"$(find-exec {args[0]}): '{args[0]}' not found on PATH")
            return found
        if name == "dirname":
            arity(0, 0)
            return os.path.dirname(scope.file)
        if name == "filename":
            arity(0, 0)
            return scope.file
        if name == "anon":
            arity(1, 1)
            return self.anon.setdefault(args[0], f"{args[0]}_{secrets.token_hex(4)}")
        if name == "not":
            arity(1, 1)
            return "false" if parse_bool(args[0], "$(not) argument") else "true"
        if name in ("and", "or"):
            arity(2, 2)
            a, b = (parse_bool(x, f"$({name}) argument") for x in args)
            return "true" if (a and b if name == "and" else a or b) else "false"
        if name == "equals":
            arity(2, 2)
            return "true" if _normalise(args[0]) == _normalise(args[1]) else "false"
        raise LaunchError(
            f"unsupported substitution '$({name} ...)'; supported: {', '.join(SUBSTITUTIONS)}"
        )

    # -- structure checks --

    @staticmethod
    def fields(action: str, body: Any, where: str) -> dict[str, Any]:
        if not isinstance(body, dict):
            raise LaunchError(
                f"{where}: '{action}' must be a mapping of attributes, got "
                f"{type(body).__name__} {body!r}"
            )
        allowed = _ACTION_KEYS[action] + _COMMON
        out: dict[str, Any] = {}
        for key, value in body.items():
            k = _ALIASES.get(key, key) if isinstance(key, str) else key
            if k not in allowed:
                hint = (
                    " (not supported by visforce launch)"
                    if k in _UNSUPPORTED
                    else f" (allowed: {', '.join(allowed)})"
                )
                raise LaunchError(f"{where}: unknown key '{key}' in '{action}'{hint}")
            out[k] = value
        return out

    def text(
        self, body: dict[str, Any], key: str, scope: _Scope, where: str, required: bool = False
    ) -> str | None:
        if key not in body or body[key] is None:
            if required:
                raise LaunchError(f"{where}: missing required key '{key}'")
            return None
        value = body[key]
        if isinstance(value, (list, dict)):
            raise LaunchError(
                f"{where}.{key}: expected a string, got {type(value).__name__} {value!r}"
            )
        return self.subst(value, scope, f"{where}.{key}")

    def words(self, value: Any, scope: _Scope, where: str) -> list[str]:
        """A command-line string (or list) -> argv words; substituted values stay whole."""
        if value is None:
            return []
        if isinstance(value, list):
            return [self.subst(v, scope, f"{where}[{i}]") for i, v in enumerate(value)]
        if not isinstance(value, str):
            raise LaunchError(
                f"{where}: expected a string of arguments, got {type(value).__name__} {value!r}"
            )
        try:
            parts = parse_substitutions(value)
        except LaunchError as exc:
            raise LaunchError(f"{where}: {exc}") from None
        values: dict[str, str] = {}
        template = []
        for p in parts:
            if isinstance(p, str):
                template.append(p)
            else:
                key = f"\x00{len(values)}\x00"
                try:
                    values[key] = self.eval_sub(p, scope)
                except LaunchError as exc:
                    raise LaunchError(f"{where}: {exc}") from None
                template.append(key)
        try:
            words = shlex.split("".join(template))
        except ValueError as exc:
            raise LaunchError(f"{where}: cannot split {value!r} into arguments: {exc}") from None
        out = []
        for w in words:
            for key, val in values.items():
                w = w.replace(key, val)
            out.append(w)
        return out

    def condition(self, body: dict[str, Any], scope: _Scope, where: str) -> bool:
        for key in _COMMON:
            if key in body:
                value = self.text(body, key, scope, where)
                truth = parse_bool(value or "", f"{where}.{key}")
                if truth != (key == "if"):
                    return False
        return True

    # -- files and actions --

    def load_file(self, path: str, scope: _Scope, where: str) -> None:
        path = os.path.abspath(path)
        if path in self.files:
            chain = " -> ".join(self.files + [path])
            raise LaunchError(f"{where}: include cycle: {chain}")
        if len(self.files) >= _MAX_INCLUDE_DEPTH:
            raise LaunchError(f"{where}: includes nested deeper than {_MAX_INCLUDE_DEPTH}")
        if not path.endswith((".yaml", ".yml")):
            raise LaunchError(
                f"{where}: '{path}' is not a YAML launch file (.yaml/.yml); Python and XML "
                "launch files are not supported by visforce launch"
            )
        try:
            with open(path, encoding="utf-8") as fh:
                data = yaml.safe_load(fh)
        except OSError as exc:
            raise LaunchError(f"{where}: cannot read launch file '{path}': {exc}") from None
        except yaml.YAMLError as exc:
            raise LaunchError(f"{path}: not valid YAML: {exc}") from None
        name = os.path.basename(path)
        if not isinstance(data, dict) or "launch" not in data:
            raise LaunchError(f"{name}: missing the top-level 'launch' key (a list of actions)")
        extra = [k for k in data if k != "launch"]
        if extra:
            raise LaunchError(f"{name}: unknown top-level key '{extra[0]}' (only 'launch')")
        actions = data["launch"]
        if not isinstance(actions, list):
            raise LaunchError(
                f"{name}: 'launch' must be a list of actions, got {type(actions).__name__}"
            )
        self.files.append(path)
        try:
            scope.file = path
            self.actions(actions, scope, f"{name}: launch")
        finally:
            self.files.pop()

    def actions(self, items: list[Any], scope: _Scope, where: str) -> None:
        for i, item in enumerate(items):
            here = f"{where}[{i}]"
            if not isinstance(item, dict) or len(item) != 1:
                raise LaunchError(
                    f"{here}: each action must be a mapping with exactly one key such as "
                    f"'node:' or 'arg:', got {item!r}"
                )
            ((key, body),) = item.items()
            action = _ALIASES.get(key, key) if isinstance(key, str) else key
            if action not in _ACTION_KEYS:
                hint = (
                    "not supported by visforce launch"
                    if action in _UNSUPPORTED
                    else f"supported: {', '.join(_ACTION_KEYS)}"
                )
                raise LaunchError(f"{here}: unknown action '{key}' ({hint})")
            getattr(self, "do_" + action)(body, scope, f"{here}.{key}")

    def do_arg(self, body: Any, scope: _Scope, where: str) -> None:
        f = self.fields("arg", body, where)
        _require(f, ("name",), where)
        if not self.condition(f, scope, where):
            return
        name = self.text(f, "name", scope, where, required=True) or ""
        default = self.text(f, "default", scope, where)
        description = self.text(f, "description", scope, where) or ""
        self.arguments.append(ArgSpec(name, default, description, where))
        self.declared.add(name)
        if name in scope.vars:
            return
        if default is None and self.lenient:
            default = f"<{name}>"
        if default is None:
            raise LaunchError(
                f"launch argument '{name}' ({where}) has no default and was not given: "
                f"add {name}:=VALUE to the command line"
            )
        scope.vars[name] = default

    def do_let(self, body: Any, scope: _Scope, where: str) -> None:
        f = self.fields("let", body, where)
        name = self.text(f, "name", scope, where, required=True) or ""
        value = self.text(f, "value", scope, where, required=True) or ""
        if self.condition(f, scope, where):
            scope.vars[name] = value

    def do_log(self, body: Any, scope: _Scope, where: str) -> None:
        f = self.fields("log", body, where)
        message = self.text(f, "message", scope, where, required=True) or ""
        if self.condition(f, scope, where):
            self.messages.append(message)

    def do_set_env(self, body: Any, scope: _Scope, where: str) -> None:
        f = self.fields("set_env", body, where)
        name = self.text(f, "name", scope, where, required=True) or ""
        value = self.text(f, "value", scope, where, required=True) or ""
        if self.condition(f, scope, where):
            scope.env[name] = value

    def do_unset_env(self, body: Any, scope: _Scope, where: str) -> None:
        f = self.fields("unset_env", body, where)
        name = self.text(f, "name", scope, where, required=True) or ""
        if self.condition(f, scope, where):
            scope.env.pop(name, None)

    def do_push_ros_namespace(self, body: Any, scope: _Scope, where: str) -> None:
        f = self.fields("push_ros_namespace", body, where)
        ns = self.text(f, "namespace", scope, where, required=True) or ""
        if self.condition(f, scope, where):
            scope.namespace = join_namespace(scope.namespace, ns, f"{where}.namespace")

    def do_group(self, body: Any, scope: _Scope, where: str) -> None:
        if isinstance(body, list):
            body = {"children": body}
        f = self.fields("group", body, where)
        if not self.condition(f, scope, where):
            return
        children = f.get("children", [])
        if not isinstance(children, list):
            raise LaunchError(f"{where}.children: must be a list of actions")
        scoped = parse_bool(self.text(f, "scoped", scope, where) or "true", f"{where}.scoped")
        forwarding = parse_bool(
            self.text(f, "forwarding", scope, where) or "true", f"{where}.forwarding"
        )
        inner = scope.copy() if scoped else scope
        if not forwarding:
            inner.vars = {}
            for j, item in enumerate(_list_of_dicts(f.get("keep"), f"{where}.keep")):
                k = self.text(item, "name", scope, f"{where}.keep[{j}]", required=True) or ""
                inner.vars[k] = self.text(item, "value", scope, f"{where}.keep[{j}]") or ""
        self.actions(children, inner, f"{where}.children")

    def do_include(self, body: Any, scope: _Scope, where: str) -> None:
        f = self.fields("include", body, where)
        _require(f, ("file",), where)
        if not self.condition(f, scope, where):
            return
        path = self.text(f, "file", scope, where, required=True) or ""
        if not os.path.isabs(path):
            path = os.path.join(os.path.dirname(scope.file), path)
        inner = scope.copy()
        for j, item in enumerate(_list_of_dicts(f.get("arg"), f"{where}.arg")):
            here = f"{where}.arg[{j}]"
            extra = set(item) - {"name", "value"}
            if extra:
                raise LaunchError(f"{here}: unknown key '{sorted(extra)[0]}' (name, value)")
            name = self.text(item, "name", scope, here, required=True) or ""
            inner.vars[name] = self.text(item, "value", scope, here, required=True) or ""
        self.load_file(path, inner, where)

    def do_node(self, body: Any, scope: _Scope, where: str) -> None:
        f = self.fields("node", body, where)
        _require(f, ("pkg", "exec"), where)
        if not self.condition(f, scope, where):
            return
        pkg = self.text(f, "pkg", scope, where, required=True) or ""
        exe = self.text(f, "exec", scope, where, required=True) or ""
        if not pkg or not exe:
            raise LaunchError(f"{where}: 'pkg' and 'exec' must not be empty")
        name = self.text(f, "name", scope, where)
        if name is not None and not _NAME_RE.match(name):
            raise LaunchError(
                f"{where}.name: invalid node name {name!r} (letters, digits and '_', "
                "not starting with a digit)"
            )
        ns_attr = self.text(f, "namespace", scope, where)
        namespace = None
        if ns_attr is not None or scope.namespace:
            namespace = join_namespace(scope.namespace, ns_attr or "", f"{where}.namespace")
        output = self.text(f, "output", scope, where) or "log"
        if output not in OUTPUTS:
            raise LaunchError(
                f"{where}.output: must be one of {', '.join(OUTPUTS)}, got {output!r}"
            )
        env = dict(scope.env)
        for j, item in enumerate(_list_of_dicts(f.get("env"), f"{where}.env")):
            here = f"{where}.env[{j}]"
            key = self.text(item, "name", scope, here, required=True) or ""
            env[key] = self.text(item, "value", scope, here, required=True) or ""
        spec = NodeSpec(
            package=pkg,
            executable=exe,
            where=where,
            name=name,
            namespace=namespace,
            arguments=self.words(f.get("args"), scope, f"{where}.args"),
            extra_ros_args=self.words(f.get("ros_args"), scope, f"{where}.ros_args"),
            output=output,
            env=env,
            prefix=self.words(f.get("launch-prefix"), scope, f"{where}.launch-prefix"),
            cwd=self.text(f, "cwd", scope, where),
            label=self.text(f, "exec_name", scope, where) or name or exe,
        )
        for j, item in enumerate(_list_of_dicts(f.get("param"), f"{where}.param")):
            spec.ros_arguments += self.param(item, scope, f"{where}.param[{j}]", prefix="")
        for j, item in enumerate(_list_of_dicts(f.get("remap"), f"{where}.remap")):
            here = f"{where}.remap[{j}]"
            extra = set(item) - {"from", "to"}
            if extra:
                raise LaunchError(f"{here}: unknown key '{sorted(extra)[0]}' (from, to)")
            src = self.text(item, "from", scope, here, required=True)
            dst = self.text(item, "to", scope, here, required=True)
            if not src or not dst:
                raise LaunchError(f"{here}: 'from' and 'to' must not be empty")
            spec.ros_arguments += ["-r", f"{src}:={dst}"]
        self.nodes.append(spec)

    def param(self, item: dict[str, Any], scope: _Scope, where: str, prefix: str) -> list[str]:
        extra = set(item) - {"name", "value", "from", "param"}
        if extra:
            raise LaunchError(f"{where}: unknown key '{sorted(extra)[0]}' (name, value, from)")
        if "from" in item:
            if prefix or set(item) != {"from"}:
                raise LaunchError(f"{where}: 'from' (a parameter file) stands alone")
            path = self.text(item, "from", scope, where, required=True) or ""
            if not os.path.isabs(path):
                path = os.path.abspath(path)
            if not self.lenient:
                check_params_file(path, f"{where}.from")
            return ["--params-file", path]
        name = self.text(item, "name", scope, where, required=True) or ""
        full = f"{prefix}.{name}" if prefix else name
        if "param" in item:
            if "value" in item:
                raise LaunchError(f"{where}: 'value' and nested 'param' exclude each other")
            out: list[str] = []
            for j, sub in enumerate(_list_of_dicts(item["param"], f"{where}.param")):
                out += self.param(sub, scope, f"{where}.param[{j}]", prefix=full)
            return out
        if "value" not in item or item["value"] is None:
            raise LaunchError(f"{where}: parameter '{full}' needs a 'value'")
        value = self.param_value(item["value"], scope, f"{where}.value")
        return ["-p", f"{full}:={render_param_value(value, f'{where}.value ({full})')}"]

    def param_value(self, raw: Any, scope: _Scope, where: str) -> Any:
        if isinstance(raw, str):
            return interpret_text(self.subst(raw, scope, where))
        if isinstance(raw, list):
            return [self.param_value(v, scope, f"{where}[{i}]") for i, v in enumerate(raw)]
        return raw


def _normalise(text: str) -> Any:
    low = text.strip().lower()
    if low in ("true", "false"):
        return low == "true"
    try:
        return float(text)
    except ValueError:
        return text


def _require(body: dict[str, Any], keys: tuple[str, ...], where: str) -> None:
    for key in keys:
        if body.get(key) is None:
            raise LaunchError(f"{where}: missing required key '{key}'")


def _list_of_dicts(value: Any, where: str) -> list[dict[str, Any]]:
    if value is None:
        return []
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise LaunchError(f"{where}: must be a list of mappings, got {value!r}")
    return value


def join_namespace(base: str, ns: str, where: str = "namespace") -> str:
    """Resolve ``ns`` against a pushed namespace ``base``; validate it like rcl does."""
    full = ns if ns.startswith("/") else base.rstrip("/") + "/" + ns
    full = full.rstrip("/") or "/"
    if not _NS_RE.match(full):
        raise LaunchError(
            f"{where}: invalid namespace {full!r} ('/'-separated names of letters, digits "
            "and '_', each not starting with a digit)"
        )
    return full


def parse_overrides(items: list[str]) -> dict[str, str]:
    """``["a:=1", "b:=x"]`` -> ``{"a": "1", "b": "x"}``; raises :class:`LaunchError`."""
    out: dict[str, str] = {}
    for item in items:
        name, sep, value = item.partition(":=")
        if not sep or not name:
            raise LaunchError(f"launch argument {item!r} must be written name:=value")
        out[name] = value
    return out


def load(
    path: str,
    overrides: Mapping[str, str] | None = None,
    env: Mapping[str, str] | None = None,
    find_share: Callable[[str], str] | None = None,
    find_prefix: Callable[[str], str] | None = None,
    lenient: bool = False,
) -> LaunchDescription:
    """Load a YAML launch file with ``name:=value`` overrides into a :class:`LaunchDescription`.

    ``env`` (default ``os.environ``) is what ``$(env)`` reads and what nodes inherit;
    ``find_share``/``find_prefix`` default to the ament index. Raises :class:`LaunchError` with
    a message naming the file, the key path (``launch[1].node.param[0]``) and the bad value.
    ``lenient`` (for ``--show-args``) lets arguments without a value and parameter files pass.
    """
    env = dict(os.environ if env is None else env)
    loader = _Loader(
        overrides or {},
        env,
        find_share or executables.package_share,
        find_prefix or executables.package_prefix,
        lenient,
    )
    scope = _Scope(os.path.abspath(path), dict(overrides or {}), env)
    if not os.path.exists(path):
        raise LaunchError(f"launch file '{path}' does not exist")
    loader.load_file(path, scope, "command line")
    seen: dict[str, int] = {}
    for node in loader.nodes:
        base = node.label
        seen[base] = seen.get(base, 0) + 1
        if seen[base] > 1:
            node.label = f"{base}-{seen[base]}"
    unused = sorted(set(loader.overrides) - loader.declared)
    return LaunchDescription(
        os.path.abspath(path), loader.nodes, loader.arguments, loader.messages, unused
    )
