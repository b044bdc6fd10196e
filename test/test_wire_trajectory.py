"""exo_ros_common.wire_trajectory: the hand-laid JointTrajectory bytes against rclpy's
serialisation both ways, byte for byte against rosbags' CDR serialiser (an independent one, with
zero padding), and read back by exo_bag.cdr; for the controller's own messages (its
``_state_msg`` reference path against its ``_state_bytes``) and for general shapes (seeded).

rclpy leaves alignment padding and a tail past the message's end (its buffer is the estimated
size) as they were in memory, so its bytes are compared with the padding set to zero and up to
the message's end; that those bytes are padding is checked too (rclpy reads rclpy's bytes
the same with them set to 0xAA), and that the message ends there (rclpy reads it cut there)."""

from __future__ import annotations

import functools
from types import SimpleNamespace

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from exo_dynamics.joints import JOINT_NAMES
from exo_ros_common.messages import time_msg
from exo_ros_common.wire import WireError
from exo_ros_common.wire_trajectory import (POINT_FIELDS, JointTrajectoryEncoder, PointLayout,
                                            controller_state_layout)

NS = 1_000_000_000


def rclpy_message(stamp_ns, frame_id, names, points, arrays, tfs_ns) -> JointTrajectory:
    """The rclpy message of the encoder's inputs (arrays in the encoder's field order)."""
    m = JointTrajectory()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp_ns, NS)
    m.header.frame_id = frame_id
    m.joint_names = list(names)
    it = iter(arrays)
    out = []
    for i, layout in enumerate(points):
        p = JointTrajectoryPoint()
        for name, k in zip(POINT_FIELDS, layout):
            if k:
                setattr(p, name, [float(x) for x in next(it)])
        p.time_from_start.sec, p.time_from_start.nanosec = divmod(tfs_ns[i], NS)
        out.append(p)
    m.points = out
    return m


@functools.lru_cache(maxsize=1)
def typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def rosbags_bytes(m: JointTrajectory) -> bytes:
    ts = typestore()
    T = ts.types
    header = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=m.header.stamp.sec,
                                                                            nanosec=m.header.stamp.nanosec),
                                      frame_id=m.header.frame_id)
    points = [T["trajectory_msgs/msg/JointTrajectoryPoint"](
        **{f: np.asarray(getattr(p, f), dtype=np.float64) for f in POINT_FIELDS},
        time_from_start=T["builtin_interfaces/msg/Duration"](sec=p.time_from_start.sec,
                                                             nanosec=p.time_from_start.nanosec))
        for p in m.points]
    msg = T["trajectory_msgs/msg/JointTrajectory"](header=header, joint_names=list(m.joint_names), points=points)
    return bytes(ts.serialize_cdr(msg, "trajectory_msgs/msg/JointTrajectory"))


def with_padding(data: bytes, padding: np.ndarray, value: int) -> bytes:
    out = np.frombuffer(data, dtype=np.uint8).copy()
    out[padding] = value
    return out.tobytes()


def check_against_references(data: bytes, m: JointTrajectory, padding: np.ndarray) -> None:
    """``data`` (the encoder's) is ``m`` on the wire: what rclpy reads, what rclpy writes, what
    rosbags writes, what exo_bag.cdr reads."""
    assert deserialize_message(data, JointTrajectory) == m
    ref = serialize_message(m)
    assert len(ref) >= len(data)
    assert deserialize_message(ref[:len(data)], JointTrajectory) == m  # rclpy's message ends where ours does
    assert with_padding(ref[:len(data)], padding, 0) == data
    assert not np.frombuffer(data, dtype=np.uint8)[padding].any()
    assert deserialize_message(with_padding(ref, padding, 0xAA), JointTrajectory) == m  # padding indeed
    assert data == rosbags_bytes(m)
    from exo_bag.cdr import decode_joint_trajectory

    d = decode_joint_trajectory(data)
    assert d.stamp_ns == m.header.stamp.sec * NS + m.header.stamp.nanosec
    assert d.joint_names == tuple(m.joint_names) and len(d.points) == len(m.points)
    for got, want in zip(d.points, m.points):
        for f in POINT_FIELDS:
            assert np.asarray(got[f]).tobytes() == np.asarray(getattr(want, f), dtype=np.float64).tobytes()


