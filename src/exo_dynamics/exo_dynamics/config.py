"""Where the model's data files are (``exoskeleton.yaml``, ``subjects/<NAME>.yaml``).

The repository's top-level ``config/`` folder is the one source of every preset and parameter
file. The model's data is shipped inside this package as ``exo_dynamics/config`` (a symbolic link
in the source tree; setup.py copies only the model's files into wheels and colcon installs), so
an installed stack finds the same files as a checkout. The nodes' parameter files there are
shipped by exo_bringup (:mod:`exo_bringup.params_files`). ``EXO_CONFIG_DIR`` overrides the
location (for a user's own configuration tree).
"""

from __future__ import annotations

import os
from pathlib import Path

from .errors import ConfigFileError


def config_dir() -> Path:
    """The configuration folder: ``$EXO_CONFIG_DIR`` if set, else the packaged copy."""
    env = os.environ.get("EXO_CONFIG_DIR")
    return Path(env) if env else Path(__file__).resolve().parent / "config"


def config_path(*parts: str) -> Path:
    """Path of one configuration file, for example ``config_path("subjects", "M01.yaml")``.

    Raises
    ------
    ConfigFileError
        If the file does not exist.
    """
    path = config_dir().joinpath(*parts)
    if not path.is_file():
        raise ConfigFileError(f"{path}: expected a configuration file, got nothing at that path "
                              f"(config folder {config_dir()})")
    return path
