"""``exo-plant-controller``: the plant simulator and the controller in one process.

Manual composition (the rclpy equivalent of a ROS 2 component container holding two
components): :class:`exo_sim.plant_node.PlantSimulator` and
:class:`exo_control.controller_node.Controller`, the same node classes as ``exo-plant`` and
``exo-controller``, built in that order on one rclpy context and one EventsExecutor
(:class:`exo_ros_common.node_main.Composition`). Each keeps its own name, parameter table,
topics and QoS; ``--ros-args --params-file FILE`` sections apply per node name
(``plant_simulator``, ``exo_controller``, ``/**`` to both), so the rest of the graph cannot tell
them from two processes. The lock-step hand-off plant -> controller -> plant then stays inside
one DDS participant (no receive-thread wake-up between processes), and by default not even
through DDS: :mod:`exo_bringup.direct` hands each state to the controller and its command back in
the plant's callback (the plant's ``rt_direct`` parameter; the topics are published as before).

The plant leads: the process ends when the plant's run ends, with the plant's exit code (3 if
the legs diverged); the controller ends with it (closed after the plant: its
``controller_summary`` event, then both nodes' publishers flushed). A stop signal stops both.

Usage: ``exo-plant-controller --ros-args --params-file config/plant.yaml --params-file
config/controller.yaml [--params-file run.yaml]``.
"""

from __future__ import annotations

from exo_control.controller_node import Controller
from exo_ros_common.node_main import Composition, run
from exo_sim.plant_node import PlantSimulator

from .direct import link

#: The composed process's nodes, the lead (the plant) first; linked directly once built.
PLANT_AND_CONTROLLER = Composition((PlantSimulator, Controller), after_build=link)


def _done(nodes: tuple) -> bool:
    """The plant's run is over (the lead's end ends the process)."""
    return nodes[0].finished


def main(args: list[str] | None = None) -> int:
    return run(PLANT_AND_CONTROLLER, args, done=_done)


if __name__ == "__main__":
    raise SystemExit(main())
