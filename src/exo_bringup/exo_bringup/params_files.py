"""Where the nodes' parameter files are: shipped by exo_bringup, found through the ament index.

The files live in the repository's top-level ``config/`` (``controller.yaml``,
``gait_player.yaml``, ``plant.yaml``, ``recorder.yaml``: one per node, the name each node table's
``params_file`` gives). exo_bringup installs them as ``share/exo_bringup/config/`` (setup.py
``data_files``, as ros2_control_demos' bringup packages do), where a ROS install finds them
through the ament index; in the editable venv of a checkout (where nothing is installed under
``share``) they are read from the source tree, and a plain (non-editable) pip install has them in
``<sys.prefix>/share/exo_bringup/config``. ``EXO_CONFIG_DIR`` overrides both (a user's own
configuration tree, as for the model's presets).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from exo_dynamics.errors import ConfigFileError

__all__ = ["PACKAGE", "params_file", "params_file_candidates"]

PACKAGE = "exo_bringup"
#: src/exo_bringup/exo_bringup/params_files.py -> the repository (only inside a checkout).
_CHECKOUT = Path(__file__).resolve().parents[3]


def _ament_share() -> Path | None:
    """``share/exo_bringup`` of the ament index, or None if exo_bringup is not installed there."""
    try:
        from ament_index_python.packages import (PackageNotFoundError,
                                                 get_package_share_directory)
    except ImportError:
        return None
    try:
        return Path(get_package_share_directory(PACKAGE))
    except (PackageNotFoundError, OSError, ValueError, LookupError):  # OSError: no prefix path
        return None


def params_file_candidates(name: str) -> list[Path]:
    """Where :func:`params_file` looks for ``name``, in order."""
    out: list[Path] = []
    env = os.environ.get("EXO_CONFIG_DIR")
    if env:
        out.append(Path(env) / name)
    share = _ament_share()
    if share is not None:
        out.append(share / "config" / name)
    if (_CHECKOUT / "src" / PACKAGE / "package.xml").is_file():
        out.append(_CHECKOUT / "config" / name)
    out.append(Path(sys.prefix) / "share" / PACKAGE / "config" / name)  # a plain pip install
    return out


def params_file(name: str) -> Path:
    """Path of a node's parameter file, for example ``params_file("controller.yaml")``.

    Parameters
    ----------
    name : str
        The file name (a node table's ``params_file``).

    Returns
    -------
    Path
        The first existing of :func:`params_file_candidates`.

    Raises
    ------
    ConfigFileError
        If none exists.
    """
    candidates = params_file_candidates(name)
    for path in candidates:
        if path.is_file():
            return path
    searched = ", ".join(str(p) for p in candidates)
    raise ConfigFileError(f"{name}: expected a node parameter file in share/{PACKAGE}/config "
                          f"(ament index or sys.prefix), the checkout's config/ or "
                          f"$EXO_CONFIG_DIR; searched {searched}, got none")
