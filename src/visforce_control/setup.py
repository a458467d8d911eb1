import glob
import os

from setuptools import find_packages, setup

package_name = "visforce_control"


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
    description="Adaptive visual position/force control, trajectory designer, visual servoing.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "designer = visforce_control.designer_node:main",
            "controller = visforce_control.controller_node:main",
            "servo = visforce_control.servo_node:main",
            "arm = visforce_control.arm_node:main",
        ],
    },
)
