"""Round trip: rclpy-serialised messages -> BagWriter -> our reader, mcap_ros2 and rosbags.

rclpy is used only for serialize_message / deserialize_message (no DDS graph); test/conftest.py
sets the ROS environment of this machine before it is imported.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from rclpy.serialization import deserialize_message as deserialize
from rclpy.serialization import serialize_message as serialize
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from exo_bag import reader as bag_read
from exo_bag.writer import (DEFAULT_OFFERED_QOS, LIBRARY, RUN_METADATA_NAME, BagClosedError,
                         BagError, BagWriter, MessageDefinitionNotFoundError, flatten_settings,
                         message_definition, qos_profile_dict, type_description_hash)
from exo_dynamics.errors import ParameterError

NAMES = ["trunk", "l_hip", "l_knee", "l_ankle", "r_hip", "r_knee", "r_ankle", "pelvis_x",
         "pelvis_y"]
SETTINGS = {"controller": {"kind": "pd", "kp": 5.0, "gains": [1, 2]}, "subject": "M01",
            "sim": {"dt": 0.001, "lockstep": True}}
N = 400


def _stamp(t_ns: int):
    return t_ns // 1_000_000_000, t_ns % 1_000_000_000


def make_messages(seed: int = 7, n: int = N):
    """(JointState, Float64MultiArray, Clock) lists with seeded random values and times."""
    rng = np.random.default_rng(seed)
    t0 = 1_700_000_000_000_000_000
    js, cmd, clk = [], [], []
    for i in range(n):
        t = t0 + i * 1_000_000 + int(rng.integers(0, 1000))
        m = JointState()
        m.header.stamp.sec, m.header.stamp.nanosec = _stamp(t)
        m.header.frame_id = "base"
        m.name = list(NAMES)
        m.position = rng.normal(size=9).tolist()
        m.velocity = (rng.normal(size=9) * 10).tolist()
        m.effort = (rng.normal(size=9) * 100).tolist()
        js.append((t, m))
        f = Float64MultiArray()
        f.data = rng.normal(size=6).tolist()
        cmd.append((t + 10, f))
        c = Clock()
        c.clock.sec, c.clock.nanosec = _stamp(t - 5)
        clk.append((t + 20, c))
    return js, cmd, clk


def write_bag(bag_dir: Path, js, cmd, clk, **kwargs) -> None:
    with BagWriter(bag_dir, settings=SETTINGS, **kwargs) as w:
        cj = w.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        cc = w.add_topic("/exo/command", "std_msgs/msg/Float64MultiArray")
        ck = w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        for (tj, mj), (tc, mc), (tk, mk) in zip(js, cmd, clk):
            w.write(cj, serialize(mj), tj)
            w.write(cc, serialize(mc), tc, publish_time_ns=tc - 3)
            w.write(ck, serialize(mk), tk)


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    js, cmd, clk = make_messages()
    bag_dir = tmp_path_factory.mktemp("bags") / "run1"
    write_bag(bag_dir, js, cmd, clk, chunk_size=16 * 1024)
    return bag_dir, js, cmd, clk


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def test_our_reader_equals_originals(bag):
    bag_dir, js, cmd, clk = bag
    data = bag_read.read_bag(bag_dir)
    assert data.summary.complete and data.summary.problems == ()
    j = data["/joint_states"]
    assert isinstance(j, bag_read.JointStateData)
    assert j.count == N and j.names == tuple(NAMES) and j.frame_id == "base"
    np.testing.assert_array_equal(j.log_time_ns, [t for t, _ in js])
    np.testing.assert_array_equal(j.publish_time_ns, [t for t, _ in js])
    np.testing.assert_array_equal(j.stamp_ns, [_ns(m.header.stamp) for _, m in js])
    for field in ("position", "velocity", "effort"):
        expected = np.array([getattr(m, field) for _, m in js])
        assert getattr(j, field).shape == (N, 9)
        np.testing.assert_array_equal(getattr(j, field), expected)
    c = data["/exo/command"]
    assert c.data.shape == (N, 6) and c.layout.dims == () and c.layout.data_offset == 0
    np.testing.assert_array_equal(c.data, np.array([m.data for _, m in cmd]))
    np.testing.assert_array_equal(c.publish_time_ns, [t - 3 for t, _ in cmd])
    k = data["/clock"]
    np.testing.assert_array_equal(k.clock_ns, [_ns(m.clock) for _, m in clk])
    np.testing.assert_array_equal(k.log_time_ns, [t for t, _ in clk])


def test_topic_filter_and_summary(bag):
    bag_dir, *_ = bag
    topics = bag_read.read_bag(bag_dir, ["/clock"]).topics
    assert list(topics) == ["/clock"]
    s = bag_read.summarize_bag(bag_dir)
    assert s.message_count == 3 * N and s.complete and not s.truncated
    assert {t: s.topics[t].message_count for t in s.topics} == {
        "/joint_states": N, "/exo/command": N, "/clock": N}
    assert s.settings == flatten_settings(SETTINGS)
    assert s.library == LIBRARY and s.profile == "ros2"


def test_mcap_ros2_reads_the_same_messages(bag):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    bag_dir, js, cmd, clk = bag
    by_topic: dict[str, list] = {"/joint_states": [], "/exo/command": [], "/clock": []}
    with open(bag_dir / "run1_0.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages():
            by_topic[channel.topic].append((message, decoded))
    assert [len(v) for v in by_topic.values()] == [N, N, N]
    for (message, d), (t, m) in zip(by_topic["/joint_states"], js):
        assert message.log_time == t
        assert _ns(d.header.stamp) == _ns(m.header.stamp) and d.header.frame_id == "base"
        assert list(d.name) == NAMES
        assert list(d.position) == list(m.position) and list(d.effort) == list(m.effort)
        assert list(d.velocity) == list(m.velocity)
        # the raw bytes also deserialise with rclpy to the original message
        assert deserialize(message.data, JointState) == m
    for (message, d), (t, m) in zip(by_topic["/exo/command"], cmd):
        assert list(d.data) == list(m.data) and message.publish_time == t - 3
    for (message, d), (t, m) in zip(by_topic["/clock"], clk):
        assert _ns(d.clock) == _ns(m.clock)


def test_rosbags_reads_bag_dir_and_checks_type_hashes(bag):
    from rosbags.highlevel import AnyReader

    bag_dir, js, cmd, clk = bag
    with AnyReader([bag_dir]) as reader:  # verifies RIHS01 hashes against our schemas
        assert sorted(c.msgtype for c in reader.connections) == sorted(
            ["sensor_msgs/msg/JointState", "std_msgs/msg/Float64MultiArray",
             "rosgraph_msgs/msg/Clock"])
        got: dict[str, list] = {}
        for conn, t, raw in reader.messages():
            got.setdefault(conn.topic, []).append((t, reader.deserialize(raw, conn.msgtype)))
    assert [len(got[t]) for t in ("/joint_states", "/exo/command", "/clock")] == [N, N, N]
    for (t, d), (t0, m) in zip(got["/joint_states"], js):
        assert t == t0 and list(d.name) == NAMES
        np.testing.assert_array_equal(d.position, m.position)
        np.testing.assert_array_equal(d.velocity, m.velocity)
        np.testing.assert_array_equal(d.effort, m.effort)
    for (t, d), (t0, m) in zip(got["/exo/command"], cmd):
        np.testing.assert_array_equal(d.data, m.data)


def test_metadata_yaml_fields(bag):
    bag_dir, js, cmd, clk = bag
    doc = yaml.safe_load((bag_dir / "metadata.yaml").read_text())
    info = doc["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    times = [t for t, _ in js] + [t for t, _ in cmd] + [t for t, _ in clk]
    assert info["starting_time"]["nanoseconds_since_epoch"] == min(times)
    assert info["duration"]["nanoseconds"] == max(times) - min(times)
    assert info["message_count"] == 3 * N
    assert info["relative_file_paths"] == ["run1_0.mcap"]
    assert info["files"][0]["path"] == "run1_0.mcap" and info["files"][0]["message_count"] == 3 * N
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    assert info["custom_data"] == flatten_settings(SETTINGS)
    assert info["custom_data"]["controller.kp"] == "5.0"
    assert info["custom_data"]["sim.lockstep"] == "true"
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert set(topics) == {"/joint_states", "/exo/command", "/clock"}
    for name, type_name in (("/joint_states", "sensor_msgs/msg/JointState"),
                            ("/exo/command", "std_msgs/msg/Float64MultiArray"),
                            ("/clock", "rosgraph_msgs/msg/Clock")):
        tm = topics[name]["topic_metadata"]
        assert topics[name]["message_count"] == N
        assert tm["type"] == type_name and tm["serialization_format"] == "cdr"
        assert tm["offered_qos_profiles"] == [DEFAULT_OFFERED_QOS]
        assert tm["type_description_hash"] == type_description_hash(type_name)
        assert tm["type_description_hash"].startswith("RIHS01_")
    assert "&id" not in (bag_dir / "metadata.yaml").read_text()  # no YAML aliases


def test_mcap_records(bag):
    from mcap.reader import make_reader

    bag_dir, *_ = bag
    with open(bag_dir / "run1_0.mcap", "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert header.profile == "ros2" and "exo_bag" in header.library
    assert metadata[RUN_METADATA_NAME] == flatten_settings(SETTINGS)
    assert yaml.safe_load(metadata["rosbag2"]["serialized_metadata"])["message_count"] == 3 * N
    assert len(summary.chunk_indexes) > 1
    assert {ci.compression for ci in summary.chunk_indexes} == {"zstd"}
    schemas = {s.name: s for s in summary.schemas.values()}
    assert set(schemas) == {"sensor_msgs/msg/JointState", "std_msgs/msg/Float64MultiArray",
                            "rosgraph_msgs/msg/Clock"}
    for s in schemas.values():
        assert s.encoding == "ros2msg"
        assert s.data.decode() == message_definition(s.name)
    for ch in summary.channels.values():
        assert ch.message_encoding == "cdr"
        assert yaml.safe_load(ch.metadata["offered_qos_profiles"]) == [DEFAULT_OFFERED_QOS]
        assert ch.metadata["topic_type_hash"] == type_description_hash(
            summary.schemas[ch.schema_id].name)


def test_schema_text_has_the_ros2msg_layout():
    """The type's fields, then each nested type after a line of 80 '=' and 'MSG: pkg/Type'."""
    text = message_definition("sensor_msgs/msg/JointState")
    sep = "\n" + "=" * 80 + "\n"
    parts = text.split(sep)
    assert parts[0].rstrip("\n").endswith("float64[] effort")
    assert [p.split("\n", 1)[0] for p in parts[1:]] == ["MSG: std_msgs/Header",
                                                        "MSG: builtin_interfaces/Time"]
    text = message_definition("std_msgs/msg/Float64MultiArray")
    assert [p.split("\n", 1)[0] for p in text.split(sep)[1:]] == [
        "MSG: std_msgs/MultiArrayLayout", "MSG: std_msgs/MultiArrayDimension"]
    # the hash (from rosbags) equals rosidl's installed .json next to the .msg
    here = Path(__import__("sensor_msgs").__file__).resolve()
    path = next(p / "share/sensor_msgs/msg/JointState.json" for p in here.parents
                if (p / "share/sensor_msgs/msg/JointState.json").is_file())
    doc = json.loads(path.read_text())
    assert type_description_hash("sensor_msgs/msg/JointState") == doc["type_hashes"][0][
        "hash_string"]


