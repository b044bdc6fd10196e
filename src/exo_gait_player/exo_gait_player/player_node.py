"""Gait player node: publishes the desired joint trajectory, cycle after cycle.

- ``/desired_joint_states`` (sensor_msgs/JointState) at ``rate_hz`` on the node's clock
  (simulated time by default): joint names, position (rad) and velocity (rad/s) in model units,
  stamped with the sample's time. Each sample goes out ``lookahead_s`` before its stamp (the
  controller interpolates between the samples around a state's time, so it needs the one after
  it). Samples are scheduled by elapsed clock time: a clock jump of several periods publishes
  every sample it skipped, so the stream has no gaps.
- ``/exo_sim/events``: once, when the run starts, a ``desired_stream`` event describing the
  stream (source, cycle duration, harmonics, phase-0 time, samples: see
  :mod:`exo_gait_player.stream`).

The run starts once every ``wait_for_topics`` entry has its subscribers (so the first samples
reach the recorder, the controller and the plant) and, with ``wait_for_recorder``, the recorder
has said its readers matched every publisher (:mod:`exo_ros_common.recorder_gate`): in simulated time phase 0 is
``start_time_s`` and the first ``lookahead_s`` of samples go out at once; on the wall clock phase
0 is then + ``realtime_lead_s``. Parameters: :data:`exo_gait_player.player_params.PLAYER`
(``config/gait_player.yaml``).
"""

from __future__ import annotations

import json
import time

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from exo_dynamics.joints import JOINT_NAMES
from exo_ros_common.interfaces import CLOCK, CLOCK_QOS, DESIRED, EVENTS, EVENTS_QOS, STREAM_QOS
from exo_ros_common.node_main import declare_all, run
from exo_ros_common.params import parse_topic_counts
from exo_ros_common.recorder_gate import RecorderGate
from exo_ros_common.wire import JointStateEncoder

from .player_params import PLAYER
from .stream import DesiredStream, played_reference, sample_count


