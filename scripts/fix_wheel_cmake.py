"""Rewrite the build-machine include paths baked into the ROS wheels' exported CMake files.

The ROS 2 Jazzy wheels on PyPI were built under /opt/python/cp311-cp311; their exported
targets name that interpreter's include directory and numpy's, which do not exist here.
Configuring a package that uses them then fails with "Imported target ... includes
non-existent path". We point them at this venv's own Python include dir and numpy.
"""

from __future__ import annotations

import pathlib
import re
import sys
import sysconfig

import numpy


def main(venv: str) -> int:
    py_inc = sysconfig.get_paths()["include"]
    np_inc = numpy.get_include()
    pat_np = re.compile(
        r"/opt/python/cp3\d+-cp3\d+/lib/python3\.\d+/site-packages/numpy/_core/include"
    )
    pat_py = re.compile(r"/opt/python/cp3\d+-cp3\d+/include/python3\.\d+")
    fixed = 0
    for path in pathlib.Path(venv, "share").rglob("*.cmake"):
        text = path.read_text(errors="surrogateescape")
        if "/opt/python/" not in text:
            continue
        new = pat_py.sub(py_inc, pat_np.sub(np_inc, text))
        if new != text:
            path.write_text(new, errors="surrogateescape")
            fixed += 1
    print(f"[bootstrap] fixed wheel CMake include paths in {fixed} files")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