def test_qos_from_rclpy_profile_and_custom_profiles(tmp_path):
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    q = qos_profile_dict(QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT))
    assert q["history"] == "keep_last" and q["depth"] == 5 and q["reliability"] == "best_effort"
    assert set(q["deadline"]) == {"sec", "nsec"}
    with BagWriter(tmp_path / "q") as w:
        w.add_topic("/a", "rosgraph_msgs/msg/Clock", [q, DEFAULT_OFFERED_QOS])
    info = yaml.safe_load((tmp_path / "q" / "metadata.yaml").read_text())
    tm = info["rosbag2_bagfile_information"]["topics_with_message_count"][0]["topic_metadata"]
    assert tm["offered_qos_profiles"] == [q, DEFAULT_OFFERED_QOS]
    from rosbags.highlevel import AnyReader
    with AnyReader([tmp_path / "q"]) as reader:
        assert [len(c.ext.offered_qos_profiles) for c in reader.connections] == [2]
    with pytest.raises(ParameterError, match="reliability"):
        qos_profile_dict({"reliability": "sometimes"})


def test_unknown_type_is_listed_and_skipped(tmp_path):
    with BagWriter(tmp_path / "u") as w:
        cs = w.add_topic("/chatter", "std_msgs/msg/String")
        ck = w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        w.write(cs, serialize(String(data="hello")), 5)
        c = Clock()
        c.clock.sec = 1
        w.write(ck, serialize(c), 6)
    data = bag_read.read_bag(tmp_path / "u")
    assert list(data.topics) == ["/clock"]
    assert data.summary.topics["/chatter"].message_count == 1
    assert not data.summary.topics["/chatter"].decodable
    assert [p.kind for p in data.summary.problems] == ["unknown_type"]
    assert "std_msgs/msg/String" in data.summary.problems[0].detail


