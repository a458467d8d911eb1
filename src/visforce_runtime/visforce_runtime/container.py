"""Component container: several visforce nodes in one process, spun by one executor thread.

    visforce run visforce_runtime container --ros-args -r __node:=station \\
        -p components:="['visforce_cli::Recorder', 'visforce_sim::SimNode']" \\
        -p sim.max_duration_s:=12.5 -p recorder.all:=true --params-file config/sim.yaml

The ROS 2 answer to the cost of many processes is composition (``rclcpp_components``,
rosbag2's composable recorder); rclpy has no component container, so this is one. The
components are the very node classes that also run alone (``visforce run visforce_sim sim``):
they keep their names, parameters and topics, and still talk over topics; Fast DDS delivers
between nodes of one process without a transport. A lockstep message between two processes
costs a thread wake-up on each side; inside one process it costs several times less
(``visforce run visforce_runtime ipc_bench`` measures both; docs/PERFORMANCE.md has the
figures), which is what lets a lockstep graph of 1 kHz nodes run in real time
(docs/ARCHITECTURE.md, "Processes").

Parameters of the container node:
  components      string[]  (read only) the nodes to create, in order: ``pkg::Class`` or
                            ``name=pkg::Class``. ``pkg::Class`` is looked up in the package's
                            ``COMPONENTS`` table (its ``__init__.py``). Destroyed in reverse
                            order at exit, so a recorder listed first closes its bag last.
  use_intra_process_comms
                  bool      (read only, default false) messages between the components
                            skip DDS while no other process subscribes
                            (:mod:`visforce_runtime.intra`; rclcpp's option of that name)
  <name>.<param>  any       given to component ``<name>`` as an override of ``<param>``
                            (``sim.max_duration_s``, ``recorder.output``, ...), read when
                            the component is created; afterwards set the component's own
                            parameter (``visforce param set /sim ...``).
Parameter files given to the container (``--params-file``) reach every component, which
takes its own section (``sim:``, ``controller:``) as it would in a process of its own. Remaps
given to the container apply to every component, except ``__node``, which names the container;
its namespace (``-r __ns:=/eih``, a launch file's ``namespace:``) is every component's too, as a
composable node takes its container's namespace by default in ``launch_ros``. At most one
component may run its own loop (the sim); it drives the executor.
The process ends on SIGINT/SIGTERM, or when a component asks it to (a recorder's
``max_duration_s``), with the stop sequence of :func:`visforce_runtime.node_main.run_nodes`.
"""

from __future__ import annotations

import importlib
import re
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from rclpy.node import Node
from rclpy.parameter import Parameter

from visforce_runtime.intra import IntraProcess
from visforce_runtime.node_main import run_nodes

# the container's own parameters (rclpy declares the last two on every node)
_RESERVED = (
    "components",
    "use_intra_process_comms",
    "use_sim_time",
    "start_type_description_service",
)
_SPEC = re.compile(r"^(?:(?P<name>[A-Za-z_][A-Za-z0-9_]*)=)?(?P<pkg>[A-Za-z_]\w*)::(?P<cls>\w+)$")


@dataclass(frozen=True)
class Component:
    """One entry of ``components``: the class to create and the node name it gets."""

    spec: str
    package: str
    class_name: str
    module: str
    name: str  # node name (the override prefix)
    renamed: bool  # the spec gave a name other than the class's own


def parse_components(
    specs: Sequence[str], lookup: Callable[[str], Mapping[str, tuple[str, str]]] | None = None
) -> list[Component]:
    """Check ``components`` entries and resolve each through its package's ``COMPONENTS``.

    Raises ValueError naming the entry: bad syntax, unknown package or class, two components
    with one node name."""
    lookup = lookup or _package_components
    out: list[Component] = []
    for i, spec in enumerate(specs):
        where = f"components[{i}] '{spec}'"
        m = _SPEC.match(spec.strip())
        if not m:
            raise ValueError(f"{where}: expected 'pkg::Class' or 'name=pkg::Class'")
        pkg, cls = m["pkg"], m["cls"]
        try:
            table = lookup(pkg)
        except ImportError as exc:
            raise ValueError(f"{where}: package '{pkg}' cannot be imported ({exc})") from None
        if cls not in table:
            known = ", ".join(sorted(table)) or "none"
            raise ValueError(f"{where}: '{pkg}' has no component '{cls}' (it has: {known})")
        module, default_name = table[cls]
        name = m["name"] or default_name
        if any(c.name == name for c in out):
            raise ValueError(f"{where}: a second node named '{name}' (give it name=...)")
        out.append(Component(spec, pkg, cls, module, name, name != default_name))
    if not out:
        raise ValueError("components: empty (list the nodes to run, e.g. 'visforce_sim::SimNode')")
    return out


def _package_components(pkg: str) -> Mapping[str, tuple[str, str]]:
    table = getattr(importlib.import_module(pkg), "COMPONENTS", None)
    if not isinstance(table, Mapping):
        raise ImportError(f"'{pkg}' defines no COMPONENTS table")
    return table


