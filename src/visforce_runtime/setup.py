from setuptools import find_packages, setup

package_name = "visforce_runtime"


setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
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