def random_string(rng, max_len=12):
    alphabet = list("abcxyz_/0") + ["é", "ß", "力", "🦵"]  # 1- to 4-byte UTF-8: odd byte lengths
    return "".join(rng.choice(alphabet, size=int(rng.integers(0, max_len + 1))))


def random_values(rng, k):
    v = rng.normal(size=k) * 10.0 ** rng.integers(-3, 4)
    special = np.array([0.0, -0.0, 1e308, -1e-310, 5e-324, np.pi, np.inf, -np.inf])
    mask = rng.random(k) < 0.15
    v[mask] = rng.choice(special, size=int(mask.sum()))
    return v


def test_general_shapes_are_rclpy_bytes(rng):
    """Any joint count, points with any subset of arrays empty, any lengths, odd strings, negative
    and odd stamps and durations."""
    for case in range(250):
        n = int(rng.integers(0, 9))
        names = [random_string(rng) for _ in range(n)]
        frame = random_string(rng, 20)
        points = [PointLayout(*[int(rng.integers(1, 9)) if rng.random() < 0.5 else 0 for _ in range(4)])
                  for _ in range(int(rng.integers(0, 8)))]
        enc = JointTrajectoryEncoder(names, points, frame)
        for _ in range(3):  # the same encoder again: nothing of the last message stays
            stamp = int(rng.integers(-2 ** 31, 2 ** 31)) * NS + int(rng.integers(0, NS))
            tfs = [int(rng.integers(-2 ** 31, 2 ** 31)) * NS + int(rng.integers(0, NS)) for _ in points]
            arrays = [random_values(rng, k) for p in points for k in p if k]
            data = enc.encode(stamp, tfs, arrays)
            check_against_references(data, rclpy_message(stamp, frame, names, points, arrays, tfs), enc.padding)


def test_one_time_from_start_for_all_points_and_integer_or_list_inputs(rng):
    points = controller_state_layout(3)
    enc = JointTrajectoryEncoder(["a", "b", "c"], points)
    arrays = [list(range(3)) if i % 2 else rng.normal(size=3) for i in range(len(enc.fields))]
    data = enc.encode(-1, 7 * NS + 5, arrays)
    check_against_references(data, rclpy_message(-1, "", ["a", "b", "c"], points, arrays, [7 * NS + 5] * 6),
                             enc.padding)


def test_index_reads_every_array_at_those_positions(rng):
    order = [4, 0, 5, 2]
    enc = JointTrajectoryEncoder(["w", "x", "y", "z"], [PointLayout(4, 4), PointLayout(effort=4)], index=order,
                                 source_size=6)
    arrays = [rng.normal(size=6) for _ in range(3)]
    data = enc.encode(3, 0, arrays)
    m = rclpy_message(3, "", "wxyz", enc.points, [a[order] for a in arrays], [0, 0])
    check_against_references(data, m, enc.padding)


def controller_like(order, state_encoder=None):
    return SimpleNamespace(order=order, joints=[JOINT_NAMES[i] for i in order], state_encoder=state_encoder)


@pytest.mark.parametrize("order", [list(range(6)), [5, 3, 1, 0, 2, 4]])
def test_the_controller_state_bytes_are_its_message(rng, order):
    """Controller._state_bytes (the preallocated path) against Controller._state_msg (the rclpy
    message, the reference path): the same message, the same point order, errors, durations and
    joint order, for the arrays the controller hands them."""
    from exo_control.controller_node import Controller

    enc = JointTrajectoryEncoder([JOINT_NAMES[i] for i in order], controller_state_layout(6), index=order)
    ctrl = controller_like(order, enc)
    for k in range(60):
        ns = int(rng.integers(0, 2 ** 31 * NS)) if k else 0
        t = float(rng.choice([0.0, -1e-3, rng.uniform(0, 100), 1e-10, 2.5e-10, 3.7]))  # negative: 0
        desired = (rng.normal(size=6), rng.normal(size=6), rng.normal(size=6) if k % 3 else np.zeros(6))
        qa, qda, tau, ff, fb = (rng.normal(size=6) for _ in range(5))
        m = Controller._state_msg(ctrl, time_msg(ns), t, desired, qa, qda, tau, (ff, fb))
        data = Controller._state_bytes(ctrl, ns, t, desired, qa, qda, tau, (ff, fb))
        check_against_references(data, m, enc.padding)
        got = deserialize_message(data, JointTrajectory)
        np.testing.assert_array_equal(got.points[2].positions, (desired[0] - qa)[order])  # error = desired - measured
        assert got.points[0].time_from_start == m.points[5].time_from_start