def test_writer_errors(tmp_path):
    with pytest.raises(ParameterError, match="compression"):
        BagWriter(tmp_path / "a", compression="gzip")
    with pytest.raises(ParameterError, match="flush_period_s"):
        BagWriter(tmp_path / "a", flush_period_s=0)
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("x")
    with pytest.raises(BagError, match="empty directory"):
        BagWriter(tmp_path / "full")
    w = BagWriter(tmp_path / "b")
    ch = w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    with pytest.raises(ParameterError, match="channel id"):
        w.write(ch + 10, b"\x00\x01\x00\x00", 1)
    with pytest.raises(ParameterError, match="integer nanoseconds"):
        w.write(ch, b"\x00\x01\x00\x00" + bytes(8), 1.5)
    with pytest.raises(ParameterError, match="bytes"):
        w.write(ch, "text", 1)
    with pytest.raises(ParameterError, match="second add_topic"):
        w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    with pytest.raises(MessageDefinitionNotFoundError, match="NoSuchType"):
        w.add_topic("/x", "std_msgs/msg/NoSuchType")
    w.write(ch, b"\x00\x01\x00\x00" + bytes(8), 1)
    w.close()
    w.close()  # idempotent
    with pytest.raises(BagClosedError):
        w.write(ch, b"\x00\x01\x00\x00" + bytes(8), 2)
    data = bag_read.read_bag(tmp_path / "b")
    assert data.summary.complete and data["/clock"].count == 1


