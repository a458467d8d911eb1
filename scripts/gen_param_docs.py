#!/usr/bin/env python3
"""Write ``docs/PARAMETERS.md``: every declared parameter of every visforce node.

One section per node module, i.e. per module under ``src/`` with a module-level ``PARAMS``
list (the list the node hands to ``visforce_runtime.params.declare``): its node name, how it
is started (executable, component), the parameter file that configures it, and the table of
its parameters (name, default, range, unit, description) from
:func:`visforce_runtime.spec.markdown_table`. Nothing is written by hand: a parameter added,
renamed or re-described in a node's ``PARAMS`` (or in the core config table it is built from)
changes the file the next time this runs.

    python scripts/gen_param_docs.py [--check] [--output docs/PARAMETERS.md]

``--check``: write nothing; exit 1 (naming the file) when it differs from what would be
written, else 0. Needs the workspace's environment (the node modules import rclpy):
``source scripts/env.sh`` and the src packages on PYTHONPATH.

The parameter file of a node comes from ``config/launch/*.launch.yaml``: a node entry that
loads ``{from: .../<file>.yaml}`` configures its executable's node module (``console_scripts``
of the package's setup.py), or, for ``visforce_runtime``'s container, the component whose
node name is the file's top-level key (``sim``, ``/eih/sim``; ``/**`` matches all). A file no
launch file loads is matched by its top-level key to the one node of that name, if unique.
"""

from __future__ import annotations

import argparse
import importlib
import re
import sys
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

ROOT = Path(__file__).resolve().parents[1]
OUTPUT = ROOT / "docs" / "PARAMETERS.md"
_PARAMS_RE = re.compile(r"^PARAMS\s*[:=]", re.MULTILINE)
_NODE_NAME_RE = re.compile(r"super\(\)\.__init__\(\s*[\"']([A-Za-z_]\w*)[\"']")
_SCRIPT_RE = re.compile(r"[\"']\s*([\w-]+)\s*=\s*([\w.]+):(\w+)\s*[\"']")
_COMPONENT_RE = re.compile(r"^(?:(?P<name>[A-Za-z_]\w*)=)?(?P<pkg>[A-Za-z_]\w*)::(?P<cls>\w+)$")


@dataclass(frozen=True)
class NodeModule:
    """A module with a module-level ``PARAMS`` list."""

    package: str
    module: str  # dotted
    path: Path

    def params(self) -> list[Any]:
        return list(importlib.import_module(self.module).PARAMS)


def node_modules(root: Path = ROOT) -> list[NodeModule]:
    """Every module under ``src/<pkg>/<pkg>/`` that defines a module-level ``PARAMS``."""
    out = []
    for pkg_dir in sorted(p for p in (root / "src").iterdir() if (p / p.name).is_dir()):
        base = pkg_dir / pkg_dir.name
        for path in sorted(base.rglob("*.py")):
            if _PARAMS_RE.search(path.read_text(encoding="utf-8")):
                rel = path.relative_to(pkg_dir).with_suffix("")
                out.append(NodeModule(pkg_dir.name, ".".join(rel.parts), path))
    return out


def console_scripts(package: str, root: Path = ROOT) -> dict[str, str]:
    """{executable: module} of a package's setup.py ``console_scripts``."""
    setup = root / "src" / package / "setup.py"
    if not setup.is_file():
        return {}
    return {exe: mod for exe, mod, _ in _SCRIPT_RE.findall(setup.read_text(encoding="utf-8"))}


def components(package: str) -> dict[str, tuple[str, str]]:
    """{class name: (module, default node name)} of a package's ``COMPONENTS`` table."""
    try:
        table = getattr(importlib.import_module(package), "COMPONENTS", None)
    except ImportError:
        return {}
    return dict(table) if isinstance(table, Mapping) else {}


def node_name(nm: NodeModule) -> str:
    """The node's default name: its package's COMPONENTS entry, else the name its class gives
    rclpy's Node, else the module's name."""
    for module, name in components(nm.package).values():
        if module == nm.module:
            return name
    m = _NODE_NAME_RE.search(nm.path.read_text(encoding="utf-8"))
    return m.group(1) if m else nm.module.rsplit(".", 1)[-1]


def _launch_nodes(doc: Any) -> Iterable[Mapping[str, Any]]:
    """Every ``node:`` entry of a launch YAML document (groups included)."""
    if isinstance(doc, Mapping):
        if isinstance(doc.get("node"), Mapping):
            yield doc["node"]
        for value in doc.values():
            yield from _launch_nodes(value)
    elif isinstance(doc, list):
        for item in doc:
            yield from _launch_nodes(item)


