"""Topic names, message types and QoS of the node graph: defined once, used by every node.

Graph (lock-step, simulated time)::

    gait player --/desired_joint_states (100 Hz, lookahead_s ahead)--> controller, plant, recorder
    plant --/clock, /joint_states (control rate)--> controller, player, recorder
    controller --/<name>/commands (JointState: effort, one torque per joint)--> plant
    controller --/<name>/controller_state (JointTrajectory: reference, feedback, error, output)
    player, plant, controller --/exo_sim/events (String, JSON)--> recorder
    recorder --/recorder/progress (TimeReference: newest state written)--> plant (flow control)
    recorder --/recorder/ready (TimeReference, latched: its readers matched)--> plant, player (start)
    controller --/<name>/alive (Empty, one latched message; DDS liveliness)--> plant

Queues: publishers keep the last 1,000 messages for reliable delivery; the recorder subscribes
with KEEP_ALL (it must lose nothing), the two ends of the control loop with depth 1 (the
controller answers the latest state, the plant applies the latest command: never a backlog of
stale ones after a stall); the desired stream's subscribers keep 1,000 samples (a source may
publish a whole plan at once). In lock-step the plant never runs more than its
``record_window`` (fewer than the publishers' 1,000) states ahead of what the recorder
acknowledged, so no queue can overflow whatever the recorder's pace.

Every command answers one state: it is a sensor_msgs/JointState with ``name`` = the joints,
``effort`` = the torques (N m) and ``header.stamp`` = that state's stamp (``header.frame_id`` =
``desired_hold`` when the controller tracked a held sample because the stream was late). The
lock-step plant applies a command only to the state it answers and drops stale ones, so a
controller that stalls and comes back can never put its answers one step (or a thousand) out of
phase. A command stamped 0 (another publisher) is taken as the answer to the current state.

Liveliness: the controller offers ``/<name>/alive`` (:data:`ALIVE_QOS`: automatic DDS liveliness
with a lease of :data:`ALIVE_LEASE_S`, asserted by the DDS middleware's own thread, so a busy
executor or a loaded machine keeps it; one latched message at start, so the plant knows it alive
as soon as they match). The lock-step plant waits for the answer of a live controller however
long the machine takes; it gives the safe torque once the lease expires (the process gone, or
stopped for longer than the lease's third, the worst case of the 2/3-lease assertion period), or
after its long bound. A controller without that topic (a user's own) counts as alive while its
commands publisher is in the graph (which a killed process leaves only after the DDS
participant lease, about 20 s with Fast DDS's defaults).

Flags in ``header.frame_id`` (:class:`Frame`): a state resulting from the safe torque
(``safe_torque``), a command tracking a held sample because the stream was late
(``desired_hold``); empty otherwise.

``/<name>/controller_state`` mirrors control_msgs/JointTrajectoryControllerState (not available
on PyPI) with a trajectory_msgs/JointTrajectory: ``header.stamp`` = the state's stamp,
``joint_names``, and six points in this order: reference (positions, velocities,
accelerations), feedback (positions, velocities), error (positions, velocities), output
(effort), then two points beyond control_msgs' four: the output's feed-forward part (effort) and
its feedback part (effort), output = feed-forward + feedback (:class:`exo_control.laws.LawParts`;
a reader of the four standard points ignores them). The output is the torque applied from the
state's stamp on (after the controller's delay), its parts those of the same command. Angles in
model radians, torques in N m. Point indices: :class:`exo_ros_common.topics.ControllerStatePoint`.
"""

from __future__ import annotations

from rclpy.duration import Duration
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy)

from .frames import Frame  # noqa: F401
from .topics import (CLOCK, DEFAULT_CONTROLLER_NAME, DEFAULT_TOPICS, DESIRED, EVENTS,  # noqa: F401
                     PROGRESS, RECORDER_READY, STATE, commands_topic, controller_alive_topic,
                     controller_state_topic)

#: Publishers of the streams: reliable, the last 1,000 messages kept for a slow subscriber.
STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                        reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

#: The control loop's own subscriptions (controller: states; plant: commands): the latest only.
CONTROL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

#: The desired stream's subscriptions (controller, plant): every sample, up to 1,000 in a burst.
DESIRED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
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

#: The recorder's ready on RECORDER_READY (sensor_msgs/TimeReference: ``header.stamp`` = when its
#: readers had matched every publisher they must hear, ``source`` = the bag): one message, latched,
#: so a node that matches the recorder later still gets it (exo_bag.ready).
READY_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: Events (few, none may be lost, late joiners get them): the desired stream's description, start,
#: timeouts, divergence, law switches.
EVENTS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: /clock as the plant publishes it: a stream like the others (rclpy's time source subscribes best
#: effort, depth 1; the recorder must get every one, however long it was paused).
CLOCK_QOS = STREAM_QOS

#: Lease of the controller's liveliness (``/<name>/alive``), s. Fast DDS asserts automatic
#: liveliness every 2/3 lease, so a controller process stopped (SIGSTOP, a VM pause) for up to a
#: third of it, 3 s, is always still alive; a killed one is declared gone within one lease. The
#: plant requests this same lease (Fast DDS expires a writer on the reader's requested lease).
ALIVE_LEASE_S = 9.0
ALIVE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL, liveliness=LivelinessPolicy.AUTOMATIC,
                       liveliness_lease_duration=Duration(seconds=ALIVE_LEASE_S))
