"""Console-script entry points of exo_control: stop handlers first, then the heavy imports.

``python -m exo_control.entry controller [--ros-args ...]`` runs one (see :mod:`exo_ros_common.entry`).
"""

from exo_ros_common.entry import lazy_main, run_from_command_line

controller = lazy_main("exo_control.controller_node")

if __name__ == "__main__":
    run_from_command_line(globals())
