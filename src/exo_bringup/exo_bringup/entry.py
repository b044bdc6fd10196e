"""Console-script entry points of exo_bringup: stop handlers first, then the heavy imports.

``python -m exo_bringup.entry bringup [--ros-args ...]`` runs one (see :mod:`exo_ros_common.entry`).
"""

from exo_ros_common.entry import lazy_main, run_from_command_line

bringup = lazy_main("exo_bringup.bringup", watchdog=False, node=False)  # it stops its nodes in order first
plant_controller = lazy_main("exo_bringup.composed")  # the plant and the controller in one process

if __name__ == "__main__":
    run_from_command_line(globals())
