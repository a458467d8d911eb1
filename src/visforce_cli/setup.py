from setuptools import find_packages, setup

package_name = "visforce_cli"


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
    description="ROS 2 command-line stand-ins (run, launch, topic, param, bag, report).",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "talker = visforce_cli.demo_nodes:talker_main",
            "listener = visforce_cli.demo_nodes:listener_main",
            "recorder = visforce_cli.recorder_node:main",
            "player = visforce_cli.player_node:main",
            "bag_bench = visforce_cli.bag_bench:main",
        ],
    },
)
