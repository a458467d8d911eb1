"""One parameter spec per node: the parameter files, the node's declared parameters, the core
config tables and docs/PARAMETERS.md agree.

For every node module with a module-level ``PARAMS`` list (found by
``scripts/gen_param_docs.py``, which also finds each node's parameter file from
config/launch/*.launch.yaml or the file's top-level key):

(a) every key under ``ros__parameters`` of its config/<node>.yaml is a declared parameter and
    its value passes that parameter's check (type, range, choices, length);
(b) where the node declares a core config (a :func:`visforce_runtime.spec.specified` class the
    module names, under some prefix: ``ControllerConfig`` as is, ``Limits`` as ``limits.*``),
    the declared parameters are exactly the core's table (names, defaults, ranges, units,
    descriptions), and the parameter file's values build a valid core config (cross-field
    checks included) through ``from_params``, the conversion the node uses;
(c) docs/PARAMETERS.md is what the generator writes.

Importing a node module imports rclpy, but no node is created.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml

from visforce_runtime.spec import P, SpecError, read_params_file

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[2]


def _generator() -> Any:
    spec = importlib.util.spec_from_file_location(
        "gen_param_docs", ROOT / "scripts/gen_param_docs.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


GEN = _generator()
MODULES = [nm.module for nm in GEN.node_modules(ROOT)]
FILES = GEN.parameter_files(ROOT)
#: core configs that must be found (module: [(class, prefix)]); others are found by name
REQUIRED_CORES = {
    "visforce_control.controller_node": [
        ("visforce_control.constrained_control.ControllerConfig", "")
    ],
    "visforce_control.designer_node": [("visforce_control.trajectory.Limits", "limits.")],
}


def _declared(module: str) -> dict[str, P]:
    return {p.name: p for p in importlib.import_module(module).PARAMS}


def _cores(module: str) -> list[tuple[type, str]]:
    """(specified class, prefix) of every core config the module names whose whole table it
    declares under that prefix."""
    declared = _declared(module)
    out = []
    for obj in vars(importlib.import_module(module)).values():
        if not (isinstance(obj, type) and hasattr(obj, "SPEC") and hasattr(obj, "params")):
            continue
        names = [p.name for p in obj.params()]
        if not names:
            continue
        first = names[0]
        prefixes = {
            n[: len(n) - len(first)]
            for n in declared
            if n.endswith(first) and (n == first or n[-len(first) - 1] == ".")
        }
        out += [(obj, pre) for pre in sorted(prefixes) if all(pre + n in declared for n in names)]
    return out


CORES = [(m, cls, pre) for m in MODULES for cls, pre in _cores(m)]


def _qualname(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


def test_every_node_module_and_parameter_file_is_found() -> None:
    assert {"visforce_control.controller_node", "visforce_control.designer_node"} <= set(MODULES)
    mapped = {path.name for files in FILES.values() for path, _ in files}
    on_disk = {p.name for p in (ROOT / "config").glob("*.yaml")}
    assert on_disk == mapped, f"parameter files no node module is found for: {on_disk - mapped}"
    for module, cores in REQUIRED_CORES.items():
        found = {(_qualname(cls), pre) for m, cls, pre in CORES if m == module}
        assert set(cores) <= found, f"{module}: core configs {set(cores) - found} not declared"


@pytest.mark.parametrize("module", MODULES)
def test_defaults_pass_their_own_checks(module: str) -> None:
    for p in _declared(module).values():
        if type(p.default).__name__ != "Type":  # a bare rclpy Parameter.Type has no value
            assert p.check(p.coerce(p.default)) is None, f"{module}: {p.name} default"


@pytest.mark.parametrize("module", [m for m in MODULES if FILES.get(m)])
def test_parameter_file_keys_are_declared_and_valid(module: str) -> None:
    """(a)"""
    declared = _declared(module)
    for path, node in FILES[module]:
        values = read_params_file(path, node)
        assert values, f"{path.name}: no ros__parameters for node '{node}'"
        for key, value in values.items():
            where = f"{path.relative_to(ROOT)}: {key}"
            assert key in declared, f"{where} is not a parameter of {module}"
            p = declared[key]
            try:
                coerced = p.coerce(value)
            except SpecError as exc:
                pytest.fail(f"{where}: {exc}")
            assert p.check(coerced) is None, f"{where}: {p.check(coerced)}"


@pytest.mark.parametrize(
    ("module", "cls", "prefix"), CORES, ids=[f"{m}-{c.__name__}" for m, c, _ in CORES]
)
def test_declared_parameters_are_the_core_table(module: str, cls: type, prefix: str) -> None:
    """(b)"""
    declared = _declared(module)
    spec = cls.params(prefix)
    for s in spec:
        assert (
            declared[s.name] == s
        ), f"{module}: {s.name} is declared unlike {cls.__name__}'s table"
    if prefix:  # nothing else under the prefix
        extra = {n for n in declared if n.startswith(prefix)} - {s.name for s in spec}
        assert not extra, f"{module}: {sorted(extra)} under '{prefix}' are not in {cls.__name__}"
    for path, node in FILES.get(module, []):
        values = read_params_file(path, node)
        if prefix:
            mine = {k[len(prefix) :]: v for k, v in values.items() if k.startswith(prefix)}
            cfg = cls.from_params(mine, strict=True)
        else:
            cfg = cls.from_params(values, strict=False)
        cfg.validate()


def test_controller_yaml_is_read_by_compare_as_by_the_node() -> None:
    """``make compare`` builds the node's config: config/controller.yaml through
    ``ControllerConfig.from_params``, field by field what the former reader (all fields, lists
    as tuples, no conversion) built; Table I is the named preset."""
    from visforce_bringup.compare import config_from_yaml
    from visforce_control.constrained_control import PRESETS, ControllerConfig

    path = ROOT / "config" / "controller.yaml"
    cfg = config_from_yaml(path)
    assert cfg == ControllerConfig.from_params(read_params_file(path, "controller"), strict=False)
    doc = yaml.safe_load(path.read_text())["controller"]["ros__parameters"]
    names = {f.name for f in dataclasses.fields(ControllerConfig)}
    former = {k: tuple(v) if isinstance(v, list) else v for k, v in doc.items() if k in names}
    assert set(former) == names  # the file gives every field
    for name, value in former.items():
        got = getattr(cfg, name)
        assert got == value and type(got) is type(value), name
        if isinstance(value, tuple):
            assert [type(x) for x in got] == [type(x) for x in value], name
    table_i = dict(
        K_d=(20.0, 1.65), alpha=5.0, beta=0.1, eta=0.3, gamma_s1=0.1, gamma_s2=0.1,
        gamma_F1=0.01, gamma_F2=0.01, Gamma=0.01, kappa_s=20.0, kappa_F=20.0,
    )  # fmt: skip
    assert PRESETS["table_i"] == table_i
    assert ControllerConfig.preset("table_i", cfg) == dataclasses.replace(cfg, **table_i)
    assert ControllerConfig.preset("table_i") == ControllerConfig()  # the defaults are Table I
    with pytest.raises(SpecError, match="table_ii"):
        ControllerConfig.preset("table_ii")


def test_parameter_docs_are_generated(tmp_path: Path) -> None:
    """(c)"""
    doc = ROOT / "docs" / "PARAMETERS.md"
    assert doc.is_file() and doc.read_text() == GEN.render(
        ROOT
    ), "docs/PARAMETERS.md is stale: run python scripts/gen_param_docs.py"
    copy = tmp_path / "PARAMETERS.md"
    copy.write_text(doc.read_text())
    assert GEN.main(["--check", "--output", str(copy)]) == 0
    copy.write_text(doc.read_text().replace("| `beta` |", "| `betta` |"))
    assert GEN.main(["--check", "--output", str(copy)]) == 1
