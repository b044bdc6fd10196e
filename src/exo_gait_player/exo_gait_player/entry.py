"""Console-script entry points of exo_gait_player: stop handlers first, then the heavy imports.

``python -m exo_gait_player.entry gait_player [--ros-args ...]`` runs one (see :mod:`exo_ros_common.entry`).
"""

from exo_ros_common.entry import lazy_main, run_from_command_line

gait_player = lazy_main("exo_gait_player.player_node")

if __name__ == "__main__":
    run_from_command_line(globals())
