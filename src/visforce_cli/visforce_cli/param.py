"""``visforce param``: list, get, set, describe and dump node parameters (like ``ros2 param``).

    visforce param list [NODE] [-t]
    visforce param get /talker message              -> String value is: hello
    visforce param set /talker rate_hz 20.0         -> Set parameter successful
    visforce param describe /talker rate_hz
    visforce param dump /talker [-o FILE]           -> /talker: ros__parameters: ...

Everything goes through the node's standard parameter services (``/<node>/list_parameters``,
``get_parameters``, ``set_parameters``, ``describe_parameters``; rcl_interfaces/srv), so it
works with any ROS 2 node. ``set`` parses VALUE as YAML (``true``, ``3``, ``2.5``, ``[1, 2]``,
text) and, when the parameter is declared with a static type, converts an integer to a
double (``rate_hz 20``) or a number to a string as the declaration requires. A rejected value
prints ``Setting parameter failed: <the node's reason>`` and exits 1. ``dump`` writes the
``ros__parameters`` YAML that ``--ros-args --params-file FILE`` loads back.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Mapping
from typing import Any

import yaml
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterDescriptor, ParameterType, ParameterValue
from rcl_interfaces.srv import (
    DescribeParameters,
    GetParameters,
    ListParameters,
    SetParameters,
)

from visforce_cli.common import (
    CliError,
    add_verb,
    cli_node,
    domain_note,
    is_hidden_name,
    other_nodes,
    out,
    positive_timeout,
    run_verb,
    settle,
    verb_parser,
)
from visforce_runtime import msgutil

PROG = "visforce param"
ERRORS = (CliError, msgutil.MsgUtilError)
"""What a verb raises for a one-line error and exit code 1."""
DEFAULT_TIMEOUT_S = 5.0
"""Longest wait for a node's parameter services and for each answer."""

TYPE_NAMES = {
    ParameterType.PARAMETER_NOT_SET: "not set",
    ParameterType.PARAMETER_BOOL: "boolean",
    ParameterType.PARAMETER_INTEGER: "integer",
    ParameterType.PARAMETER_DOUBLE: "double",
    ParameterType.PARAMETER_STRING: "string",
    ParameterType.PARAMETER_BYTE_ARRAY: "byte array",
    ParameterType.PARAMETER_BOOL_ARRAY: "boolean array",
    ParameterType.PARAMETER_INTEGER_ARRAY: "integer array",
    ParameterType.PARAMETER_DOUBLE_ARRAY: "double array",
    ParameterType.PARAMETER_STRING_ARRAY: "string array",
}

_GET_LABELS = {
    ParameterType.PARAMETER_BOOL: "Boolean value is:",
    ParameterType.PARAMETER_INTEGER: "Integer value is:",
    ParameterType.PARAMETER_DOUBLE: "Double value is:",
    ParameterType.PARAMETER_STRING: "String value is:",
    ParameterType.PARAMETER_BYTE_ARRAY: "Byte values are:",
    ParameterType.PARAMETER_BOOL_ARRAY: "Boolean values are:",
    ParameterType.PARAMETER_INTEGER_ARRAY: "Integer values are:",
    ParameterType.PARAMETER_DOUBLE_ARRAY: "Double values are:",
    ParameterType.PARAMETER_STRING_ARRAY: "String values are:",
}


# --------------------------------------------------------------------------------------------
# Pure helpers (no ROS communication)
# --------------------------------------------------------------------------------------------


def resolve_node_name(name: str) -> str:
    """Fully qualified node name: ``talker`` -> ``/talker``, ``ns/cam/`` -> ``/ns/cam``."""
    text = str(name).strip().strip("/")
    if not text or not all(part.replace("_", "a").isalnum() for part in text.split("/")):
        raise CliError(f"invalid node name '{name}': expected e.g. '/talker' or '/namespace/node'")
    return "/" + text


