import glob
import os

from setuptools import find_packages, setup

package_name = "visforce_runtime"


def share(pattern: str) -> list[tuple[str, list[str]]]:
    """Install files matching pattern under share/<pkg>/, keeping their sub-directories."""
    out: dict[str, list[str]] = {}
    for path in glob.glob(pattern, recursive=True):
        if os.path.isfile(path):
            out.setdefault(os.path.join("share", package_name, os.path.dirname(path)), []).append(
                path
            )
    return sorted(out.items())


setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ]
    + share("models/**/*"),
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="visforce developers",
    maintainer_email="dev@visforce.invalid",
    description="Node runtime: main, parameter spec, intra-process, components, CDR, SCHED_FIFO.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "container = visforce_runtime.container:main",
            "ipc_bench = visforce_runtime.ipc_bench:main",
        ],
    },
)
