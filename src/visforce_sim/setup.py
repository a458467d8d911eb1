import glob
import os

from setuptools import find_packages, setup

package_name = "visforce_sim"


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
        "MuJoCo stations: the constrained robot (arm, wall, JR3, camera, LuGre) and the "
        "eye-in-hand TX90 with its wrist camera and planar target."
    ),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "sim = visforce_sim.sim_node:main",
            "eih_sim = visforce_sim.eih_sim_node:main",
            "echo_controller = visforce_sim.echo_controller:main",
            "sim_bench = visforce_sim.bench:main",
            "contact_check = visforce_sim.contact_check:main",
        ],
    },
)