def python_to_parameter_value(value: Any) -> ParameterValue:
    """A ParameterValue for a Python bool, int, float, str or homogeneous list.

    Lists mixing integers and floats become double arrays; any other mixture, dicts and
    None raise CliError.
    """
    pv = ParameterValue()
    if isinstance(value, bool):
        pv.type, pv.bool_value = ParameterType.PARAMETER_BOOL, value
    elif isinstance(value, int):
        pv.type, pv.integer_value = ParameterType.PARAMETER_INTEGER, value
    elif isinstance(value, float):
        pv.type, pv.double_value = ParameterType.PARAMETER_DOUBLE, value
    elif isinstance(value, str):
        pv.type, pv.string_value = ParameterType.PARAMETER_STRING, value
    elif isinstance(value, (list, tuple)):
        items = list(value)
        if items and all(isinstance(v, bool) for v in items):
            pv.type, pv.bool_array_value = ParameterType.PARAMETER_BOOL_ARRAY, items
        elif all(isinstance(v, int) and not isinstance(v, bool) for v in items):
            pv.type, pv.integer_array_value = ParameterType.PARAMETER_INTEGER_ARRAY, items
        elif all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in items):
            pv.type = ParameterType.PARAMETER_DOUBLE_ARRAY
            pv.double_array_value = [float(v) for v in items]
        elif all(isinstance(v, str) for v in items):
            pv.type, pv.string_array_value = ParameterType.PARAMETER_STRING_ARRAY, items
        else:
            raise CliError(
                f"unsupported parameter value {items!r}: arrays must hold only booleans, "
                "only numbers or only strings"
            )
    else:
        raise CliError(
            f"unsupported parameter value {value!r}: use a boolean, integer, double, string "
            "or a list of one of these"
        )
    return pv


def parse_parameter_value(text: str) -> ParameterValue:
    """VALUE of ``param set`` parsed as YAML (like ``ros2 param set``).

    ``true`` -> bool, ``3`` -> integer, ``2.5`` -> double, ``[1, 2]`` -> integer array,
    anything else (including ``''`` and YAML that is not a scalar or list) -> the text itself.
    """
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        value = text
    if value is None or isinstance(value, Mapping):
        value = text
    if isinstance(value, (list, tuple)):
        try:
            return python_to_parameter_value(value)
        except CliError:
            value = text
    if not isinstance(value, (bool, int, float, str)):
        value = text  # e.g. YAML dates
    return python_to_parameter_value(value)


def parameter_value_to_python(pv: ParameterValue) -> Any:
    """The Python value held by a ParameterValue (arrays as lists; None if not set)."""
    t = pv.type
    if t == ParameterType.PARAMETER_BOOL:
        return pv.bool_value
    if t == ParameterType.PARAMETER_INTEGER:
        return pv.integer_value
    if t == ParameterType.PARAMETER_DOUBLE:
        return pv.double_value
    if t == ParameterType.PARAMETER_STRING:
        return pv.string_value
    if t == ParameterType.PARAMETER_BYTE_ARRAY:
        return [b[0] if isinstance(b, bytes) else int(b) for b in pv.byte_array_value]
    if t == ParameterType.PARAMETER_BOOL_ARRAY:
        return [bool(v) for v in pv.bool_array_value]
    if t == ParameterType.PARAMETER_INTEGER_ARRAY:
        return [int(v) for v in pv.integer_array_value]
    if t == ParameterType.PARAMETER_DOUBLE_ARRAY:
        return [float(v) for v in pv.double_array_value]
    if t == ParameterType.PARAMETER_STRING_ARRAY:
        return list(pv.string_array_value)
    return None


def coerce_to_type(pv: ParameterValue, declared: int, text: str) -> ParameterValue:
    """Adapt a parsed value to a parameter's declared type where that is unambiguous.

    integer -> double, integer array -> double array, and any scalar -> string (using the
    text as typed). Anything else is returned unchanged, for the node to accept or reject.
    """
    if declared == pv.type:
        return pv
    if declared == ParameterType.PARAMETER_DOUBLE and pv.type == ParameterType.PARAMETER_INTEGER:
        return python_to_parameter_value(float(pv.integer_value))
    if (
        declared == ParameterType.PARAMETER_DOUBLE_ARRAY
        and pv.type == ParameterType.PARAMETER_INTEGER_ARRAY
    ):
        return python_to_parameter_value([float(v) for v in pv.integer_array_value])
    if declared == ParameterType.PARAMETER_STRING and pv.type in (
        ParameterType.PARAMETER_BOOL,
        ParameterType.PARAMETER_INTEGER,
        ParameterType.PARAMETER_DOUBLE,
    ):
        return python_to_parameter_value(text)
    return pv


