"""Topic names and message types of the node graph, defined once (ROS-free: the bringup and the
parameter tables import this without rclpy). QoS profiles: :mod:`exo_ros_common.interfaces`."""

from __future__ import annotations

import enum

DESIRED = "/desired_joint_states"
STATE = "/joint_states"
CLOCK = "/clock"
EVENTS = "/exo_sim/events"
PROGRESS = "/recorder/progress"
#: The recorder's announcement that its readers have matched the publishers it must hear
#: (sensor_msgs/TimeReference, latched; exo_bag.ready).
RECORDER_READY = "/recorder/ready"
DEFAULT_CONTROLLER_NAME = "exo_controller"
#: The coupled plant's human joint states (sensor_msgs/JointState; exo_sim.human_topics).
HUMAN_STATE = "/exo_sim/human_joint_states"
#: The coupled plant's cuffs (exo_human.CUFF_NAMES), one geometry_msgs/WrenchStamped topic each.
CUFFS = ("l_thigh", "l_shank", "l_foot", "r_thigh", "r_shank", "r_foot")


def cuff_topic(cuff: str) -> str:
    """``/exo_sim/cuffs/<cuff>`` (geometry_msgs/WrenchStamped: the cuff's load on the human)."""
    return f"/exo_sim/cuffs/{cuff}"


def cuff_frame(cuff: str) -> str:
    """``<cuff>_cuff``: the frame of a cuff's wrench (exo_sim.human_topics)."""
    return f"{cuff}_cuff"


def human_topics() -> dict:
    """The coupled plant's extra topics and their types (recorded with plant_model coupled)."""
    return {HUMAN_STATE: "sensor_msgs/msg/JointState",
            **{cuff_topic(c): "geometry_msgs/msg/WrenchStamped" for c in CUFFS}}


def commands_topic(controller_name: str = DEFAULT_CONTROLLER_NAME) -> str:
    """``/<controller_name>/commands`` (the ros2_control forward-command convention)."""
    return f"/{controller_name}/commands"


def is_commands_topic(topic: str) -> bool:
    """Whether ``topic`` is a controller's commands topic, ``/<controller_name>/commands``."""
    head, sep, tail = topic.strip("/").partition("/")
    return bool(head) and sep == "/" and tail == "commands"


def controller_state_topic(controller_name: str = DEFAULT_CONTROLLER_NAME) -> str:
    return f"/{controller_name}/controller_state"


def controller_alive_topic(controller_name: str = DEFAULT_CONTROLLER_NAME) -> str:
    """``/<controller_name>/alive`` (std_msgs/Empty): the controller's DDS liveliness, which the
    lock-step plant watches (:data:`exo_ros_common.interfaces.ALIVE_QOS`)."""
    return f"/{controller_name}/alive"


def law_state_topic(controller_name: str = DEFAULT_CONTROLLER_NAME) -> str:
    """``/<controller_name>/law_state`` (sensor_msgs/JointState): a stateful law's state by name,
    e.g. the adaptive law's estimate theta_hat (:mod:`exo_control.law_state`)."""
    return f"/{controller_name}/law_state"


#: The stack's topics and their types (what the recorder records by default).
DEFAULT_TOPICS = {
    CLOCK: "rosgraph_msgs/msg/Clock",
    STATE: "sensor_msgs/msg/JointState",
    DESIRED: "sensor_msgs/msg/JointState",
    commands_topic(): "sensor_msgs/msg/JointState",
    controller_state_topic(): "trajectory_msgs/msg/JointTrajectory",
    law_state_topic(): "sensor_msgs/msg/JointState",
    EVENTS: "std_msgs/msg/String",
    "/parameter_events": "rcl_interfaces/msg/ParameterEvent",
}


class ControllerStatePoint(enum.IntEnum):
    """The points of a ``controller_state`` message by index (:mod:`exo_ros_common.interfaces`):
    the four of control_msgs/JointTrajectoryControllerState, then the output's two parts."""

    REFERENCE = 0
    FEEDBACK = 1
    ERROR = 2
    OUTPUT = 3
    OUTPUT_FEEDFORWARD = 4
    OUTPUT_FEEDBACK = 5
