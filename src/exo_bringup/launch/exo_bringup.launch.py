"""ROS 2 Jazzy launch file: the four-node graph, built from the same node table and run
parameters as ``exo-bringup`` (``exo_bringup.nodes``: ``NODES``, ``RunChoices``,
``run_parameters``), so the two cannot drift apart.

    ros2 launch exo_bringup exo_bringup.launch.py controller:=ct subject:=M01 speed_m_s:=1.2

Arguments: one per field of ``RunChoices`` with its default (controller, mode, subject,
controller_subject, trajectory, speed_m_s, cycles, seed, control_rate_hz, pelvis,
reference_mode, initial_offset_deg as six comma-separated numbers, realtime_lead_s, bag_dir).
Each node gets its parameter file (``share/exo_bringup/config/<node>.yaml``, found by
``exo_bringup.params_files``) and then the run's parameters. The plant exits when the
run is done; the launch then shuts the graph down (OnProcessExit -> Shutdown), which finishes the
bag. Set ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a ROS_DOMAIN_ID of your own before launching.
"""

from dataclasses import fields

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from exo_bringup.nodes import NODES, PLANT, RunChoices, run_parameters
from exo_bringup.params_files import params_file


def _value(text: str, kind: type):
    if kind is tuple:
        return tuple(float(x) for x in text.replace(",", " ").split())
    return kind(text)


def _default_text(value) -> str:
    return ",".join(str(x) for x in value) if isinstance(value, tuple) else str(value)


def _nodes(context):
    kinds = RunChoices.field_types()
    choices = RunChoices(**{name: _value(LaunchConfiguration(name).perform(context), kind)
                            for name, kind in kinds.items()})
    params = run_parameters(choices)
    actions = {t.node: Node(package=t.package, executable=t.executable, name=t.node, output="screen",
                            parameters=[str(params_file(t.params_file)), params[t.node]]) for t in NODES}
    stop = RegisterEventHandler(OnProcessExit(target_action=actions[PLANT.node], on_exit=[
        EmitEvent(event=Shutdown(reason="plant finished"))]))
    return [actions[t.node] for t in NODES] + [stop]


def generate_launch_description():
    args = [DeclareLaunchArgument(f.name, default_value=_default_text(f.default)) for f in fields(RunChoices)]
    return LaunchDescription(args + [OpaqueFunction(function=_nodes)])