class GaitPlayer(Node):
    """Publishes the samples of the reference ``lookahead_s`` ahead of their time."""

    PARAMETERS = PLAYER

    def __init__(self, **kwargs):
        super().__init__(PLAYER.node, **kwargs)
        p = declare_all(self, PLAYER)
        path, speed, start = p["reference_file"], p["speed_m_s"], p["start_time_s"]
        self.cycles = p["cycles"]
        self.rate_hz = p["rate_hz"]
        self.lookahead_ns = int(round(p["lookahead_s"] * 1e9))
        self.lead = p["realtime_lead_s"]
        self.reference = played_reference(path, speed)
        self.description = dict(source=self.reference.source, n_harmonics=self.reference.n_harmonics,
                                reference_file=path, speed_m_s=None if path else speed)
        self.wall = not self.get_parameter("use_sim_time").value
        self.wait_for = parse_topic_counts(p["wait_for_topics"], allow_empty=True)
        self.recorder_gate = RecorderGate(self, p["wait_for_recorder"])  # exo_ros_common.recorder_gate
        self.epoch_ns: int | None = None
        if not (start <= 0 and self.wall):  # a given phase 0 (simulated time: 0 is the clock's start)
            if self.wall and start < time.time():
                self.get_logger().warning(
                    f"phase 0 (start_time_s {start:.3f}) was {time.time() - start:.2f} s ago: the samples "
                    f"since then go out at once")
            self.epoch_ns = int(round(start * 1e9))
        self.dt_ns = int(round(1e9 / self.rate_hz))
        self.n_samples = sample_count(self.cycles * self.reference.period, self.dt_ns)
        self.next_k = 0
        self.started = False
        self.encoder = JointStateEncoder(JOINT_NAMES)
        self.pub = self.create_publisher(JointState, DESIRED, STREAM_QOS)
        self.event_pub = self.create_publisher(String, EVENTS, EVENTS_QOS)
        self.timer = self.create_timer(1.0 / self.rate_hz, self.on_timer)
        # simulated time: the newest /clock as received reliably. rclpy's time source takes /clock
        # best effort (depth 1); a lost last /clock left the node clock behind the plant's, its
        # samples unpublished, and the lock-step loop waiting (plant -> controller -> samples ->
        # clock) until the plant's live-controller bound (seen under load)
        self.clock_ns = 0
        if not self.wall:
            self.create_subscription(ClockMsg, CLOCK, self.on_clock, CLOCK_QOS)
        self.get_logger().info(
            f"playing {self.cycles} cycle(s) of {self.reference.period:.3f} s at {self.rate_hz:g} Hz "
            f"({self.n_samples} samples, {self.lookahead_ns * 1e-9:g} s ahead) from {self.reference.source[:60]!r}")
        # the run starts once the subscribers are there
        self.ready_timer = self.create_timer(0.02, self.on_ready_check,  # wall time: before any /clock
                                             clock=Clock(clock_type=ClockType.STEADY_TIME))
        from exo_ros_common import realtime  # the process measures (real time; a realtime event says which)

        settings = realtime.settings_of(p)
        if settings is not None:
            report, _ = realtime.apply_once(settings, self.get_name())
            self.event_pub.publish(String(data=json.dumps({"event": "realtime", "node": self.get_name(),
                                                           **report.to_dict()})))
            if report.message():
                self.get_logger().warning(report.message())

    @property
    def stream(self) -> DesiredStream:
        return DesiredStream(epoch_ns=self.epoch_ns, rate_hz=float(self.rate_hz), cycles=int(self.cycles),
                             period_s=float(self.reference.period), n_samples=self.n_samples,
                             lookahead_s=self.lookahead_ns * 1e-9, **self.description)

    def _count(self, topic: str) -> int:
        """Subscriptions matched to the player's own publisher of ``topic`` (what delivery needs),
        else the graph's count of subscribers."""
        own = {DESIRED: self.pub, EVENTS: self.event_pub}
        return own[topic].get_subscription_count() if topic in own else self.count_subscribers(topic)

    def on_ready_check(self) -> None:
        missing = [f"{t}={c}" for t, c in self.wait_for if self._count(t) < c]
        if self.recorder_gate.missing:  # wait_for_recorder: the recorder's readers matched everyone
            missing.append(self.recorder_gate.missing)
        if missing:
            self.get_logger().info(f"waiting for subscribers before the run: {missing}",
                                   throttle_duration_sec=5.0)
            return
        self.destroy_timer(self.ready_timer)
        if self.epoch_ns is None:  # wall clock: phase 0 = now + realtime_lead_s
            self.epoch_ns = time.time_ns() + int(round(self.lead * 1e9))
            self.get_logger().info(f"subscribers ready; phase 0 in {self.lead:g} s")
        self.event_pub.publish(String(data=json.dumps(self.stream.to_event())))
        self.started = True
        self.on_timer()  # in simulated time, before the first /clock: the first look-ahead of samples

    def on_clock(self, msg: ClockMsg) -> None:
        """Simulated time: a /clock message (reliable), then the samples due by it."""
        self.clock_ns = max(self.clock_ns, msg.clock.sec * 1_000_000_000 + msg.clock.nanosec)
        self.on_timer()

    def on_timer(self) -> None:
        if not self.started:
            return
        now_ns = self.get_clock().now().nanoseconds
        if not self.wall:
            now_ns = max(now_ns, self.clock_ns)
        horizon = now_ns + self.lookahead_ns
        while self.next_k < self.n_samples and self.epoch_ns + self.next_k * self.dt_ns <= horizon:
            k = self.next_k
            q, qd, _ = self.reference.evaluate(k * self.dt_ns * 1e-9)
            self.pub.publish(self.encoder.encode(self.epoch_ns + k * self.dt_ns, q, qd))
            self.next_k += 1


def main(args=None) -> int:
    return run(GaitPlayer, args)


if __name__ == "__main__":
    raise SystemExit(main())
