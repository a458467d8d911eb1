import glob
import os

from setuptools import find_packages, setup

package_name = "visforce_vision"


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
    + share("models/**/*")
    + share("launch/**/*"),
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="visforce developers",
    maintainer_email="dev@visforce.invalid",
    description=(
        "30 Hz image-feature tracking: the tool-tip marker of the fixed camera and the "
        "ArUco target's corner points of the eye-in-hand camera."
    ),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "tracker = visforce_vision.tracker_node:main",
            "tracker_offline = visforce_vision.offline:main",
            "tracker_bench = visforce_vision.bench:main",
            "point_tracker = visforce_vision.point_tracker_node:main",
            "point_tracker_bench = visforce_vision.point_bench:main",
        ],
    },
)
