"""Recorder node: writes the run's topics into a rosbag2-compatible MCAP bag.

Raw (serialized) subscriptions, so messages go to disk as the CDR bytes that crossed the wire:
a bag directory with ``metadata.yaml`` (rosbag2 version 9, storage ``mcap``) and
``<name>_0.mcap`` (profile ``ros2``, ``ros2msg`` schemas with full definitions, ``cdr``
messages, each channel's ``offered_qos_profiles``; chunked, zstd-compressed). The run's
settings (controller, gains, subject, seed, modes: the ``settings_json`` parameter) are stored
in the bag (MCAP metadata record ``exo_run`` and ``custom_data`` of metadata.yaml).

SIGINT / SIGTERM finish the file; after a SIGKILL everything written more than
``flush_period_s`` earlier is on disk and ``exo-analyze`` (or :func:`exo_bag.writer.recover_bag`)
reads it back. Log time = receive time (wall clock, as ``ros2 bag record``); the analysis aligns
streams by their header stamps. Parameters: config/recorder.yaml.
"""

from __future__ import annotations

import importlib
import json
import os
import sys
import time
from datetime import datetime
from pathlib import Path

from rclpy.node import Node

from exo_ros_common.interfaces import (CLOCK, DESIRED, EVENTS, EVENTS_QOS, LATCHED_QOS, REFERENCE,
                                       STATE, STREAM_QOS, commands_topic, controller_state_topic)
from exo_ros_common.node_main import declare, run

from .writer import BagWriter

#: The stack's topics and their types (recorded by default).
DEFAULT_TOPICS = {
    CLOCK: "rosgraph_msgs/msg/Clock",
    STATE: "sensor_msgs/msg/JointState",
    DESIRED: "sensor_msgs/msg/JointState",
    REFERENCE: "std_msgs/msg/String",
    commands_topic(): "std_msgs/msg/Float64MultiArray",
    controller_state_topic(): "trajectory_msgs/msg/JointTrajectory",
    EVENTS: "std_msgs/msg/String",
    "/parameter_events": "rcl_interfaces/msg/ParameterEvent",
}
#: Topics whose publishers keep history for late joiners (the rest: STREAM_QOS).
_QOS = {REFERENCE: LATCHED_QOS, EVENTS: EVENTS_QOS}


def message_class(type_name: str):
    """The Python class of ``pkg/msg/Type``."""
    pkg, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


class Recorder(Node):
    """Records the configured topics until shutdown."""

    def __init__(self, **kwargs):
        super().__init__("recorder", **kwargs)
        bag_dir = declare(self, "bag_dir", "", "bag directory to create; empty = "
                          "bags/rosbag2_<date>-<time>", read_only=True)
        topics = declare(self, "topics", [f"{t}={ty}" for t, ty in DEFAULT_TOPICS.items()],
                         "topic=pkg/msg/Type entries to record", read_only=True)
        settings = declare(self, "settings_json", "{}", "run settings to store in the bag (JSON)",
                           read_only=True)
        flush = declare(self, "flush_period_s", 0.5, "longest time a message stays only in memory, s",
                        read_only=True)
        compression = declare(self, "compression", "zstd", "zstd | lz4 | none", read_only=True)
        nice = declare(self, "nice", 10, "scheduling niceness added to this process: the recorder is not "
                       "latency-critical (deep queues), the control loop is", read_only=True)
        if nice:
            os.nice(int(nice))
        if not bag_dir:
            bag_dir = str(Path("bags") / datetime.now().strftime("rosbag2_%Y_%m_%d-%H_%M_%S"))
        try:
            run_settings = json.loads(settings)
        except json.JSONDecodeError as exc:
            raise ValueError(f"settings_json: expected a JSON object, got {exc}") from None
        # flattened for metadata.yaml readers, and verbatim (typed) for exo-analyze
        self.writer = BagWriter(bag_dir, compression=compression, flush_period_s=flush,
                                settings={**run_settings, "settings_json": settings})
        self.bag_dir = bag_dir
        self.counts: dict[str, int] = {}
        for entry in topics:
            topic, _, type_name = entry.partition("=")
            qos = _QOS.get(topic, STREAM_QOS)
            channel = self.writer.add_topic(topic, type_name, [qos])
            self.counts[topic] = 0
            self.create_subscription(message_class(type_name), topic,
                                     self._callback(topic, channel), qos, raw=True)
        self.get_logger().info(f"recording {len(topics)} topics to {bag_dir}")

    def _callback(self, topic: str, channel: int):
        def cb(data: bytes) -> None:
            self.writer.write(channel, data, time.time_ns())
            self.counts[topic] += 1
        return cb

    def close(self) -> None:
        """Finish the bag (called on shutdown by exo_ros_common.node_main.run)."""
        if not self.writer.closed:
            self.writer.close()
            # stderr, not the ROS logger: the context may already be shut down by a signal
            print(f"[recorder] bag closed: {self.bag_dir} {self.counts}", file=sys.stderr, flush=True)


def main(args=None) -> int:
    return run(Recorder, args)


if __name__ == "__main__":
    raise SystemExit(main())