def test_lz4_and_uncompressed_bags(tmp_path):
    js, cmd, clk = make_messages(seed=3, n=50)
    for compression in ("lz4", "none"):
        write_bag(tmp_path / compression, js, cmd, clk, compression=compression,
                  chunk_size=2048)
        data = bag_read.read_bag(tmp_path / compression)
        assert data.summary.complete and data.summary.problems == ()
        np.testing.assert_array_equal(data["/joint_states"].position,
                                      [m.position for _, m in js])


def test_parameter_events_are_subscribed_first_and_the_gate_topics_last():
    """The recorder's subscription order (exo_bag.recorder_node.subscription_order): the
    volatile parameter events before every other topic, the rest as configured, but a
    controller's commands and then the states (the topics the nodes' start gates wait on) last."""
    from exo_bag.recorder_node import subscription_order
    from exo_ros_common.topics import is_commands_topic

    entries = ["/clock=rosgraph_msgs/msg/Clock", "/joint_states=sensor_msgs/msg/JointState",
               "/parameter_events=rcl_interfaces/msg/ParameterEvent", "/exo_sim/events=std_msgs/msg/String",
               "/exo_controller/commands=sensor_msgs/msg/JointState",
               "/exo_controller/law_state=sensor_msgs/msg/JointState",
               "/exo_controller/controller_state=trajectory_msgs/msg/JointTrajectory"]
    assert subscription_order(entries) == [entries[i] for i in (2, 0, 3, 5, 6, 4, 1)]
    assert subscription_order(entries[:2]) == entries[:2]
    assert [is_commands_topic(t) for t in ("/exo_controller/commands", "/mine/commands", "/commands",
                                           "/a/b/commands", "/exo_controller/commands_x")] == [
        True, True, False, False, False]
