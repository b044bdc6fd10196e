"""ament_python package exo_gait_player (also a plain pip-installable distribution)."""

from setuptools import find_packages, setup

PACKAGE = "exo_gait_player"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools", "exo_dynamics", "exo_ros_common", "numpy", "scipy", "matplotlib", "ezc3d"],
    zip_safe=False,
    maintainer="exo-stack maintainers",
    maintainer_email="maintainers@exo-stack.invalid",
    description="Gait pipeline from motion capture to a smooth periodic reference, and the player node.",
    license="Apache-2.0",
    extras_require={"test": ["pytest"]},
    entry_points={
        "console_scripts": [
            "exo-gait = exo_gait_player.cli:main",
            "exo-gait-player = exo_gait_player.entry:gait_player",
        ],
    },
)
