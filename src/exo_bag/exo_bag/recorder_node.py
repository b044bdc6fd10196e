"""Recorder node: writes the run's topics into a rosbag2-compatible MCAP bag, losing nothing.

Raw (serialized) subscriptions, so messages go to disk as the CDR bytes that crossed the wire:
a bag directory with ``metadata.yaml`` (rosbag2 version 9, storage ``mcap``) and
``<name>_0.mcap`` (profile ``ros2``, ``ros2msg`` schemas with full definitions, ``cdr``
messages, each channel's ``offered_qos_profiles``; chunked, zstd-compressed). The run's
settings (the ``settings_json`` parameter) are stored in the bag (MCAP metadata record
``exo_run`` and ``custom_data`` of metadata.yaml); the gait player's ``desired_stream`` event
(source, cycle duration, harmonics, phase-0 time of the desired stream) is copied into the
metadata record ``exo_recording`` at the end.

Losing nothing:

- every recorded topic is subscribed reliable and KEEP_ALL, and taken in batches
  (:mod:`exo_bag.take`), thousands of messages per second on a busy machine;
- the recorder acknowledges on ``/recorder/progress`` (sensor_msgs/TimeReference) the stamp of
  the newest ``/joint_states`` it has written, every ``progress_every_n`` states and every 20 ms
  (:class:`exo_bag.acks.AckPolicy`):
  the lock-step plant never runs more than its ``record_window_steps`` ahead of it, so however
  slow (or paused) the recorder is, the publishers' queues cannot overflow;
- what each topic received and lost (from the publishers' sequence numbers: real-time runs can
  lose messages by nature) is written at the end into the bag (MCAP metadata ``exo_recording``,
  ``custom_data.recording_json`` of metadata.yaml, and a ``recording`` event on
  ``/exo_sim/events`` inside the bag), and printed;
- it announces on ``/recorder/ready`` (latched) once its own readers have matched the
  publishers it must hear (``wait_for_publishers``, and every one it has discovered): the plant
  and the gait player wait for it (``wait_for_recorder``) before their first message, as a
  writer's match does not mean the reader has matched (:mod:`exo_bag.ready`);
- on SIGINT / SIGTERM it takes what is still queued (up to ``drain_timeout_s``), then finishes
  the file; after a SIGKILL everything written more than ``flush_period_s`` earlier is on disk
  and ``exo-analyze`` (or :func:`exo_bag.recovery.recover_bag`) reads it back.

Log time = receive time (wall clock, as ``ros2 bag record``); the analysis aligns streams by
their header stamps. Parameters: :data:`exo_bag.recorder_params.RECORDER`
(``config/recorder.yaml``).
"""

from __future__ import annotations

import importlib
import json
import os
import struct
import sys
import time
from datetime import datetime
from pathlib import Path

from rclpy.node import Node
from sensor_msgs.msg import TimeReference
from std_msgs.msg import String

from exo_dynamics.errors import ParameterError
from exo_ros_common.interfaces import (EVENTS, EVENTS_QOS, PROGRESS, PROGRESS_QOS, READY_QOS, RECORD_LATCHED_QOS,
                                       RECORD_QOS, RECORDER_READY, STATE, STREAM_QOS)
from exo_ros_common.messages import time_msg
from exo_ros_common.topics import is_commands_topic
from exo_ros_common.node_main import declare_all, run
from exo_ros_common.params import parse_topic_counts

from .acks import AckPolicy
from .ready import Readiness, unknown_topics
from .recorder_params import RECORDER
from .take import BatchTaker
from .writer import BagWriter

PARAMETER_EVENTS = "/parameter_events"
#: Topics whose publishers keep history for late joiners: their offered QoS (the rest: STREAM_QOS).
_LATCHED = {EVENTS: EVENTS_QOS}
#: Events copied into the bag's metadata (``exo_recording``) as well: what describes the run.
_DESCRIBING_EVENTS = ("desired_stream",)
#: Longest time between two acknowledgements while states arrive, s.
PROGRESS_PERIOD_S = 0.02
#: How long a batch wait blocks when nothing arrives, s (the stop flag is seen this often).
TAKE_TIMEOUT_S = 0.05
#: Shortest time between two batches, s: what arrives meanwhile is taken in one wait-set pass.
#: Taking as soon as a message arrives woke the recorder once or twice per lock-step step, and
#: each wake-up with its wait set cost more than the messages it took (docs/step_costs.md), on
#: cores the plant and the controller need. Far below every deadline the recorder has: the
#: plant's record window (200 steps), the 20 ms acknowledgements, the stop's drain.
BATCH_PERIOD_S = 0.01


