#!/usr/bin/env python3
"""Check that every package's ``package.xml`` declares the ROS packages its code imports.

For each package under ``src/`` with a ``package.xml``, every ``import X`` / ``from X import``
in its Python modules (lazy imports inside functions included) whose top-level name ``X`` is a
ROS package (in the ament index of this environment, or a package of this workspace) must
appear as ``<depend>``, ``<exec_depend>``, ``<build_depend>`` or ``<test_depend>`` of that
package (a package need not declare itself). Imports under ``if TYPE_CHECKING:`` count too: a
reader of the package.xml should see every package the code names.

    python scripts/check_package_deps.py [--root .]

Exit status 1 and one line per missing declaration (``src/pkg/package.xml: imports rclpy
(src/pkg/pkg/node.py:12) but does not declare it``), else 0.
"""

from __future__ import annotations

import argparse
import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

DEPEND_TAGS = ("depend", "exec_depend", "build_depend", "build_export_depend", "test_depend")


def ros_packages(workspace: list[str]) -> set[str]:
    """Names of every ROS package known here: the ament index and this workspace."""
    names = set(workspace)
    try:
        from ament_index_python.packages import get_packages_with_prefixes

        names |= set(get_packages_with_prefixes())
    except Exception as exc:  # no ament index: only the workspace's own packages are checked
        print(f"check_package_deps: ament index not readable ({exc})", file=sys.stderr)
    return names


def imports(path: Path) -> list[tuple[str, int]]:
    """(top-level module, line) of every absolute import in a Python file."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name.split(".")[0], node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.append((node.module.split(".")[0], node.lineno))
    return out


def declared(package_xml: Path) -> tuple[str, set[str]]:
    root = ET.parse(package_xml).getroot()
    name = (root.findtext("name") or "").strip()
    deps = {(e.text or "").strip() for tag in DEPEND_TAGS for e in root.iter(tag)}
    return name, deps


def check(root: Path) -> list[str]:
    xmls = sorted(root.glob("src/*/package.xml"))
    names = [declared(x)[0] for x in xmls]
    known = ros_packages(names)
    problems = []
    for xml in xmls:
        name, deps = declared(xml)
        first_seen: dict[str, str] = {}
        for py in sorted(xml.parent.rglob("*.py")):
            if any(part in ("build", "install", "__pycache__") for part in py.parts):
                continue
            for mod, line in imports(py):
                if mod in known and mod != name and mod not in deps:
                    first_seen.setdefault(mod, f"{py.relative_to(root)}:{line}")
        for mod, where in sorted(first_seen.items()):
            problems.append(
                f"{xml.relative_to(root)}: imports {mod} ({where}) but does not declare it"
            )
    return problems


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--root", default=str(Path(__file__).resolve().parents[1]))
    args = ap.parse_args(argv)
    problems = check(Path(args.root))
    for p in problems:
        print(p)
    if not problems:
        print("package.xml: every imported ROS package is declared")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
