"""The coupled plant's extra outputs on the graph: the cuff loads and the human's joint states.

With ``plant_model: coupled`` the plant node publishes, with every state on ``/joint_states``
(the exoskeleton's encoders, what the controller measures: its meaning is unchanged) and with
the same stamp:

- ``/exo_sim/human_joint_states`` (sensor_msgs/JointState, :data:`exo_ros_common.topics.HUMAN_STATE`):
  the human's six joints (:data:`exo_dynamics.JOINT_NAMES`, model radians and rad/s); effort =
  the torques at the human's own joints (passive elastic moments, joint damping and the wearer's
  own effort), N m;
- ``/exo_sim/cuffs/<cuff>`` (geometry_msgs/WrenchStamped, :func:`exo_ros_common.topics.cuff_topic`),
  one per cuff of :data:`exo_human.CUFF_NAMES` (l_thigh, l_shank, l_foot, r_thigh, r_shank,
  r_foot): the load of the cuff **on the human**, ``header.frame_id`` = ``<cuff>_cuff``, a frame
  fixed to the human segment at the cuff's attachment point with x along the segment distally
  (``force.x`` = tangential force, N), y = x rotated +90 deg in the sagittal plane (``force.y`` =
  normal force, N: anterior for thigh and shank in standing, upward for the foot), z = x cross y
  (``force.z`` = 0, planar model); ``torque.z`` = the cuff model's moment on the human segment,
  N m (:class:`exo_sim.coupled_plant.CuffLoads`), ``torque.x`` = ``torque.y`` = 0. The force on
  the exoskeleton is the opposite.

Both are published before the state of the same stamp, so whoever has a state has the human's
outputs of the same instant queued. Messages are serialized here (CDR), as the states are
(:mod:`exo_ros_common.wire`).
"""

from __future__ import annotations

import struct

from exo_ros_common.topics import HUMAN_STATE, cuff_frame, cuff_topic
from exo_ros_common.wire import JointStateEncoder

_LE_HEADER = b"\x00\x01\x00\x00"


def _string(s: str) -> bytes:
    b = s.encode() + b"\x00"
    return struct.pack("<I", len(b)) + b


def encode_wrench_stamped(stamp_ns: int, frame_id: str, force, torque) -> bytes:
    """One geometry_msgs/WrenchStamped as CDR bytes (little-endian).

    Parameters
    ----------
    stamp_ns : int
    frame_id : str
    force, torque : sequence of 3 float
        N, N m.
    """
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    body = struct.pack("<iI", sec, nsec) + _string(frame_id)
    body += bytes((-len(body)) % 8)  # the float64s align to 8 (offsets after the encapsulation)
    return _LE_HEADER + body + struct.pack("<6d", *force, *torque)


class HumanTopics:
    """Publishers of the coupled plant's outputs on ``node`` (a plant node), and their publication.

    Parameters
    ----------
    node : rclpy.node.Node
    qos : rclpy.qos.QoSProfile
        The states' (:data:`exo_ros_common.interfaces.STREAM_QOS`).
    """

    def __init__(self, node, qos):
        from geometry_msgs.msg import WrenchStamped
        from sensor_msgs.msg import JointState

        from exo_dynamics.joints import JOINT_NAMES
        from exo_human import CUFF_NAMES

        self.cuffs = CUFF_NAMES
        self.frames = tuple(cuff_frame(c) for c in CUFF_NAMES)
        self.human_pub = node.create_publisher(JointState, HUMAN_STATE, qos)
        self.cuff_pubs = tuple(node.create_publisher(WrenchStamped, cuff_topic(c), qos) for c in CUFF_NAMES)
        self.encoder = JointStateEncoder(JOINT_NAMES)

    def publishers(self) -> dict:
        """topic -> publisher (the node's start-up counts their matched subscriptions)."""
        out = {HUMAN_STATE: self.human_pub}
        out.update({cuff_topic(c): p for c, p in zip(self.cuffs, self.cuff_pubs)})
        return out

    def publish(self, stamp_ns: int, plant) -> None:
        """The human's joint states and the cuff loads of ``plant`` (a CoupledSteppedPlant) now."""
        _, q, qd, tau = plant.human_joint_state()
        self.human_pub.publish(self.encoder.encode(stamp_ns, q.tolist(), qd.tolist(), tau.tolist()))
        loads = plant.cuff_loads()
        for i, pub in enumerate(self.cuff_pubs):
            f_t, f_n = loads.force[i]
            pub.publish(encode_wrench_stamped(stamp_ns, self.frames[i], (f_t, f_n, 0.0),
                                              (0.0, 0.0, loads.moment[i])))