def subscription_order(entries: list[str]) -> list[str]:
    """The recorded ``topic=type`` entries in the order they are subscribed: the parameter events
    first, then the rest as configured, but the topics the nodes' start gates wait on last: a
    controller's commands, then the states.

    Why: the recorder's readers are volatile, so a message reaches the bag only if its publisher
    has already discovered the reader when it publishes. Discovery announces a participant's
    readers in the order they were created, reliably and in order, so a node that has matched a
    later reader of the recorder has matched every earlier one too. The nodes wait for exactly
    that before their first message: the controller for the recorder on its commands
    (``wait_command_subscribers``), the plant on the states (``wait_for_topics``). With those
    readers created last, the controller's parameter events, controller state and law state (the
    adaptive estimate's first message after a switch was lost once under load, with the
    law-state reader created after the commands') and the plant's clock are matched by then.
    """
    def rank(entry: str) -> int:
        topic = entry.partition("=")[0]
        if topic == PARAMETER_EVENTS:
            return 0
        if is_commands_topic(topic):
            return 2
        return 3 if topic == STATE else 1

    return sorted(entries, key=rank)  # stable: as configured within a rank


def _record_qos(topic: str):
    """The QoS of the recorder's reader of ``topic``: history for late joiners where the
    publishers keep it (:data:`_LATCHED`), else volatile; every message, reliably."""
    return RECORD_LATCHED_QOS if topic in _LATCHED else RECORD_QOS


def message_class(type_name: str):
    """The Python class of ``pkg/msg/Type``."""
    pkg, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def header_stamp_ns(cdr: bytes) -> int:
    """The header stamp of a serialized message that starts with a std_msgs/Header (JointState):
    after the 4-byte encapsulation, int32 sec and uint32 nanosec (little or big endian)."""
    endian = "<" if cdr[1] == 1 else ">"
    sec, nsec = struct.unpack_from(endian + "iI", cdr, 4)
    return sec * 1_000_000_000 + nsec


