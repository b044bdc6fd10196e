"""Console-script entry points of exo_sim: stop handlers first, then the heavy imports.

``python -m exo_sim.entry plant [--ros-args ...]`` runs one (see :mod:`exo_ros_common.entry`).
"""

from exo_ros_common.entry import lazy_main, run_from_command_line

plant = lazy_main("exo_sim.plant_node")

if __name__ == "__main__":
    run_from_command_line(globals())