def _candidates(entry: Mapping[str, Any], root: Path) -> list[tuple[str, str]]:
    """(module, node name) of the nodes a launch ``node:`` entry starts."""
    pkg, exe = str(entry.get("pkg", "")), str(entry.get("exec", ""))
    if pkg == "visforce_runtime" and exe == "container":
        out = []
        for item in entry.get("param") or []:
            if isinstance(item, Mapping) and item.get("name") == "components":
                for spec in item.get("value") or []:
                    m = _COMPONENT_RE.match(str(spec).strip())
                    if m and m["cls"] in components(m["pkg"]):
                        module, default = components(m["pkg"])[m["cls"]]
                        out.append((module, m["name"] or default))
        return out
    module = console_scripts(pkg, root).get(exe)
    if module is None:
        return []
    known = {nm.module: nm for nm in node_modules(root)}
    name = entry.get("name") or (node_name(known[module]) if module in known else exe)
    return [(module, str(name))]


def _sections(path: Path) -> list[str]:
    doc = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    return [str(k) for k in doc] if isinstance(doc, Mapping) else []


def _matches(key: str, name: str) -> bool:
    return key == "/**" or key.rsplit("/", 1)[-1] == name


def parameter_files(root: Path = ROOT) -> dict[str, list[tuple[Path, str]]]:
    """{node module: [(parameter file, node name to read it as)]}: see the module docstring."""
    out: dict[str, list[tuple[Path, str]]] = {}
    used: set[Path] = set()

    def add(module: str, path: Path, name: str) -> None:
        if (path, name) not in out.setdefault(module, []):
            out[module].append((path, name))

    for launch in sorted((root / "config" / "launch").glob("*.launch.yaml")):
        doc = yaml.safe_load(launch.read_text(encoding="utf-8"))
        for entry in _launch_nodes(doc):
            cands = _candidates(entry, root)
            for item in entry.get("param") or []:
                if not (isinstance(item, Mapping) and "from" in item):
                    continue
                path = root / "config" / Path(str(item["from"])).name
                if not path.is_file():
                    continue
                used.add(path)
                for key in _sections(path):
                    for module, name in cands:
                        if _matches(key, name):
                            add(module, path, name)
    names = {nm.module: node_name(nm) for nm in node_modules(root)}
    for path in sorted((root / "config").glob("*.yaml")):
        if path in used:
            continue
        for key in _sections(path):
            hits = [m for m, name in names.items() if key != "/**" and _matches(key, name)]
            if len(hits) == 1:
                add(hits[0], path, names[hits[0]])
    return out


def render(root: Path = ROOT) -> str:
    """The text of docs/PARAMETERS.md."""
    from visforce_runtime.spec import markdown_table

    files = parameter_files(root)
    mods = node_modules(root)
    lines = [
        "# Node parameters",
        "",
        "<!-- Generated by scripts/gen_param_docs.py from each node module's PARAMS: edit the",
        "     tables there (or the core config table a node declares), then run it again. -->",
        "",
        "Every parameter each visforce node declares, generated from the node module's `PARAMS`",
        "list (`python scripts/gen_param_docs.py`; `--check` tells whether this file is stale).",
        "A range bounds a number or every element of an array; `visforce param describe` shows",
        "the same description, with the unit, on a running node.",
        "",
    ]
    heads = []
    for nm in mods:
        heads.append((nm, f"`{node_name(nm)}` ({nm.module})"))
    lines += [f"- [{h}](#{_anchor(h)})" for _, h in heads]
    for nm, head in heads:
        lines += ["", f"## {head}", ""]
        how = []
        exes = [e for e, m in console_scripts(nm.package, root).items() if m == nm.module]
        how += [f"executable `visforce run {nm.package} {e}`" for e in exes]
        comps = [c for c, (m, _) in components(nm.package).items() if m == nm.module]
        how += [f"component `{nm.package}::{c}`" for c in comps]
        for path, name in files.get(nm.module, []):
            how.append(f"parameters from `{path.relative_to(root)}` (as `{name}`)")
        if how:
            text = "; ".join(how)
            lines += [text[0].upper() + text[1:] + ".", ""]
        lines.append(markdown_table(nm.params()).rstrip("\n"))
    return "\n".join(lines) + "\n"


def _anchor(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    text = heading.strip().lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if the file is stale")
    ap.add_argument("--output", type=Path, default=OUTPUT, help="default: docs/PARAMETERS.md")
    args = ap.parse_args(argv)
    text = render()
    if args.check:
        current = args.output.read_text(encoding="utf-8") if args.output.is_file() else None
        if current != text:
            print(f"{args.output}: stale (run python scripts/gen_param_docs.py)", file=sys.stderr)
            return 1
        return 0
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(text, encoding="utf-8")
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
