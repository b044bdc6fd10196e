"""ament_python package exo_study (also a plain pip-installable distribution)."""

from setuptools import find_packages, setup

PACKAGE = "exo_study"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools", "exo_dynamics", "exo_human", "exo_control", "exo_gait_player", "exo_sim", "numpy", "numba", "matplotlib", "pyarrow", "dask", "distributed"],
    zip_safe=False,
    maintainer="exo-stack maintainers",
    maintainer_email="maintainers@exo-stack.invalid",
    description="The offline study: the paper's protocol and metrics, the experiment runner and its CLI, sweeps (on Dask), the fidelity audit, the stability map, the paper's tables and the reports.",
    license="Apache-2.0",
    extras_require={"test": ["pytest"]},
    entry_points={
        "console_scripts": [
            "exo-experiment = exo_study.experiment_cli:main",
        ],
    },
)