class Recorder(Node):
    """Records the configured topics until shutdown."""

    PARAMETERS = RECORDER

    def __init__(self, **kwargs):
        super().__init__(RECORDER.node, **kwargs)
        p = declare_all(self, RECORDER)
        if p["nice"]:
            os.nice(int(p["nice"]))
        bag_dir = p["bag_dir"] or str(Path("bags") / datetime.now().strftime("rosbag2_%Y_%m_%d-%H_%M_%S"))
        settings = p["settings_json"]
        self.progress_every = p["progress_every_n"]
        self.drain_timeout = p["drain_timeout_s"]
        entries = subscription_order(p["topics"])
        self.recorded = [(e.partition("=")[0], e.partition("=")[2]) for e in entries]
        expected = dict(parse_topic_counts(p["wait_for_publishers"], allow_empty=True))
        unknown = unknown_topics(expected, [t for t, _ in self.recorded])
        if unknown:
            raise ParameterError(f"wait_for_publishers: expected topics of 'topics' (the recorded ones), "
                                 f"got {unknown}")
        from exo_ros_common import stop

        stop.set_grace(self.drain_timeout + 10.0)  # finishing a large bag takes a while
        # flattened for metadata.yaml readers, and verbatim (typed) for exo-analyze
        self.writer = BagWriter(bag_dir, compression=p["compression"], flush_period_s=p["flush_period_s"],
                                settings={**json.loads(settings), "settings_json": settings})
        self.bag_dir = bag_dir
        self.readiness = Readiness(expected, time.monotonic())  # exo_bag.ready
        self.taker = BatchTaker(self)
        self.channels: list[int] = []
        self.state_index = None
        for topic, type_name in self.recorded:
            offered = _LATCHED.get(topic, STREAM_QOS)
            self.channels.append(self.writer.add_topic(topic, type_name, [offered]))
            index = self.taker.subscribe(topic, message_class(type_name), _record_qos(topic))
            if topic == STATE:
                self.state_index = index
        self.events_index = next((i for i, e in enumerate(entries) if e.partition("=")[0] == EVENTS), None)
        self.events_channel = None if self.events_index is None else self.channels[self.events_index]
        self.described: dict[str, dict] = {}
        self.progress_pub = self.create_publisher(TimeReference, PROGRESS, PROGRESS_QOS)
        self.ready_pub = self.create_publisher(TimeReference, RECORDER_READY, READY_QOS)
        self.acks = AckPolicy(self.progress_every, PROGRESS_PERIOD_S, time.monotonic())  # exo_bag.acks
        self.next_batch = 0.0
        self.get_logger().info(f"recording {len(self.channels)} topics to {bag_dir}")

    # ------------------------------------------------------------------ the loop
    def record(self, timeout_s: float) -> int:
        """Take and write what has arrived (waiting up to ``timeout_s``); return the count."""
        batch = self.taker.take(timeout_s)
        now_ns = time.time_ns()
        for index, data, received_ns in batch:
            self.writer.write(self.channels[index], data, received_ns or now_ns)
            if index == self.state_index:
                try:
                    stamp = header_stamp_ns(data)
                except (struct.error, IndexError):
                    stamp = None
                self.acks.written(stamp)
            elif index == self.events_index:
                self._note_event(data)
        if not self.readiness.ready:
            self._check_ready()
        self._acknowledge()
        return len(batch)

    def _check_ready(self) -> None:
        """Announce on ``/recorder/ready`` once the readers have matched every publisher they must
        hear (:class:`exo_bag.ready.Readiness`); until then, say which once in a while."""
        from rclpy.qos import QoSCompatibility, qos_check_compatible

        discovered = []
        for topic, type_name in self.recorded:
            qos = _record_qos(topic)
            discovered.append(sum(1 for info in self.get_publishers_info_by_topic(topic)
                                  if info.topic_type == type_name and qos_check_compatible(info.qos_profile, qos)[0]
                                  is not QoSCompatibility.ERROR))
        if self.readiness.check(time.monotonic(), self.taker.topics, self.taker.publisher_counts(), discovered):
            msg = TimeReference(source=str(self.bag_dir))
            msg.header.stamp = msg.time_ref = time_msg(time.time_ns())
            self.ready_pub.publish(msg)
            self.get_logger().info(f"ready: every publisher matched, {self.readiness.ready_after_s:.3f} s "
                                   f"after the start")
        else:
            self.get_logger().info(f"waiting for publishers: {', '.join(map(str, self.readiness.waiting))}",
                                   throttle_duration_sec=5.0)

    def _note_event(self, data: bytes) -> None:
        """Keep the events that describe the run (the desired stream's) for the bag's metadata."""
        from rclpy.serialization import deserialize_message

        try:
            event = json.loads(deserialize_message(data, String).data)
        except Exception:  # noqa: BLE001 - a malformed event is recorded as it came, not described
            return
        if isinstance(event, dict) and event.get("event") in _DESCRIBING_EVENTS:
            self.described[event["event"]] = event

    def _acknowledge(self, force: bool = False) -> None:
        """Publish the acknowledgement the policy says is due (:class:`exo_bag.acks.AckPolicy`)."""
        stamp = self.acks.due(time.monotonic(), force)
        if stamp is not None:
            msg = TimeReference(source=str(self.bag_dir))
            msg.header.stamp = time_msg(time.time_ns())
            msg.time_ref = time_msg(stamp)
            self.progress_pub.publish(msg)

    def spin(self, executor) -> None:
        """One iteration of the node's loop (exo_ros_common.node_main.run): record, then serve
        the node's own entities (parameters, publishers). Batches are at least ``BATCH_PERIOD_S``
        apart."""
        wait = self.next_batch - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        self.record(TAKE_TIMEOUT_S)
        self.next_batch = time.monotonic() + BATCH_PERIOD_S
        executor.spin_once(timeout_sec=0)

    # ------------------------------------------------------------------ the end
    def close(self) -> None:
        """Take what is still queued, then finish the bag with what was received and lost."""
        if self.writer.closed:
            return
        deadline = time.monotonic() + self.drain_timeout
        quiet = 0
        while time.monotonic() < deadline and quiet < 3:
            quiet = quiet + 1 if self.record(0.02) == 0 else 0
        losses = self.taker.losses()
        lost = {t: c["lost"] for t, c in losses.items() if c["lost"]}
        summary = {"event": "recording", "t_s": 0.0, "bag": str(self.bag_dir), "topics": losses,
                   "lost_total": sum(lost.values()), "ready_after_s": self.readiness.ready_after_s}
        if self.events_channel is not None:  # into the bag's own event stream, for exo-analyze
            from rclpy.serialization import serialize_message

            self.writer.write(self.events_channel, serialize_message(String(data=json.dumps(summary))),
                              time.time_ns())
        self.writer.close(final_metadata={"topics": losses, "lost_total": summary["lost_total"],
                                          "ready_after_s": summary["ready_after_s"], **self.described})
        self.taker.destroy()
        received = {t: c["received"] for t, c in losses.items()}
        # stderr, not the ROS logger: the context may already be shut down
        print(f"[recorder] bag closed: {self.bag_dir} received {received}; "
              f"lost {lost if lost else 'nothing'}", file=sys.stderr, flush=True)


def main(args=None) -> int:
    return run(Recorder, args)


if __name__ == "__main__":
    raise SystemExit(main())
