"""The import contracts of pyproject.toml hold, and each one breaks when a forbidden import is
added: a copy of the sources with one import injected must fail ``lint-imports`` with that
contract named BROKEN, while the unchanged copy passes."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = sorted(p.name for p in (ROOT / "src").iterdir() if (p / p.name).is_dir())
LINT = shutil.which("lint-imports") or str(Path(sys.executable).with_name("lint-imports"))

# (contract id, module file to change, line to add): each a real way to break a layer
INJECTIONS = [
    ("layers", "visforce_control/trajectory.py", "import visforce_sim.station"),
    ("layers", "visforce_runtime/params.py", "import visforce_control.constrained_control"),
    ("layers", "visforce_models/camera.py", "from visforce_sim import camera as _c"),
    ("layers", "visforce_vision/point_tracker.py", "import visforce_control.servo"),
    ("cli-generic", "visforce_cli/topic.py", "import visforce_msgs.msg"),
    ("cli-generic", "visforce_cli/report.py", "import visforce_bringup.reports"),
    ("cores-without-ros", "visforce_control/constrained_control.py", "import rclpy"),
    # indirect: params imports rclpy, so a core that imports params imports rclpy
    ("cores-without-ros", "visforce_models/camera.py", "import visforce_runtime.params"),
    ("cores-without-ros", "visforce_control/servo/laws.py", "from rclpy.node import Node"),
]


def _workspace(tmp: Path) -> dict[str, str]:
    """A copy of the Python sources in tmp, importable in that order before anything else."""
    paths = []
    for pkg in PACKAGES:
        src = ROOT / "src" / pkg / pkg
        dst = tmp / pkg
        shutil.copytree(src, dst / pkg, ignore=shutil.ignore_patterns("__pycache__"))
        paths.append(str(dst))
    shutil.copy(ROOT / "pyproject.toml", tmp / "pyproject.toml")
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([*paths, env.get("PYTHONPATH", "")])
    return env


def _lint(
    tmp: Path, env: dict[str, str], contract: str | None = None
) -> subprocess.CompletedProcess:
    cmd = [LINT, "--no-cache"] + (["--contract", contract] if contract else [])
    return subprocess.run(cmd, cwd=tmp, env=env, capture_output=True, text=True, timeout=120)


def test_the_contracts_hold_on_the_sources(tmp_path: Path) -> None:
    env = _workspace(tmp_path)
    r = _lint(tmp_path, env)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "0 broken" in r.stdout


@pytest.mark.parametrize(("contract", "module", "line"), INJECTIONS)
def test_a_forbidden_import_breaks_its_contract(
    tmp_path: Path, contract: str, module: str, line: str
) -> None:
    env = _workspace(tmp_path)
    pkg = module.split("/")[0]
    path = tmp_path / pkg / module
    assert path.is_file(), path
    text = path.read_text()
    # after the module docstring and ``from __future__``: a plain top-level import
    marker = "from __future__ import annotations\n"
    assert marker in text, f"{module} has no 'from __future__ import annotations'"
    path.write_text(text.replace(marker, marker + line + "\n", 1))
    r = _lint(tmp_path, env, contract)
    assert r.returncode == 1, f"{contract} kept with '{line}' in {module}:\n{r.stdout}"
    assert "BROKEN" in r.stdout and "1 broken" in r.stdout, r.stdout


def _package_tree(tmp: Path) -> Path:
    for pkg in PACKAGES + ["visforce_msgs"]:
        src = ROOT / "src" / pkg
        shutil.copytree(src, tmp / "src" / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    return tmp


def _check_deps(root: Path) -> subprocess.CompletedProcess:
    script = ROOT / "scripts" / "check_package_deps.py"
    cmd = [sys.executable, str(script), "--root", str(root)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=60)


def test_every_package_xml_declares_the_ros_packages_its_code_imports(tmp_path: Path) -> None:
    r = _check_deps(ROOT)
    assert r.returncode == 0, r.stdout + r.stderr


@pytest.mark.parametrize(
    ("package", "dependency"),
    [
        ("visforce_control", "std_srvs"),
        ("visforce_sim", "visforce_models"),
        ("visforce_cli", "rclpy"),
    ],
)
def test_an_undeclared_import_is_named(tmp_path: Path, package: str, dependency: str) -> None:
    root = _package_tree(tmp_path)
    xml = root / "src" / package / "package.xml"
    tag = f"  <exec_depend>{dependency}</exec_depend>\n"
    assert tag in xml.read_text()
    xml.write_text(xml.read_text().replace(tag, ""))
    r = _check_deps(root)
    assert r.returncode == 1
    assert f"src/{package}/package.xml: imports {dependency} (" in r.stdout, r.stdout
