"""Gait player node: publishes the desired joint trajectory, cycle after cycle.

- ``/gait_reference`` (std_msgs/String, latched): the whole reference (Fourier series, period,
  source, processing settings) and its time origin, once. The controller and the plant evaluate
  q_d, qd_d, qdd_d from it exactly at any time: the torque loop runs at 1 kHz while the desired
  stream is 100 Hz, and computed torque keeps its exact acceleration.
- ``/desired_joint_states`` (sensor_msgs/JointState) at ``rate_hz`` on the node's clock
  (simulated time by default): joint names, position (rad) and velocity (rad/s) in model units,
  stamped with the sample time. Samples are scheduled by elapsed clock time: a clock jump of
  several periods publishes every sample it skipped, so the stream has no gaps.

Parameters: :data:`exo_gait_player.player_params.PLAYER` (``config/gait_player.yaml``).
"""

from __future__ import annotations

import math
import time

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import String
from sensor_msgs.msg import JointState

from exo_dynamics.joints import JOINT_NAMES
from exo_ros_common.interfaces import DESIRED, LATCHED_QOS, REFERENCE, STREAM_QOS
from exo_ros_common.messages import joint_state
from exo_ros_common.node_main import declare_all, run
from exo_ros_common.params import parse_topic_counts

from .player_params import PLAYER
from .reference import GaitReference, encode_broadcast


class GaitPlayer(Node):
    """Publishes the reference (latched) and its samples at ``rate_hz``."""

    PARAMETERS = PLAYER

    def __init__(self, **kwargs):
        super().__init__(PLAYER.node, **kwargs)
        p = declare_all(self, PLAYER)
        path, speed, start, lead = p["reference_file"], p["speed_m_s"], p["start_time_s"], p["realtime_lead_s"]
        self.cycles = p["cycles"]
        self.rate_hz = p["rate_hz"]
        if path:
            self.reference = GaitReference.load(path)
        else:
            from .default import default_reference

            self.reference = default_reference(speed, extrapolate=True)
        self.wall = not self.get_parameter("use_sim_time").value
        self.lead = lead
        self.wait_for = parse_topic_counts(p["wait_for_topics"], allow_empty=True)
        self.epoch_ns: int | None = None
        if not (start <= 0 and self.wall):  # a given phase 0 (simulated time: 0 is the clock's start)
            if self.wall and start < time.time():
                self.get_logger().warning(
                    f"phase 0 (start_time_s {start:.3f}) was {time.time() - start:.2f} s ago: the samples "
                    f"since then go out at once, before subscribers may have connected")
            self.epoch_ns = int(round(start * 1e9))
        self.dt_ns = int(round(1e9 / self.rate_hz))
        self.n_samples = max(1, math.ceil(self.cycles * self.reference.period * self.rate_hz - 1e-9))
        self.next_k = 0
        self.ref_pub = self.create_publisher(String, REFERENCE, LATCHED_QOS)
        self.pub = self.create_publisher(JointState, DESIRED, STREAM_QOS)
        self.timer = self.create_timer(1.0 / self.rate_hz, self.on_timer)
        self.get_logger().info(
            f"playing {self.cycles} cycle(s) of {self.reference.period:.3f} s at {self.rate_hz:g} Hz "
            f"({self.n_samples} samples) from {self.reference.source[:60]!r}")
        # the reference goes out (and with it the run can start) once the subscribers are there
        self.ready_timer = self.create_timer(0.02, self.on_ready_check,  # wall time: before any /clock
                                             clock=Clock(clock_type=ClockType.STEADY_TIME))

    def announce(self) -> None:
        """Publish the reference and its time origin (latched): the run is on."""
        self.ref_pub.publish(String(data=encode_broadcast(self.reference, self.epoch_ns, self.cycles,
                                                          self.rate_hz)))

    def _count(self, topic: str) -> int:
        """Subscriptions matched to the player's own publisher of ``topic`` (what delivery needs),
        else the graph's count of subscribers."""
        own = {DESIRED: self.pub, REFERENCE: self.ref_pub}
        return own[topic].get_subscription_count() if topic in own else self.count_subscribers(topic)

    def on_ready_check(self) -> None:
        missing = [f"{t}={c}" for t, c in self.wait_for if self._count(t) < c]
        if missing:
            self.get_logger().info(f"waiting for subscribers before the run: {missing}",
                                   throttle_duration_sec=5.0)
            return
        self.destroy_timer(self.ready_timer)
        if self.epoch_ns is None:  # wall clock: phase 0 = now + realtime_lead_s
            self.epoch_ns = time.time_ns() + int(round(self.lead * 1e9))
            self.get_logger().info(f"subscribers ready; phase 0 in {self.lead:g} s")
        self.announce()

    def on_timer(self) -> None:
        if self.epoch_ns is None:
            return
        now = self.get_clock().now().nanoseconds
        while self.next_k < self.n_samples and self.epoch_ns + self.next_k * self.dt_ns <= now:
            k = self.next_k
            t = k * self.dt_ns * 1e-9
            q, qd, _ = self.reference.evaluate(t)
            self.pub.publish(joint_state(self.epoch_ns + k * self.dt_ns, JOINT_NAMES, q, qd))
            self.next_k += 1


def main(args=None) -> int:
    return run(GaitPlayer, args)


if __name__ == "__main__":
    raise SystemExit(main())
