"""Packages and executables through ``ament_index_python``, found as ``ros2 run`` finds them.

The package index and share directories are ``ament_index_python``'s (it reads
``AMENT_PREFIX_PATH``). What it lacks is the executable lookup of ``ros2 run`` and ``ros2 pkg
executables``: the executable files under ``<prefix>/lib/<package>/``, matched by file name.
Both failures are :class:`LookupError` and their messages list what does exist. This module
never imports rclpy.
"""

from __future__ import annotations

import os

from ament_index_python.packages import (
    PackageNotFoundError,
    get_package_prefix,
    get_package_share_directory,
    get_packages_with_prefixes,
)

__all__ = [
    "ExecutableNotFoundError",
    "PackageNotFoundError",
    "find_executable",
    "list_executables",
    "package_prefix",
    "package_share",
]


class ExecutableNotFoundError(LookupError):
    """The package exists but has no executable of that name (or has several)."""

    def __init__(self, package: str, executable: str, available: list[str], why: str = "") -> None:
        self.package, self.executable, self.available = package, executable, available
        listing = ", ".join(available) if available else "(none)"
        reason = why or f"no executable '{executable}' in package '{package}'"
        super().__init__(f"{reason}; executables of '{package}': {listing}")


def _not_found(package: str) -> PackageNotFoundError:
    known = sorted(get_packages_with_prefixes())
    listing = ", ".join(known) if known else "(none: is AMENT_PREFIX_PATH set?)"
    return PackageNotFoundError(f"package '{package}' not found; available packages: {listing}")


def package_prefix(package: str) -> str:
    """The install prefix of ``package``; :class:`PackageNotFoundError` lists the known ones."""
    try:
        return get_package_prefix(package)
    except (PackageNotFoundError, ValueError, OSError, LookupError):
        raise _not_found(package) from None


def package_share(package: str) -> str:
    """``<prefix>/share/<package>``; :class:`PackageNotFoundError` lists the known ones."""
    try:
        return get_package_share_directory(package, print_warning=False)
    except (PackageNotFoundError, ValueError, OSError, LookupError):
        raise _not_found(package) from None


def _executable_paths(package: str) -> list[str]:
    lib_dir = os.path.join(package_prefix(package), "lib", package)
    paths: list[str] = []
    for dirpath, dirnames, filenames in os.walk(lib_dir):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
        for f in sorted(filenames):
            p = os.path.join(dirpath, f)
            if os.path.isfile(p) and os.access(p, os.X_OK):
                paths.append(p)
    return paths


def list_executables(package: str) -> list[str]:
    """Names of the package's executables (what ``ros2 pkg executables PKG`` prints)."""
    return sorted({os.path.basename(p) for p in _executable_paths(package)})


def find_executable(package: str, executable: str) -> str:
    """Absolute path of ``executable`` of ``package``, matched by file name like ``ros2 run``.

    Raises :class:`PackageNotFoundError` or :class:`ExecutableNotFoundError` (also when two
    files of that name exist in sub-directories, as ``ros2 run`` refuses to guess).
    """
    paths = _executable_paths(package)
    matches = [p for p in paths if os.path.basename(p) == executable]
    names = sorted({os.path.basename(p) for p in paths})
    if not matches:
        raise ExecutableNotFoundError(package, executable, names)
    if len(matches) > 1:
        why = f"several executables named '{executable}': {', '.join(matches)}"
        raise ExecutableNotFoundError(package, executable, names, why=why)
    return matches[0]