def format_get(pv: ParameterValue) -> str:
    """``ros2 param get`` style: ``String value is: hello``, ``Double value is: 20.0``."""
    label = _GET_LABELS.get(pv.type)
    if label is None:
        return "Parameter not set."
    return f"{label} {parameter_value_to_python(pv)}"


def parameters_to_dump(node_name: str, params: Mapping[str, Any]) -> dict:
    """``{node: {"ros__parameters": {...}}}`` with dotted names nested (``a.b`` -> a: b:)."""
    tree: dict = {}
    for name in sorted(params):
        parts = name.split(".")
        level = tree
        for part in parts[:-1]:
            child = level.setdefault(part, {})
            if not isinstance(child, dict):  # both 'a' and 'a.b' exist: keep the flat name
                level = None
                break
            level = child
        if level is None:
            tree[name] = params[name]
        else:
            level[parts[-1]] = params[name]
    return {node_name: {"ros__parameters": tree}}


def dump_yaml(node_name: str, params: Mapping[str, Any]) -> str:
    """The parameter file text (block YAML) for ``--ros-args --params-file``."""
    return yaml.safe_dump(
        parameters_to_dump(node_name, params), default_flow_style=False, sort_keys=True
    )


def format_description(name: str, d: ParameterDescriptor) -> str:
    """``ros2 param describe`` style text of one descriptor."""
    lines = [f"Parameter name: {name}", f"  Type: {TYPE_NAMES.get(d.type, 'unknown')}"]
    if d.description:
        lines.append(f"  Description: {d.description}")
    constraints = []
    if d.read_only:
        constraints.append("    Read only: true")
    if d.dynamic_typing:
        constraints.append("    Dynamic typing: true")
    for r in list(d.floating_point_range) + list(d.integer_range):
        constraints.append(f"    Min value: {r.from_value}")
        constraints.append(f"    Max value: {r.to_value}")
        if r.step:
            constraints.append(f"    Step: {r.step}")
    if d.additional_constraints:
        constraints.append(f"    {d.additional_constraints}")
    if constraints:
        lines += ["  Constraints:"] + constraints
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# ROS shell: the parameter services of one node
# --------------------------------------------------------------------------------------------