def test_nan_goes_through_bit_for_bit():
    """(A message with a NaN is never equal to itself, so bytes only.)"""
    enc = JointTrajectoryEncoder(["a", "b"], [PointLayout(2, 0, 2)])
    nan = np.array([np.nan, -np.nan])
    arrays = [nan, np.array([1.0, np.nan])]
    data = enc.encode(5, 6, arrays)
    m = rclpy_message(5, "", "ab", enc.points, arrays, [6])
    assert with_padding(serialize_message(m)[:len(data)], enc.padding, 0) == data == rosbags_bytes(m)
    got = deserialize_message(data, JointTrajectory).points[0]
    assert np.asarray(got.positions).tobytes() == nan.tobytes()


def test_buffer_reuse_never_leaks_into_returned_bytes():
    enc = JointTrajectoryEncoder(["a"], [PointLayout(1)])
    first = enc.encode(1, 2, [[1.0]])
    enc.encode(3, 4, [[2.0]])
    m = deserialize_message(first, JointTrajectory)
    assert (m.header.stamp.nanosec, m.points[0].time_from_start.nanosec, list(m.points[0].positions)) == (1, 2, [1.0])


def test_bad_inputs_are_wire_errors():
    enc = JointTrajectoryEncoder(["a", "b"], [PointLayout(2), PointLayout(effort=2)])
    with pytest.raises(WireError, match=r"expected 2 arrays \(one per non-empty field\), got 1"):
        enc.encode(0, 0, [[1.0, 2.0]])
    with pytest.raises(WireError, match=r"points\[1\]\.effort: expected 2 values, got 3"):
        enc.encode(0, 0, [[1.0, 2.0], [1.0, 2.0, 3.0]])
    with pytest.raises(WireError, match=r"values: expected 1-D arrays of numbers, got \[\(2,\), \(2, 1\)\]"):
        enc.encode(0, 0, [[1.0, 2.0], [[1.0], [2.0]]])
    with pytest.raises(WireError, match="values: expected 1-D arrays of numbers"):
        enc.encode(0, 0, [[1.0, 2.0], ["a", "b"]])
    with pytest.raises(WireError, match="time_from_start_ns: expected one per point \\(2\\), got 1"):
        enc.encode(0, [0], [[1.0, 2.0], [1.0, 2.0]])
    with pytest.raises(WireError, match="seconds fit int32"):
        enc.encode(2 ** 31 * NS, 0, [[1.0, 2.0], [1.0, 2.0]])
    with pytest.raises(WireError, match="seconds fit int32"):
        enc.encode(0, 2 ** 31 * NS, [[1.0, 2.0], [1.0, 2.0]])
    with pytest.raises(WireError, match="seconds fit int32"):
        enc.encode(0, [0, -2 ** 31 * NS - 1], [[1.0, 2.0], [1.0, 2.0]])
    with pytest.raises(WireError, match=r"index: expected positions in \[0, 2\), got \[0, 2\]"):
        JointTrajectoryEncoder(["a", "b"], [PointLayout(2)], index=[0, 2])
    with pytest.raises(WireError, match="expected 2 values .one per index. in every non-empty array, got 3 in "
                                        "point 0's velocities"):
        JointTrajectoryEncoder(["a", "b"], [PointLayout(2, 3)], index=[1, 0])
    with pytest.raises(WireError, match=r"points\[0\]: expected non-negative integer counts, got \(-1, 0, 0, 0\)"):
        JointTrajectoryEncoder(["a"], [PointLayout(-1)])
