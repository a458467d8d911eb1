"""The ament resource index, read exactly as ``ros2 run`` and ``ros2 pkg`` read it.

A package ``PKG`` is installed under a prefix of ``AMENT_PREFIX_PATH`` when the marker file
``<prefix>/share/ament_index/resource_index/packages/PKG`` exists; the first prefix in the
path wins. Its executables are the executable files under ``<prefix>/lib/PKG/`` and its share
directory is ``<prefix>/share/PKG``. This module never imports rclpy.
"""

from __future__ import annotations

import os
from collections.abc import Mapping

_MARKERS = os.path.join("share", "ament_index", "resource_index", "packages")


class AmentError(LookupError):
    """A package or an executable could not be found; the message says what exists."""


class PackageNotFoundError(AmentError):
    """No prefix of AMENT_PREFIX_PATH holds the package."""

    def __init__(self, package: str, available: list[str]) -> None:
        self.package = package
        self.available = available
        listing = ", ".join(available) if available else "(none: is AMENT_PREFIX_PATH set?)"
        super().__init__(f"package '{package}' not found; available packages: {listing}")


class ExecutableNotFoundError(AmentError):
    """The package exists but has no executable of that name (or has several)."""

    def __init__(self, package: str, executable: str, available: list[str], why: str = "") -> None:
        self.package = package
        self.executable = executable
        self.available = available
        listing = ", ".join(available) if available else "(none)"
        reason = why or f"no executable '{executable}' in package '{package}'"
        super().__init__(f"{reason}; executables of '{package}': {listing}")


def prefixes(env: Mapping[str, str] | None = None) -> list[str]:
    """The install prefixes of ``AMENT_PREFIX_PATH`` in search order (empty entries dropped)."""
    env = os.environ if env is None else env
    return [p for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]


def list_packages(env: Mapping[str, str] | None = None) -> dict[str, str]:
    """Every package of the ament index, mapped to the prefix it is found in (first wins)."""
    found: dict[str, str] = {}
    for prefix in prefixes(env):
        marker_dir = os.path.join(prefix, _MARKERS)
        try:
            names = os.listdir(marker_dir)
        except OSError:
            continue
        for name in names:
            if not name.startswith(".") and os.path.isfile(os.path.join(marker_dir, name)):
                found.setdefault(name, prefix)
    return dict(sorted(found.items()))


def get_package_prefix(package: str, env: Mapping[str, str] | None = None) -> str:
    """The prefix the package is installed in; raises :class:`PackageNotFoundError`."""
    for prefix in prefixes(env):
        if os.path.isfile(os.path.join(prefix, _MARKERS, package)):
            return prefix
    raise PackageNotFoundError(package, sorted(list_packages(env)))


def get_package_share_directory(package: str, env: Mapping[str, str] | None = None) -> str:
    """``<prefix>/share/<package>``, like ament_index_python's function of the same name."""
    return os.path.join(get_package_prefix(package, env), "share", package)


def _is_executable(path: str) -> bool:
    return os.path.isfile(path) and os.access(path, os.X_OK)


def executable_paths(package: str, env: Mapping[str, str] | None = None) -> list[str]:
    """Absolute paths of every executable file under ``<prefix>/lib/<package>/`` (recursive)."""
    lib_dir = os.path.join(get_package_prefix(package, env), "lib", package)
    paths: list[str] = []
    for dirpath, dirnames, filenames in os.walk(lib_dir):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
        paths.extend(
            os.path.join(dirpath, f)
            for f in sorted(filenames)
            if _is_executable(os.path.join(dirpath, f))
        )
    return paths


def list_executables(package: str, env: Mapping[str, str] | None = None) -> list[str]:
    """Names of the package's executables (what ``ros2 pkg executables PKG`` prints)."""
    return sorted({os.path.basename(p) for p in executable_paths(package, env)})


def find_executable(package: str, executable: str, env: Mapping[str, str] | None = None) -> str:
    """Absolute path of ``executable`` of ``package``, matched by file name like ``ros2 run``.

    Raises :class:`PackageNotFoundError` or :class:`ExecutableNotFoundError` (also when two
    files of that name exist in sub-directories, as ``ros2 run`` refuses to guess).
    """
    paths = executable_paths(package, env)
    matches = [p for p in paths if os.path.basename(p) == executable]
    names = sorted({os.path.basename(p) for p in paths})
    if not matches:
        raise ExecutableNotFoundError(package, executable, names)
    if len(matches) > 1:
        raise ExecutableNotFoundError(
            package,
            executable,
            names,
            why=f"several executables named '{executable}': {', '.join(matches)}",
        )
    return matches[0]