class ParameterClient:
    """Calls the standard parameter services of the node ``target`` (``/ns/name``)."""

    def __init__(self, node: Any, executor: Any, target: str, timeout: float) -> None:
        self.node = node
        self.executor = executor
        self.target = target
        self.timeout = timeout
        self._clients: dict[str, Any] = {}

    def _visible_nodes(self) -> list[str]:
        return sorted(set(other_nodes(self.node)))

    def _client(self, srv_type: Any, suffix: str) -> Any:
        service = f"{self.target}/{suffix}"
        if service in self._clients:
            return self._clients[service]
        client = self.node.create_client(srv_type, service)
        deadline = time.monotonic() + self.timeout
        while not client.service_is_ready() and time.monotonic() < deadline:
            time.sleep(0.05)  # discovery of a new process takes 0.1 s, sometimes 2-3 s
        if not client.service_is_ready():
            nodes = [n for n in self._visible_nodes() if not is_hidden_name(n)]
            if self.target not in nodes:
                raise CliError(
                    f"node '{self.target}' not found{domain_note()}; nodes: "
                    f"{', '.join(nodes) or '(none)'}"
                )
            raise CliError(
                f"node '{self.target}' offers no '{service}' service within {self.timeout:g} s "
                "(was it started with parameter services?)"
            )
        self._clients[service] = client
        return client

    def call(self, srv_type: Any, suffix: str, request: Any) -> Any:
        """Call ``/<target>/<suffix>``; resend once if the first request got no answer."""
        client = self._client(srv_type, suffix)
        deadline = time.monotonic() + self.timeout
        for attempt in range(2):
            future = client.call_async(request)
            wait = max(0.1, deadline - time.monotonic()) if attempt else self.timeout / 2
            self.executor.spin_until_future_complete(future, timeout_sec=wait)
            if future.done():
                result = future.result()
                if result is None:
                    raise CliError(f"'{client.srv_name}' failed: {future.exception()}")
                return result
            client.remove_pending_request(future)
        raise CliError(f"no answer from '{client.srv_name}' within {self.timeout:g} s")

    def list_names(self) -> list[str]:
        response = self.call(ListParameters, "list_parameters", ListParameters.Request(depth=0))
        return sorted(response.result.names)

    def get(self, names: list[str]) -> list[ParameterValue]:
        response = self.call(GetParameters, "get_parameters", GetParameters.Request(names=names))
        return list(response.values)

    def describe(self, names: list[str]) -> list[ParameterDescriptor]:
        request = DescribeParameters.Request(names=names)
        return list(self.call(DescribeParameters, "describe_parameters", request).descriptors)

    def set(self, params: list[ParameterMsg]) -> list[Any]:
        request = SetParameters.Request(parameters=params)
        return list(self.call(SetParameters, "set_parameters", request).results)

    def require(self, name: str) -> None:
        """CliError listing the node's parameters if ``name`` is not one of them."""
        names = self.list_names()
        if name not in names:
            raise CliError(
                f"node '{self.target}' has no parameter '{name}'; parameters: "
                f"{', '.join(names) or '(none)'}"
            )


# --------------------------------------------------------------------------------------------
# Verbs
# --------------------------------------------------------------------------------------------


def _print(text: str) -> None:
    out(text + "\n")


def cmd_list(args: argparse.Namespace) -> int:
    """``param list``: parameter names of one node, or of every node."""
    with cli_node("param") as (node, executor):
        if args.node:
            targets = [resolve_node_name(args.node)]
        else:
            found = settle(lambda: other_nodes(node), ready=bool, max_time=3.0)
            targets = [n for n in found if not is_hidden_name(n)]
        for target in targets:
            client = ParameterClient(node, executor, target, args.timeout)
            try:
                names = client.list_names()
            except CliError:
                if args.node:
                    raise
                continue  # a node without parameter services
            if not args.node:
                _print(f"{target}:")
            types = {}
            if args.param_type and names:
                types = {n: d.type for n, d in zip(names, client.describe(names), strict=False)}
            for name in names:
                suffix = f" (type: {TYPE_NAMES.get(types[name], 'unknown')})" if types else ""
                _print(f"  {name}{suffix}")
    return 0


def cmd_get(args: argparse.Namespace) -> int:
    """``param get``: print one parameter like ``ros2 param get``."""
    with cli_node("param") as (node, executor):
        client = ParameterClient(node, executor, resolve_node_name(args.node), args.timeout)
        values = client.get([args.name])
        if not values or values[0].type == ParameterType.PARAMETER_NOT_SET:
            client.require(args.name)
            raise CliError(f"parameter '{args.name}' of '{client.target}' is not set")
    text = format_get(values[0])
    if args.hide_type:
        text = str(parameter_value_to_python(values[0]))
    _print(text)
    return 0


