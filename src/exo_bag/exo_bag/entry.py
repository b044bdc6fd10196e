"""Console-script entry points of exo_bag: stop handlers first, then the heavy imports.

``python -m exo_bag.entry recorder [--ros-args ...]`` runs one (see :mod:`exo_ros_common.entry`).
"""

from exo_ros_common.entry import lazy_main, run_from_command_line

recorder = lazy_main("exo_bag.recorder_node")

if __name__ == "__main__":
    run_from_command_line(globals())
