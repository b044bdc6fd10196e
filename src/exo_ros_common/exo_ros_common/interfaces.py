"""Topic names, message types and QoS of the node graph: defined once, used by every node.

Graph (lock-step, simulated time)::

    gait player --/gait_reference (latched)--> controller, plant
    gait player --/desired_joint_states (100 Hz)--> recorder
    plant --/clock, /joint_states (control rate)--> controller, player, recorder
    controller --/<name>/commands (Float64MultiArray, one torque per joint)--> plant
    controller --/<name>/controller_state (JointTrajectory: reference, feedback, error, output)
    plant, controller --/exo_sim/events (String, JSON)--> recorder
    recorder --/recorder/progress (TimeReference: newest state written)--> plant (flow control)

Queues: publishers keep the last 1,000 messages for reliable delivery; the recorder subscribes
with KEEP_ALL (it must lose nothing), the two ends of the control loop with depth 1 (the
controller answers the latest state, the plant applies the latest command: never a backlog of
stale ones after a stall). In lock-step the plant never runs more than its ``record_window``
(fewer than the publishers' 1,000) states ahead of what the recorder acknowledged, so no queue can
overflow whatever the recorder's pace.

Every command answers one state: its layout carries that state's stamp,
``layout.dim[0] = {label: "joints@<stamp_ns>", size: 6, stride: 6}`` (consumers that read only
``data``, like ros2_control's forward command controller, are unaffected). The lock-step plant
applies a command only to the state it answers and drops stale ones, so a controller that stalls
and comes back can never put its answers one step (or a thousand) out of phase. A command without
a stamp (another publisher) is taken as the answer to the current state.

``/<name>/controller_state`` mirrors control_msgs/JointTrajectoryControllerState (not available
on PyPI) with a trajectory_msgs/JointTrajectory: ``header.stamp`` = the state's stamp,
``joint_names``, and four points in this order: reference (positions, velocities,
accelerations), feedback (positions, velocities), error (positions, velocities), output
(effort). Angles in model radians, torques in N m.
"""

from __future__ import annotations

from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)
from std_msgs.msg import MultiArrayDimension, MultiArrayLayout

from .topics import (CLOCK, DEFAULT_CONTROLLER_NAME, DEFAULT_TOPICS, DESIRED, EVENTS,  # noqa: F401
                     PROGRESS, REFERENCE, STATE, commands_topic, controller_state_topic)

#: Publishers of the streams: reliable, the last 1,000 messages kept for a slow subscriber.
STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                        reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

#: The control loop's own subscriptions (controller: states; plant: commands): the latest only.
CONTROL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

#: The recorder's subscriptions: every message, however far behind it is (and, for the latched
#: topics, what was published before it joined).
RECORD_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
RECORD_LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                                durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: The recorder's acknowledgements on PROGRESS (sensor_msgs/TimeReference: ``time_ref`` = stamp of
#: the newest state written, ``source`` = the bag): the lock-step plant's flow control.
PROGRESS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                          reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

#: The reference: published once, delivered to late joiners.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: Events (few, none may be lost, late joiners get them): start, timeouts, divergence, law switches.
EVENTS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)

_STAMP_PREFIX = "joints@"


def command_layout(stamp_ns: int, n: int = 6) -> MultiArrayLayout:
    """The layout of a command answering the state stamped ``stamp_ns``."""
    return MultiArrayLayout(dim=[MultiArrayDimension(label=f"{_STAMP_PREFIX}{int(stamp_ns)}",
                                                     size=n, stride=n)])


def command_stamp(layout: MultiArrayLayout) -> int | None:
    """The stamp a command answers (None for a command without one)."""
    if layout.dim and layout.dim[0].label.startswith(_STAMP_PREFIX):
        try:
            return int(layout.dim[0].label[len(_STAMP_PREFIX):])
        except ValueError:
            return None
    return None


#: /clock as the plant publishes it: a stream like the others (rclpy's time source subscribes best
#: effort, depth 1; the recorder must get every one, however long it was paused).
CLOCK_QOS = STREAM_QOS
