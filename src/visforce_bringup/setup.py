import glob
import os

from setuptools import find_packages, setup

package_name = "visforce_bringup"


def share(pattern: str) -> list[tuple[str, list[str]]]:
    """Install files matching pattern under share/<pkg>/, keeping their sub-directories."""
    out: dict[str, list[str]] = {}
    for path in glob.glob(pattern, recursive=True):
        if os.path.isfile(path):
            out.setdefault(os.path.join("share", package_name, os.path.dirname(path)), []).append(
                path
            )
    return sorted(out.items())


def share_tree(src_root: str, dest: str) -> list[tuple[str, list[str]]]:
    """Install every file under src_root (relative to this directory) into share/<pkg>/dest/,
    keeping sub-directories: used for the repository's top-level config/ directory."""
    out: dict[str, list[str]] = {}
    for path in glob.glob(os.path.join(src_root, "**", "*"), recursive=True):
        if os.path.isfile(path):
            sub = os.path.relpath(os.path.dirname(path), src_root)
            target = os.path.normpath(os.path.join("share", package_name, dest, sub))
            out.setdefault(target, []).append(path)
    return sorted(out.items())


setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ]
    + share("models/**/*")
    + share_tree("../../config", "config"),
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="visforce developers",
    maintainer_email="dev@visforce.invalid",
    description="Experiments and bringup of both papers: launch files, config/, episodes, demos.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "demo = visforce_bringup.demo:main",
            "demo_sipvs = visforce_bringup.sipvs_demo:main",
            "compare = visforce_bringup.compare:main",
            "controller_bench = visforce_bringup.controller_bench:main",
            "servo_bench = visforce_bringup.servo_bench:main",
            "eih_bench = visforce_bringup.eih_bench:main",
            "realtime_bench = visforce_bringup.realtime_bench:main",
            "soak = visforce_bringup.soak:main",
            "sweep = visforce_bringup.sweep:main",
            "sweep_bench = visforce_bringup.sweep_bench:main",
        ],
        "visforce.reports": [
            "constrained_task = visforce_bringup.reports:constrained_task_report",
            "eih_servo = visforce_bringup.sipvs_report:eih_servo_report",
        ],
    },
)
