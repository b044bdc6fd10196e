"""The node set of the stack, once: what ``exo-bringup`` starts, in which order it starts and
stops them, and every node's parameter table (the launch file reads this too).

Start order: the recorder first (it must hear everything), then the controller and the gait
player, the plant last (it starts stepping once everyone is connected). Stop order: the plant
first (it ends the run), then the player and the controller, the recorder last (it takes what is
still queued, then finishes the bag).
"""

from __future__ import annotations

from exo_bag.recorder_params import RECORDER
from exo_control.controller_params import CONTROLLER
from exo_gait_player.player_params import PLAYER
from exo_ros_common.params import NodeParameters
from exo_sim.plant_params import PLANT

#: Every node, in start order.
NODES: tuple[NodeParameters, ...] = (RECORDER, CONTROLLER, PLAYER, PLANT)
#: Stop order, in stages (the nodes of a stage are stopped together).
STOP_ORDER: tuple[tuple[str, ...], ...] = ((PLANT.node,), (PLAYER.node, CONTROLLER.node), (RECORDER.node,))
BY_NAME = {n.node: n for n in NODES}
__all__ = ["BY_NAME", "CONTROLLER", "NODES", "PLANT", "PLAYER", "RECORDER", "STOP_ORDER"]
