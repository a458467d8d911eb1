"""A parameter overlay over a config directory: one draw of a sweep, run through the graph.

    overlay_config(share / "config", Path("draw.yaml"), run / "config")

``draw.yaml`` is a ROS 2 parameter file whose top-level keys are node names, as in config/::

    sim:
      ros__parameters:
        payload_kg: 0.3
        jr3.noise_enabled: false      # dotted, or nested: jr3: {noise_enabled: false}
    /eih/servo:
      ros__parameters: {method: pbvs}

:func:`overlay_config` copies the config directory (launch/ and tasks/ included) to a new
directory and merges each section of the overlay over the one config file (``*.yaml`` at the
top level of the directory) that has a section of that node name; a launch file given
``config:=<dest>`` then starts every node with the merged values. Files no section names are
byte-identical copies; the merged ones are rewritten (``yaml.safe_dump``; their comments are
lost, one header line says what was merged).

Rules:

* a section matches a config section of the same name, a leading ``/`` aside (``sim`` is
  ``/sim``, ``eih/sim`` is ``/eih/sim``); wildcards (``/**``) are names like any other;
* the merge is nested: ``jr3.noise_enabled`` (or ``jr3: {noise_enabled: ...}``) replaces that
  one value of the file's ``jr3`` group and keeps the rest; a value (a list too) replaces the
  file's value as a whole;
* a key need not be in the file already: a file lists only some of a node's parameters, the
  others take the node's defaults (``payload_kg`` is in no file), so any key is accepted and
  written. Parameter names and values are not checked here: a node refuses a value of the
  wrong type or out of range at start, but rclpy ignores a name the node does not declare, so
  a misspelt key is not an error anywhere: check names against docs/PARAMETERS.md;
* numbers such as ``1e-3`` are read as numbers, as rcl reads them (PyYAML alone reads a
  string).

Malformed input raises :class:`ValueError` naming the file (and section or key): unreadable
YAML, a top level that is not a mapping of node names, a section without ``ros__parameters``
or with other keys, a key given both dotted and nested (``jr3.noise_enabled`` and
``jr3: {noise_enabled: ...}``), a value given where the file has a group or the reverse, and a
section no config file (or more than one) has. Nothing is written then.
"""

from __future__ import annotations

import re
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

__all__ = ["overlay_config", "read_overlay"]

_ROS_PARAMS = "ros__parameters"


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader, with exponent-only floats (``1e-3``, ``2E6``) read as numbers."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def _load(path: Path) -> Any:
    try:
        return yaml.load(path.read_text(encoding="utf-8"), Loader=_Loader)  # noqa: S506
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ValueError(f"{path}: not a readable YAML file: {exc}") from None