def split_overrides(
    values: Mapping[str, Any], names: Sequence[str]
) -> tuple[dict[str, dict[str, Any]], list[str]]:
    """``{"sim.max_duration_s": 12.5, ...}`` -> per component ``{"max_duration_s": 12.5}``;
    also the keys that name no component (``components`` itself excluded)."""
    per: dict[str, dict[str, Any]] = {n: {} for n in names}
    unmatched = []
    for key, value in values.items():
        head, dot, rest = key.partition(".")
        if key in _RESERVED:
            continue
        if dot and rest and head in per:
            per[head][rest] = value
        else:
            unmatched.append(key)
    return per, unmatched


def shared_ros_args(argv: Sequence[str]) -> list[str]:
    """The container's ``--params-file`` and remap arguments that every component shares
    (``__node`` remaps, node-targeted remaps and ``-p`` values stay the container's own; a
    plain ``__ns:=`` is shared: the components live in the container's namespace)."""
    out: list[str] = []
    in_ros = False
    i = 0
    while i < len(argv):
        tok = argv[i]
        if tok == "--ros-args":
            in_ros = True
        elif tok == "--":
            in_ros = False
        elif in_ros and tok in ("--params-file", "-r", "--remap") and i + 1 < len(argv):
            value = argv[i + 1]
            target = value.split(":=", 1)[0].rsplit(":", 1)[-1]
            lhs = value.split(":=", 1)[0]
            if (
                tok == "--params-file"
                or lhs == "__ns"
                or target not in ("__node", "__ns", "__name")
            ):
                out += ["--params-file" if tok == "--params-file" else "-r", value]
            i += 1
        elif in_ros and tok in ("-p", "--param", "-e", "--enclave", "--log-level"):
            i += 1
        i += 1
    return out


class ContainerNode(Node):
    """The container node (default name ``container``); it holds the components' list and
    their overrides as parameters and creates them (:meth:`create_components`)."""

    def __init__(self, argv: Sequence[str] | None = None, **kwargs: Any) -> None:
        super().__init__(
            "container", automatically_declare_parameters_from_overrides=True, **kwargs
        )
        self._argv = list(sys.argv if argv is None else argv)
        if not self.has_parameter("components"):
            raise ValueError("parameter components: not given (e.g. ['visforce_sim::SimNode'])")
        value = self.get_parameter("components").value
        if isinstance(value, str):
            value = [value]
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
            raise ValueError(f"parameter components: expected a list of strings, got {value!r}")
        self.components = parse_components(list(value))
        intra = (
            self.get_parameter("use_intra_process_comms").value
            if self.has_parameter("use_intra_process_comms")
            else False
        )
        if not isinstance(intra, bool):
            raise ValueError(f"parameter use_intra_process_comms: expected a bool, got {intra!r}")
        self.intra: IntraProcess | None = IntraProcess() if intra else None

    def create_components(self) -> list[Node]:
        """Create every component in order. On a failure the ones created are destroyed and
        the error names the component."""
        per, unmatched = split_overrides(
            self.get_parameters_by_prefix(""), [c.name for c in self.components]
        )
        for key in unmatched:
            self.get_logger().warn(
                f"parameter '{key}' names no component ({', '.join(per)}); ignored"
            )
        shared = shared_ros_args(self._argv)
        nodes: list[Node] = []
        try:
            for comp in self.components:
                cls = getattr(importlib.import_module(comp.module), comp.class_name)
                args = ["--ros-args", *shared]
                if comp.renamed:
                    args += ["-r", f"__node:={comp.name}"]
                overrides = [Parameter(k, p.type_, p.value) for k, p in per[comp.name].items()]
                try:
                    nodes.append(
                        cls(
                            cli_args=args,
                            use_global_arguments=False,
                            parameter_overrides=overrides,
                        )
                    )
                except Exception as exc:
                    why = f"{type(exc).__name__}: {exc}"
                    raise RuntimeError(f"component '{comp.name}' ({comp.spec}): {why}") from exc
        except Exception:
            for node in reversed(nodes):
                node.destroy_node()
            raise
        if self.intra is not None:
            for node in (self, *nodes):
                self.intra.adopt(node)
        listed = ", ".join(f"{c.name} ({c.package}::{c.class_name})" for c in self.components)
        how = "; intra-process delivery on" if self.intra is not None else ""
        self.get_logger().info(f"running {len(nodes)} components in one process{how}: {listed}")
        return nodes

    def destroy_node(self) -> None:
        if self.intra is not None:
            print(
                f"[{self.get_name()}] intra-process: {self.intra.delivered} messages delivered "
                f"inside the process, {self.intra.via_dds} publishes through DDS, "
                f"{self.intra.dropped} dropped (queue full), {self.intra.stalls} waits for "
                "DDS copies timed out",
                flush=True,
            )
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Console script ``container`` (``visforce run visforce_runtime container --ros-args``)."""
    argv = sys.argv if args is None else args

    def factory() -> list[Node]:
        container = ContainerNode(argv)
        try:
            return [container, *container.create_components()]
        except Exception:
            container.destroy_node()
            raise

    return run_nodes(factory, argv, "container")


if __name__ == "__main__":
    sys.exit(main())
