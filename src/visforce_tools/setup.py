import glob
import os

from setuptools import find_packages, setup

package_name = "visforce_tools"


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
    + share("launch/**/*")
    + share_tree("../../config", "config"),
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="visforce developers",
    maintainer_email="dev@visforce.invalid",
    description="ROS 2-style CLI (run, launch, topic, param, bag), reports, test harness.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "talker = visforce_tools.demo_nodes:talker_main",
            "listener = visforce_tools.demo_nodes:listener_main",
            "recorder = visforce_tools.recorder_node:main",
            "player = visforce_tools.player_node:main",
            "container = visforce_tools.container:main",
            "ipc_bench = visforce_tools.ipc_bench:main",
            "bag_bench = visforce_tools.bag_bench:main",
        ],
    },
)
