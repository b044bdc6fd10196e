"""ament_python package exo_sim (also a plain pip-installable distribution)."""

from setuptools import find_packages, setup

PACKAGE = "exo_sim"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools", "exo_dynamics", "exo_human", "exo_ros_common", "exo_control", "exo_gait_player", "numpy", "numba"],
    zip_safe=False,
    maintainer="exo-stack maintainers",
    maintainer_email="maintainers@exo-stack.invalid",
    description="The closed loop of the legs: integrators (numpy reference and numba-compiled), the plant's effects, the plant's stepping and the plant simulator node.",
    license="Apache-2.0",
    extras_require={"test": ["pytest"]},
    entry_points={
        "console_scripts": [
            "exo-plant = exo_sim.entry:plant",
        ],
    },
)
