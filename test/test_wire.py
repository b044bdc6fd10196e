"""The hand-written JointState wire codec (exo_ros_common.wire) against rclpy's serialisation,
both ways, over seeded random messages (names, frame ids, empty and full arrays)."""

import struct

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from exo_ros_common.wire import JointStateDecoder, JointStateEncoder, WireError


def random_names(rng, n):
    alphabet = "abcdefghijklmnopqrstuvwxyz_"
    return [("".join(rng.choice(list(alphabet), size=int(rng.integers(1, 14))))) for _ in range(n)]


def random_case(rng):
    n = int(rng.integers(0, 11))
    names = random_names(rng, n)
    arrays = [rng.normal(size=n).tolist() if rng.random() < 0.7 else [] for _ in range(3)]
    frame = "".join(rng.choice(list("xyz_/"), size=int(rng.integers(0, 12))))
    stamp = int(rng.integers(0, 2 ** 40)) * 1000 + int(rng.integers(0, 1000))
    return stamp, names, arrays, frame


def test_encoded_bytes_are_what_rclpy_reads(rng):
    for _ in range(300):
        stamp, names, (p, v, e), frame = random_case(rng)
        data = JointStateEncoder(names).encode(stamp, p, v, e, frame)
        msg = deserialize_message(data, JointState)
        assert msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec == stamp
        assert msg.header.frame_id == frame and list(msg.name) == names
        assert list(msg.position) == p and list(msg.velocity) == v and list(msg.effort) == e


def test_rclpy_bytes_decode_exactly(rng):
    dec = JointStateDecoder()
    for _ in range(300):
        stamp, names, (p, v, e), frame = random_case(rng)
        msg = JointState(name=names, position=p, velocity=v, effort=e)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 10 ** 9)
        msg.header.frame_id = frame
        view = dec.decode(serialize_message(msg))
        assert (view.stamp_ns, view.frame_id, list(view.names)) == (stamp, frame, names)
        for got, want in zip((view.position, view.velocity, view.effort), (p, v, e)):
            np.testing.assert_array_equal(got, want)


def test_the_name_cache_follows_a_changing_stream():
    """Same names (cached), then other names of the same count, then another count."""
    dec = JointStateDecoder()
    enc_a, enc_b, enc_c = JointStateEncoder(["a", "b"]), JointStateEncoder(["b", "a"]), JointStateEncoder(["a"])
    for enc, frame in ((enc_a, ""), (enc_a, "safe_torque"), (enc_b, ""), (enc_c, "x"), (enc_a, "")):
        values = list(range(len(enc.names)))
        view = dec.decode(enc.encode(5, [float(x) for x in values], (), (), frame))
        assert view.names == enc.names and view.frame_id == frame
        np.testing.assert_array_equal(view.position, values)


def test_big_endian_is_read():
    # stamp 1 s + 2 ns, frame "f", names ["j"], position [1.5], no velocity, effort [-2.0]
    body = struct.pack(">iI", 1, 2) + struct.pack(">I", 2) + b"f\x00" + b"\x00\x00"
    body += struct.pack(">I", 1) + struct.pack(">I", 2) + b"j\x00" + b"\x00\x00"
    body += struct.pack(">I", 1) + struct.pack(">d", 1.5)   # the count at 28, the float at 32 (aligned)
    body += struct.pack(">I", 0) + struct.pack(">I", 1) + struct.pack(">d", -2.0)
    view = JointStateDecoder().decode(b"\x00\x00\x00\x00" + body)
    assert (view.stamp_ns, view.frame_id, view.names) == (1_000_000_002, "f", ("j",))
    assert view.position.tolist() == [1.5] and view.velocity.size == 0 and view.effort.tolist() == [-2.0]


@pytest.mark.parametrize("data", [b"", b"\x00\x01\x00\x00", b"garbage bytes that are not cdr at all",
                                  serialize_message(JointState(name=["a"], position=[1.0, 2.0]))[:-20]])
def test_garbage_is_a_wire_error(data):
    with pytest.raises(WireError, match="expected a serialized sensor_msgs/msg/JointState"):
        JointStateDecoder().decode(data)


def test_wrong_length_is_refused():
    with pytest.raises(WireError, match="expected 2 values"):
        JointStateEncoder(["a", "b"]).encode(0, [1.0])


def test_all_finite_is_isfinite_all(rng):
    """exo_dynamics.finite.all_finite (the loop's one-sum check) says what np.isfinite(a).all()
    of every array says: over seeded arrays with NaNs and infinities of both signs put in, finite
    values whose sum overflows, empty arrays and 2-D ones; and NameMap.pick_arrays refuses a
    non-finite value it picks."""
    from exo_dynamics.finite import all_finite
    from exo_ros_common.messages import MessageError, NameMap

    specials = (np.nan, np.inf, -np.inf, 1e308, -1e308, 0.0)
    for _ in range(500):
        arrays = []
        for _ in range(int(rng.integers(1, 4))):
            a = rng.normal(size=int(rng.integers(0, 10))) * 10.0 ** rng.integers(-3, 300)
            for i in range(a.size):
                if rng.random() < 0.1:
                    a[i] = specials[int(rng.integers(len(specials)))]
            arrays.append(a.reshape(-1, 1) if rng.random() < 0.2 else a)
        assert all_finite(*arrays) == all(bool(np.isfinite(a).all()) for a in arrays), arrays
    assert all_finite(np.array([1e308, 1e308]), np.zeros(0))
    assert not all_finite(np.array([np.inf, -np.inf]))
    names = NameMap(["b", "a"])
    q, v = names.pick_arrays(("a", "b", "c"), np.array([1.0, 2.0, np.nan]), np.array([3.0, 4.0, 5.0]))
    np.testing.assert_array_equal(q, [2.0, 1.0])
    np.testing.assert_array_equal(v, [4.0, 3.0])
    with pytest.raises(MessageError, match="JointState: expected finite positions and velocities"):
        names.pick_arrays(("a", "b"), np.array([1.0, 2.0]), np.array([np.inf, 4.0]))
