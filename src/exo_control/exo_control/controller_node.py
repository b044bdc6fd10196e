"""Controller node: PD / PD + G / computed torque, selected by the ``controller`` parameter.

Subscribes ``/joint_states`` (the measured state) and ``/gait_reference`` (latched: the
reference and its time origin). For every state it evaluates the reference exactly at the
state's stamp (q_d, qd_d and, for computed torque, qdd_d: no interpolation between the 100 Hz
desired samples) and publishes

- ``/<controller_name>/commands`` (std_msgs/Float64MultiArray): one torque per name of the
  ``joints`` parameter, N m, in that order (the ros2_control forward-command convention);
- ``/<controller_name>/controller_state`` (trajectory_msgs/JointTrajectory, the layout of
  control_msgs/JointTrajectoryControllerState): reference, feedback, error, output points,
  stamped with the state's stamp (see exo_ros_common.interfaces), for every ``state_every_n``-th
  state (default 10: 100 Hz at a 1 kHz loop; 1 for every state).

If no reference has arrived yet the state is kept and answered as soon as it does (the lock-step
plant waits for it), so the first command is never a made-up torque. A malformed state is logged
and skipped; the node does not die on one bad message.

``controller`` can be changed at run time (``ros2 param set /exo_controller controller pd_g``,
or an rclpy parameter client); an invalid value or type is rejected with a reason and the
running law is unchanged; the new law acts from the next state on. ``kp``, ``kd`` and
``torque_limit`` can be changed the same way. Parameters:
:data:`exo_control.controller_params.CONTROLLER` (``config/controller.yaml``).
"""

from __future__ import annotations

import json

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from exo_dynamics import ExoModel
from exo_dynamics.errors import ExoError
from exo_dynamics.joints import JOINT_NAMES
from exo_ros_common.interfaces import (CONTROL_QOS, EVENTS, EVENTS_QOS, LATCHED_QOS, REFERENCE,
                                       STATE, STREAM_QOS, command_layout, commands_topic,
                                       controller_state_topic)
from exo_ros_common.messages import NameMap, time_msg
from exo_ros_common.wire import JointStateDecoder
from exo_ros_common.node_main import declare_all, run

from .controller_params import CONTROLLER
from .gains import Gains
from .laws import LAW_NAMES, make_law


