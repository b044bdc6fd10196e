"""ament_python package exo_human (also a plain pip-installable distribution)."""

from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = "exo_human"
HERE = Path(__file__).resolve().parent
# The coupled plant's parameters live in the repository's config/human.yaml; exo_human/config is a
# symlink to config/ and only that file is shipped (inside the package and under share/).
CONFIG = sorted(p.relative_to(HERE).as_posix() for p in (HERE / PACKAGE / "config").glob("human.yaml"))

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: [p.split("/", 1)[1] for p in CONFIG]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", CONFIG),
    ],
    install_requires=["setuptools", "numpy", "numba", "PyYAML", "exo_dynamics", "exo_control"],
    zip_safe=False,
    maintainer="exo-stack maintainers",
    maintainer_email="maintainers@exo-stack.invalid",
    description="Coupled human + exoskeleton plant with cuffs, misalignment and passive joint moments.",
    license="Apache-2.0",
    extras_require={"test": ["pytest", "scipy"]},
)