def _flat(d: Mapping[Any, Any], where: str, prefix: str = "") -> dict[str, Any]:
    """``d`` as {dotted name: value}; a name given twice (dotted and nested), or both as a
    value and as a group, raises ValueError naming it."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        if not isinstance(k, str) or not k:
            raise ValueError(f"{where}: key {k!r} under {prefix or _ROS_PARAMS!r} is not a name")
        name = prefix + k
        items = _flat(v, where, name + ".") if isinstance(v, Mapping) else {name: v}
        for key, value in items.items():
            if key in out:
                raise ValueError(f"{where}: {key} is given twice (dotted and nested)")
            out[key] = value
    names = set(out)
    for key in out:
        parts = key.split(".")
        for i in range(1, len(parts)):
            group = ".".join(parts[:i])
            if group in names:
                raise ValueError(f"{where}: {group} is given both as a value and as a group")
    return out


def read_overlay(params_file: str | Path) -> dict[str, dict[str, Any]]:
    """The sections of an overlay file: {node name: {dotted parameter name: value}}, in file
    order. Raises ValueError naming the file (and the section) if it is malformed."""
    path = Path(params_file)
    doc = _load(path)
    if not isinstance(doc, Mapping) or not doc:
        raise ValueError(f"{path}: the top level must be a mapping of node names")
    out: dict[str, dict[str, Any]] = {}
    for node, section in doc.items():
        if not isinstance(node, str) or not node.strip("/"):
            raise ValueError(f"{path}: {node!r} is not a node name")
        where = f"{path}: section {node!r}"
        if not isinstance(section, Mapping) or _ROS_PARAMS not in section:
            raise ValueError(f"{where} has no {_ROS_PARAMS}")
        other = [str(k) for k in section if k != _ROS_PARAMS]
        if other:
            raise ValueError(f"{where}: {', '.join(other)}: only {_ROS_PARAMS} is allowed")
        params = section[_ROS_PARAMS] if section[_ROS_PARAMS] is not None else {}
        if not isinstance(params, Mapping):
            raise ValueError(f"{where}: {_ROS_PARAMS} is not a mapping of parameters")
        out[node] = _flat(params, where)
    for n in out:
        same = [m for m in out if m.lstrip("/") == n.lstrip("/")]
        if len(same) > 1:
            raise ValueError(
                f"{path}: sections {' and '.join(map(repr, same))} name one node twice"
            )
    return out


def _set(tree: dict[str, Any], parts: list[str], value: Any, where: str) -> None:
    """Set the dotted name ``parts`` in ``tree``: into the existing groups as deep as they go
    (a literal dotted key of the file counts, ``limits.l1``), the rest as one dotted key."""
    for i in range(len(parts), 0, -1):
        key = ".".join(parts[:i])
        if key not in tree:
            continue
        if i == len(parts):
            if isinstance(tree[key], Mapping):
                raise ValueError(f"{where}: {key} is a group of parameters, not a value")
            tree[key] = value
            return
        if not isinstance(tree[key], dict):
            raise ValueError(f"{where}: {key} is a value, not a group ({'.'.join(parts)})")
        _set(tree[key], parts[i:], value, where)
        return
    tree[".".join(parts)] = value


def _sections(config_dir: Path) -> dict[Path, dict[str, Any]]:
    """Every parameter file at the top level of ``config_dir``: {path: its document}."""
    out = {}
    for f in sorted(config_dir.glob("*.yaml")):
        doc = _load(f)
        if isinstance(doc, dict):
            out[f] = doc
    return out


def overlay_config(config_dir: Path, params_file: Path, dest: Path) -> Path:
    """Copy ``config_dir`` (recursively) to ``dest`` and merge the sections of the ROS 2
    parameter file ``params_file`` over the config files holding those nodes (module
    docstring: the rules). ``dest`` must not exist or be empty. Returns ``dest``.

    Raises ValueError naming the file, section or key for a malformed overlay or a section
    no config file has, FileExistsError for a non-empty ``dest``; then nothing is written."""
    config_dir, params_file, dest = Path(config_dir), Path(params_file), Path(dest)
    if not config_dir.is_dir():
        raise ValueError(f"{config_dir}: not a config directory")
    if dest.exists() and (not dest.is_dir() or any(dest.iterdir())):
        raise FileExistsError(f"{dest}: exists and is not an empty directory")
    overlay = read_overlay(params_file)
    docs = _sections(config_dir)
    changed: dict[Path, list[str]] = {}
    for node, params in overlay.items():
        hits = [
            (f, key)
            for f, doc in docs.items()
            for key in doc
            if isinstance(key, str) and key.lstrip("/") == node.lstrip("/")
        ]
        if not hits:
            raise ValueError(
                f"{params_file}: section {node!r}: no config file in {config_dir} has that node"
            )
        if len(hits) > 1:
            files = ", ".join(f"{f.name} ({k!r})" for f, k in hits)
            raise ValueError(
                f"{params_file}: section {node!r}: more than one file has it: {files}"
            )
        f, key = hits[0]
        where = f"{params_file}: section {node!r} over {f.name}"
        section = docs[f][key]
        if not isinstance(section, dict) or not isinstance(section.get(_ROS_PARAMS) or {}, dict):
            raise ValueError(f"{f}: section {key!r} has no {_ROS_PARAMS} mapping")
        tree = section.get(_ROS_PARAMS) or {}
        section[_ROS_PARAMS] = tree
        for name, value in params.items():
            _set(tree, name.split("."), value, where)
        changed.setdefault(f, []).append(str(key))
    shutil.copytree(config_dir, dest, dirs_exist_ok=True)
    for f, keys in changed.items():
        head = f"# {f.name} with {', '.join(keys)} of {params_file.name} merged over it\n"
        body = yaml.safe_dump(docs[f], sort_keys=False, width=4096)
        (dest / f.name).write_text(head + body, encoding="utf-8")
    return dest


def prepare_run_config(config_dir: Path, params_file: Path, run: Path, prog: str) -> list[str]:
    """A demo's ``--params FILE``: ``run/config`` = :func:`overlay_config` of ``config_dir``,
    FILE kept as ``run/params.yaml``, one line printed; returns the launch argument
    ``config:=run/config``. Raises ValueError (or OSError) before anything is written when
    FILE does not apply."""
    overlay_config(config_dir, params_file, run / "config")
    shutil.copyfile(params_file, run / "params.yaml")
    keys = "; ".join(f"{n}: {', '.join(p)}" for n, p in read_overlay(params_file).items())
    print(f"[{prog}] parameters of {params_file} ({keys}) over the config -> {run / 'config'}")
    return [f"config:={run / 'config'}"]