class Controller(Node):
    """One control law on the measured state, one command per state."""

    PARAMETERS = CONTROLLER

    def __init__(self, **kwargs):
        super().__init__(kwargs.pop("name", CONTROLLER.node), **kwargs)
        p = declare_all(self, CONTROLLER)
        self.law_name = p["controller"]
        self.joints = list(p["joints"])
        self.pelvis = p["pelvis"]
        self.state_every = p["state_every_n"]
        name = p["controller_name"]
        self.model = ExoModel.from_subject(p["subject"], exoskeleton=p["exoskeleton"])
        self.dynamics = self.model.leg_dynamics()
        # joint order of the command array <-> the model's joint order
        self.order = [JOINT_NAMES.index(j) for j in self.joints]
        self.gains = Gains(p["kp"], p["kd"], p["torque_limit"], source="parameters")
        self.laws = {n: make_law(n, self.dynamics, self.gains) for n in LAW_NAMES}
        self.add_post_set_parameters_callback(self.on_parameters_set)
        self.names = NameMap(JOINT_NAMES)
        self.reference = None
        self.epoch_ns = 0
        self.last_stamp_ns = 0  # stamp of the last state answered (the time of a law switch)
        self.answered = 0
        self.pending: bytes | None = None
        self.wait_subscribers = p["wait_command_subscribers"]
        self.retry = None
        self.bad_messages = 0
        self.event_pub = self.create_publisher(String, EVENTS, EVENTS_QOS)
        self.cmd_pub = self.create_publisher(Float64MultiArray, commands_topic(name), STREAM_QOS)
        self.state_pub = self.create_publisher(JointTrajectory, controller_state_topic(name), STREAM_QOS)
        self.create_subscription(String, REFERENCE, self.on_reference, LATCHED_QOS)
        # the latest state only: after a stall the controller answers the current state, never
        # a backlog of stale ones (the plant would drop them)
        self.decoder = JointStateDecoder()
        self.create_subscription(JointState, STATE, self.on_state, CONTROL_QOS, raw=True)
        self.get_logger().info(f"law {self.law_name}, model {self.model.subject.name}, "
                               f"commands on {commands_topic(name)}")
        self.law_event()

    def law_event(self) -> None:
        """Record the law in force (at start and at every switch) on the events topic."""
        self.event_pub.publish(String(data=json.dumps({
            "event": "law", "controller": self.law_name, "model": self.model.subject.name,
            "stamp_ns": self.last_stamp_ns, "gains": self.gains.to_dict()})))

    # ------------------------------------------------------------------ parameters
    def on_parameters_set(self, params) -> None:
        gains = dict(kp=self.gains.kp, kd=self.gains.kd, torque_limit=self.gains.torque_limit)
        changed = changed_law = False
        for p in params:
            if p.name == "controller":
                self.law_name = p.value
                self.get_logger().info(f"law switched to {p.value}")
                changed_law = True
            elif p.name in gains:
                gains[p.name] = p.value
                changed = True
        if changed:
            self.gains = Gains(gains["kp"], gains["kd"], gains["torque_limit"], source="parameters")
            self.laws = {n: make_law(n, self.dynamics, self.gains) for n in LAW_NAMES}
        if changed or changed_law:
            self.law_event()

    # ------------------------------------------------------------------ callbacks
    def on_reference(self, msg: String) -> None:
        from exo_gait_player.reference import decode_broadcast

        try:
            self.reference, self.epoch_ns, _ = decode_broadcast(msg.data)
        except ExoError as exc:
            self.get_logger().error(f"ignoring reference: {exc}")
            return
        self.get_logger().info(f"reference received: period {self.reference.period:.3f} s")
        if self.pending is not None:
            msg, self.pending = self.pending, None
            self.on_state(msg)

    def on_state(self, data: bytes) -> None:
        """A measured state (serialized JointState, decoded by exo_ros_common.wire)."""
        if self.reference is None or self.cmd_pub.get_subscription_count() < self.wait_subscribers:
            self.pending = data  # answered when the reference arrives and the commands are heard
            if self.reference is not None and self.retry is None:
                self.retry = self.create_timer(0.01, self._retry_pending,
                                               clock=Clock(clock_type=ClockType.STEADY_TIME))
            return
        try:
            view = self.decoder.decode(data)
            qa, qda = self.names.pick_arrays(view.names, view.position, view.velocity)
            ns = view.stamp_ns
            self.last_stamp_ns = ns
            t = (ns - self.epoch_ns) * 1e-9
            q_d, qd_d, qdd_d = self.reference.evaluate(t)
            pel = self.reference.pelvis_acceleration(t) if self.pelvis == "prescribed" else None
            tau = self.laws[self.law_name](qa, qda, q_d, qd_d, qdd_d, pel)
        except ExoError as exc:  # WireError, MessageError, NonFiniteError, ...: skip this message
            self.bad_messages += 1
            self.get_logger().error(f"skipping state: {exc}", throttle_duration_sec=1.0)
            return
        self.cmd_pub.publish(Float64MultiArray(layout=command_layout(ns), data=tau[self.order].tolist()))
        self.answered += 1
        if (self.answered - 1) % self.state_every == 0:
            self.state_pub.publish(self._state_msg(time_msg(ns), t, q_d, qd_d, qdd_d, qa, qda, tau))

    def _retry_pending(self) -> None:
        if self.cmd_pub.get_subscription_count() < self.wait_subscribers:
            return
        self.destroy_timer(self.retry)
        self.retry = None
        if self.pending is not None:
            data, self.pending = self.pending, None
            self.on_state(data)

    def _state_msg(self, stamp, t, q_d, qd_d, qdd_d, qa, qda, tau) -> JointTrajectory:
        o = self.order
        out = JointTrajectory()
        out.header.stamp = stamp
        out.joint_names = self.joints
        sec, nanosec = divmod(max(0, int(round(t * 1e9))), 1_000_000_000)
        points = [JointTrajectoryPoint(positions=q_d[o].tolist(), velocities=qd_d[o].tolist(),
                                       accelerations=qdd_d[o].tolist()),
                  JointTrajectoryPoint(positions=qa[o].tolist(), velocities=qda[o].tolist()),
                  JointTrajectoryPoint(positions=(q_d - qa)[o].tolist(), velocities=(qd_d - qda)[o].tolist()),
                  JointTrajectoryPoint(effort=tau[o].tolist())]
        for p in points:
            p.time_from_start.sec, p.time_from_start.nanosec = sec, nanosec
        out.points = points
        return out


def main(args=None) -> int:
    return run(Controller, args)


if __name__ == "__main__":
    raise SystemExit(main())