def cmd_set(args: argparse.Namespace) -> int:
    """``param set``: set NAME VALUE pairs; exit 1 if the node rejects any."""
    pairs = args.pairs
    if len(pairs) % 2:
        raise CliError(f"expected NAME VALUE pairs, got an odd number of words: {pairs}")
    with cli_node("param") as (node, executor):
        client = ParameterClient(node, executor, resolve_node_name(args.node), args.timeout)
        names = pairs[0::2]
        texts = pairs[1::2]
        values = [parse_parameter_value(t) for t in texts]
        descriptors = client.describe(names)
        if len(descriptors) == len(names):  # all declared: adapt to their static types
            values = [
                v if d.dynamic_typing else coerce_to_type(v, d.type, t)
                for v, d, t in zip(values, descriptors, texts, strict=True)
            ]
        params = [ParameterMsg(name=n, value=v) for n, v in zip(names, values, strict=True)]
        results = client.set(params)
        undeclared: list[str] = []
        declared: list[str] = []
        if len(descriptors) != len(names) and not all(r.successful for r in results):
            declared = client.list_names()
            undeclared = [n for n in names if n not in declared]
    failed = 0
    for name, result in zip(names, results, strict=False):
        prefix = f"{name}: " if len(names) > 1 else ""
        if result.successful:
            reason = f": {result.reason}" if result.reason else ""
            _print(f"{prefix}Set parameter successful{reason}")
        else:
            failed += 1
            reason = f": {result.reason}" if result.reason else ""
            if name in undeclared:
                reason += (
                    f" (node '{client.target}' has no parameter '{name}'; parameters: "
                    f"{', '.join(declared) or '(none)'})"
                )
            print(f"{prefix}Setting parameter failed{reason}", file=sys.stderr)
    if len(results) < len(names):
        raise CliError(f"'{client.target}' answered {len(results)} of {len(names)} parameters")
    return 1 if failed else 0


def cmd_describe(args: argparse.Namespace) -> int:
    """``param describe``: print parameter descriptors."""
    with cli_node("param") as (node, executor):
        client = ParameterClient(node, executor, resolve_node_name(args.node), args.timeout)
        descriptors = client.describe(args.names)
        if len(descriptors) != len(args.names):
            for name in args.names:
                client.require(name)
    _print(
        "\n".join(format_description(n, d) for n, d in zip(args.names, descriptors, strict=False))
    )
    return 0


def cmd_dump(args: argparse.Namespace) -> int:
    """``param dump``: print (or write) a ``--params-file`` YAML of every parameter."""
    with cli_node("param") as (node, executor):
        client = ParameterClient(node, executor, resolve_node_name(args.node), args.timeout)
        names = client.list_names()
        values = client.get(names) if names else []
    if len(values) != len(names):
        raise CliError(f"'{client.target}' returned {len(values)} values for {len(names)} names")
    params = {
        n: parameter_value_to_python(v)
        for n, v in zip(names, values, strict=True)
        if v.type != ParameterType.PARAMETER_NOT_SET
    }
    text = dump_yaml(client.target, params)
    if args.output:
        with open(args.output, "w", encoding="utf-8") as f:
            f.write(text)
        _print(f"wrote {args.output}")
    else:
        out(text)
    return 0


# --------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    """The ``visforce param`` argument parser."""
    parser, sub = verb_parser(PROG, "List, get, set, describe and dump node parameters.")

    def verb(name: str, help_text: str, func: Any, node_optional: bool = False) -> Any:
        p = add_verb(sub, name, func, help_text)
        if node_optional:
            p.add_argument("node", nargs="?", help="node name, e.g. /talker (default: all)")
        else:
            p.add_argument("node", help="node name, e.g. /talker or /ns/node")
        p.add_argument(
            "--timeout",
            type=positive_timeout,
            default=DEFAULT_TIMEOUT_S,
            help=f"longest wait for the node's services [s] (default {DEFAULT_TIMEOUT_S:g})",
        )
        return p

    p = verb("list", "list the parameters of a node (or of every node)", cmd_list, True)
    p.add_argument("-t", "--param-type", action="store_true", help="also print the types")
    p = verb("get", "print one parameter", cmd_get)
    p.add_argument("name")
    p.add_argument("--hide-type", action="store_true", help="print only the value")
    p = verb("set", "set parameters: NAME VALUE [NAME VALUE ...] (VALUE is YAML)", cmd_set)
    p.add_argument("pairs", nargs="+", metavar="NAME VALUE")
    p = verb("describe", "print the descriptors of parameters", cmd_describe)
    p.add_argument("names", nargs="+", metavar="NAME")
    p = verb("dump", "print a --params-file YAML of every parameter", cmd_dump)
    p.add_argument("-o", "--output", help="write the YAML to this file instead of stdout")
    return parser


def main(argv: list[str]) -> int:
    """Entry point of ``visforce param``."""
    return run_verb(PROG, build_parser(), argv, ERRORS)
