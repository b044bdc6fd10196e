"""ament_python package exo_bringup (also a plain pip-installable distribution)."""

from setuptools import find_packages, setup

PACKAGE = "exo_bringup"
# The nodes' parameter files (the repository's config/, one per node) go to share/<pkg>/config,
# where exo_bringup.params_files and the launch file find them through the ament index.
PARAMS_FILES = [f"../../config/{name}.yaml" for name in ("controller", "gait_player", "plant",
                                                          "recorder")]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", ["launch/exo_bringup.launch.py"]),
        (f"share/{PACKAGE}/config", PARAMS_FILES),
        (f"share/{PACKAGE}/config/foxglove", ["../../config/foxglove/exo_run.json"]),  # the run's layout
    ],
    install_requires=["setuptools", "exo_dynamics", "exo_human", "exo_ros_common", "exo_control", "exo_gait_player", "exo_sim", "exo_bag", "exo_analysis", "PyYAML"],
    zip_safe=False,
    maintainer="exo-stack maintainers",
    maintainer_email="maintainers@exo-stack.invalid",
    description="Bringup of the exo stack: the one table of nodes and parameters, exo-bringup and the ROS 2 launch file.",
    license="Apache-2.0",
    extras_require={"test": ["pytest"]},
    entry_points={
        "console_scripts": [
            "exo-bringup = exo_bringup.entry:bringup",
            "exo-plant-controller = exo_bringup.entry:plant_controller",
        ],
    },
)
