"""exo_ros_common.wire_buffer: the preallocated encoder gives JointStateEncoder's bytes exactly,
for every message shape, frame and stamp (and rclpy reads them back)."""

from __future__ import annotations

import numpy as np
import pytest

from exo_dynamics.joints import COORDINATE_NAMES, JOINT_NAMES
from exo_ros_common.wire import JointStateDecoder, JointStateEncoder, WireError
from exo_ros_common.wire_buffer import BufferedJointStateEncoder


@pytest.mark.parametrize("names", [COORDINATE_NAMES, JOINT_NAMES, ("a", "bb", "ccc")])
def test_same_bytes_as_the_reference_encoder(names):
    ref, buf = JointStateEncoder(names), BufferedJointStateEncoder(names)
    rng = np.random.default_rng(3)
    n = len(names)
    for frame in ("", "safe_torque", "desired_hold", "x"):
        for present in [(1, 1, 1), (0, 0, 1), (1, 0, 0), (0, 0, 0), (1, 1, 0), (0, 1, 0)]:
            for stamp in (0, 5, 1_734_000_000_123_456_789):
                args = [rng.normal(size=n).tolist() if p else () for p in present]
                assert buf.encode(stamp, *args, frame_id=frame) == ref.encode(stamp, *args, frame_id=frame)


def test_buffer_reuse_never_leaks_into_returned_bytes():
    enc = BufferedJointStateEncoder(JOINT_NAMES)
    first = enc.encode(1, (), (), [1.0] * 6)
    enc.encode(2, (), (), [2.0] * 6)
    view = JointStateDecoder().decode(first)
    assert view.stamp_ns == 1 and list(view.effort) == [1.0] * 6


def test_wrong_length_is_refused():
    with pytest.raises(WireError, match="expected 6 values"):
        BufferedJointStateEncoder(JOINT_NAMES).encode(0, [1.0] * 5)


def test_rclpy_reads_it():
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    data = BufferedJointStateEncoder(COORDINATE_NAMES).encode(1_500_000_000, [0.1] * 9, [0.2] * 9, [0.3] * 9,
                                                              "safe_torque")
    msg = deserialize_message(data, JointState)
    assert msg.header.stamp.sec == 1 and msg.header.stamp.nanosec == 500_000_000
    assert msg.header.frame_id == "safe_torque" and list(msg.name) == list(COORDINATE_NAMES)
    assert list(msg.effort) == [0.3] * 9
