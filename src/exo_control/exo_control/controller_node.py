"""Controller node: PD / PD + G / computed torque, selected by the ``controller`` parameter.

Subscribes ``/joint_states`` (the measured state, the latest only) and ``/desired_joint_states``
(the desired trajectory: sensor_msgs/JointState, positions and velocities of the six leg joints,
from the gait player or any other publisher). For every state it evaluates the desired
trajectory at the state's stamp by ``reference_mode`` (:class:`exo_control.desired.ReferenceMode`):

``hermite`` (default)
    cubic Hermite interpolation between the two samples around the state's time, from their
    positions and velocities; qd_d and qdd_d are its derivatives. Needs the sample after the
    state's time (the gait player publishes ``lookahead_s`` ahead).
``fd``
    the latest sample's position, velocities and accelerations from finite differences of the
    positions (needs the sample after it too).
``exact`` and ``hold`` (the paper's protocol read as a continuous-time law, and a 100 Hz table
    looked up without interpolation)
    the analytic reference of ``reference_file`` / ``speed_m_s`` (the player's parameters), phase
    0 at the stream's first sample: ``exact`` at the state's time, ``hold`` at the latest sample's.

Times are relative to the first sample received (the stream logic is the ROS-free
:class:`exo_control.desired.StreamFollower`; this node converts messages). A state whose samples
have not arrived yet waits for them (the lock-step plant waits for its answer: runs stay deterministic). When a newer
state arrives while one waits (real time: the stream is late), the waiting one is dropped and
the new one, and every later one until samples cover the states again, is answered at once on
the newest sample held (q_d, qd_d of that sample, qdd_d = 0; ``header.frame_id =
"desired_hold"`` on the command, :class:`exo_ros_common.frames.Frame`) for at most ``stream_timeout_s`` past it.
So is a waiting state when the stream's last publisher leaves (a dead gait player: the samples
will never come, and in lock-step nothing else would end the wait);
beyond that no command is published (the plant applies its safe torque) and a
``desired_stream_lost`` event is recorded, then ``desired_stream_resumed`` when samples cover the
states again. Samples out of order or duplicated, with unknown or missing joint names, or not
finite are skipped, counted and logged; so are malformed states. The counts go out in a
``controller_summary`` event when the node stops.

Publishes

- ``/<controller_name>/commands`` (sensor_msgs/JointState): ``name`` = the ``joints``
  parameter, ``effort`` = one torque per joint (N m), ``header.stamp`` = the stamp of the state
  it answers;
- ``/<controller_name>/controller_state`` (trajectory_msgs/JointTrajectory, the layout of
  control_msgs/JointTrajectoryControllerState): reference, feedback, error, output points, then
  the output's feed-forward and feedback parts, for every ``state_every_n``-th state (see
  exo_ros_common.interfaces).

The law (:mod:`exo_control.laws`, the offline runner's one definition) carries its state from one
answered state to the next (``dt`` = 1 / ``control_rate_hz``); a law switch or new gains start the
law from its initial state.

Disturbances (issue #12; the offline runner's definitions, :mod:`exo_control.sensing`): sensor
noise on the state the law sees (``position_noise_sd_rad``, ``velocity_noise_sd_rad_s``,
``noise_seed``, ``noise_trial``: the same numbers as that offline trial), the rate estimated from the
angles instead of the measured one (``velocity_estimate``, ``velocity_estimate_cutoff_hz``,
``control_rate_hz``) and an actuator delay of
``delay_periods`` states (the command's feed-forward and feedback parts delayed with it); the saturation is ``torque_limit``, model mismatch ``subject`` /
``exoskeleton`` and ``controller_mass_error``, ``controller_{mass,length,inertia}_scale``,
``controller_random_mismatch_percent``, ``controller_mismatch_seed`` (:mod:`exo_control.mismatch`,
the offline trial ``noise_trial``'s model). The controller state's feedback and output are what the law saw and what was
published.

``controller`` can be changed at run time (``ros2 param set /exo_controller controller pd_g``,
or an rclpy parameter client); an invalid value or type is rejected with a reason and the
running law is unchanged; the new law acts from the next state on. ``kp``, ``kd`` and
``torque_limit`` can be changed the same way. Parameters:
:data:`exo_control.controller_params.CONTROLLER` (``config/controller.yaml``).
"""

from __future__ import annotations

import copy
import json
import math

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Empty, String
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from exo_dynamics import ExoModel
from exo_dynamics.errors import ExoError
from exo_dynamics.joints import JOINT_NAMES
from exo_ros_common.interfaces import (ALIVE_QOS, CONTROL_QOS, DESIRED, DESIRED_QOS, EVENTS, EVENTS_QOS, STATE,
                                       STREAM_QOS, Frame, commands_topic, controller_alive_topic,
                                       controller_state_topic)
from exo_ros_common.messages import NameMap, time_msg
from exo_ros_common.node_main import declare_all, run
from exo_ros_common import realtime
from exo_ros_common.topics import law_state_topic
from exo_ros_common.wire import JointStateDecoder, JointStateEncoder
from exo_ros_common.wire_buffer import BufferedJointStateEncoder
from exo_ros_common.wire_trajectory import JointTrajectoryEncoder, controller_state_layout

from .answering import StateQueue
from .controller_params import CONTROLLER
from .desired import DesiredAt, ReferenceMode, StreamFollower, Wait
from .gains import Gains
from .law_state import LawStateSampler, state_names
from .laws import LAW_NAMES, LAW_SETTINGS, make_law
from .mismatch import ModelMismatch
from .sensing import CommandDelay, SensorNoise, VelocityEstimate

#: ``header.frame_id`` of a command computed on the newest desired sample held (the stream late).
HOLD_FRAME = Frame.DESIRED_HOLD.value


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
        self.mode = ReferenceMode.parse(p["reference_mode"])
        name = p["controller_name"]
        self.model = ExoModel.from_subject(p["subject"], exoskeleton=p["exoskeleton"])
        self.mismatch = ModelMismatch(p["controller_mass_error"], True, *(tuple(p[f"controller_{q}_scale"]) for q in
                                      ("mass", "length", "inertia")), p["controller_random_mismatch_percent"],
                                      p["controller_mismatch_seed"])
        self.dynamics = self.mismatch.one_dynamics(self.model, (0, p["noise_trial"]))
        # the analytic reference: exact and hold modes, and the prescribed pelvis motion
        self.reference = None
        if self.mode in (ReferenceMode.EXACT, ReferenceMode.HOLD) or self.pelvis == "prescribed":
            from exo_gait_player.stream import played_reference

            self.reference = played_reference(p["reference_file"], p["speed_m_s"])
        # joint order of the command array <-> the model's joint order
        self.order = [JOINT_NAMES.index(j) for j in self.joints]
        self.gains = Gains(p["kp"], p["kd"], p["torque_limit"], source="parameters")
        self.law_settings = {k: p[k] for k in LAW_SETTINGS}
        self.laws = {n: make_law(n, self.dynamics, self.gains, settings=self.law_settings)
                         for n in LAW_NAMES}
        self.period_s = 1.0 / p["control_rate_hz"]   # the law's state step (exo_control.laws.base)
        self.law_state = self.laws[self.law_name].initial_state()
        self.laws[self.law_name].warm_up()  # the compiled law loaded before the node subscribes
        self.add_post_set_parameters_callback(self.on_parameters_set)
        self.names = NameMap(JOINT_NAMES)
        self.desired_names = NameMap(JOINT_NAMES)
        self.follower = StreamFollower(self.mode, self.reference, p["stream_timeout_s"])
        # what lies between the loop and the law (exo_control.sensing; the offline runner's definitions)
        estimate = (VelocityEstimate(p["velocity_estimate_cutoff_hz"] or math.inf, 1.0 / p["control_rate_hz"])
                    if p["velocity_estimate"] else None)
        self.sensor = SensorNoise(p["position_noise_sd_rad"], p["velocity_noise_sd_rad_s"], p["noise_seed"],
                                  (0, p["noise_trial"]), estimate)
        self.delay = CommandDelay(p["delay_periods"], 18)  # tau, feed-forward, feedback together
        self.last_stamp_ns = 0  # stamp of the last state answered (the time of a law switch)
        self.answered = 0
        self.retry = None
        self.counts = dict(bad_states=0, rejected_samples=0)
        self.event_pub = self.create_publisher(String, EVENTS, EVENTS_QOS)
        # allocate before the loop (issue #20): the command's bytes, its three parts' buffer and
        # the controller state's bytes (else: the rclpy message of _state_msg, the reference path)
        self.preallocate = bool(p["rt_preallocate"])
        self.encoder = (BufferedJointStateEncoder if self.preallocate else JointStateEncoder)(self.joints)
        self.state_encoder = (JointTrajectoryEncoder(self.joints, controller_state_layout(len(self.joints)),
                                                     index=self.order, source_size=len(JOINT_NAMES))
                              if self.preallocate else None)
        self._parts = np.empty(18)
        self.direct = None  # the composed plant's direct link (exo_bringup.direct), set by the composition
        # the recorded publishers before the commands': discovery announces a participant's writers
        # in creation order, so a subscriber (the recorder) that has matched the commands writer
        # and receives commands has matched these too, and misses none of their messages
        self.state_pub = self.create_publisher(JointTrajectory, controller_state_topic(name), STREAM_QOS)
        # a stateful law's state by name (exo_control.law_state: the adaptive estimate)
        self.law_state_pub = self.create_publisher(JointState, law_state_topic(name), STREAM_QOS)
        self.cmd_pub = self.create_publisher(JointState, commands_topic(name), STREAM_QOS)
        # the start gate and the pending state (exo_control.answering, ROS-free)
        self.queue: StateQueue[bytes] = StateQueue(p["wait_command_subscribers"], self.cmd_pub.get_subscription_count)
        self.law_state_due = LawStateSampler(self.state_every)
        self.law_state_encoders: dict[str, JointStateEncoder] = {}
        # liveliness for the lock-step plant (asserted by DDS itself, however busy this node is);
        # one latched message: the plant knows it alive as soon as they match
        self.alive_pub = self.create_publisher(Empty, controller_alive_topic(name), ALIVE_QOS)
        self.alive_pub.publish(Empty())
        self.desired_decoder = JointStateDecoder()
        self.create_subscription(JointState, DESIRED, self.on_desired, DESIRED_QOS, raw=True,
                                 event_callbacks=SubscriptionEventCallbacks(matched=self.on_desired_matched))
        # the latest state only: after a stall the controller answers the current state, never
        # a backlog of stale ones (the plant would drop them)
        self.decoder = JointStateDecoder()
        self._warm_answer_path()
        self.state_sub = self.create_subscription(JointState, STATE, self.on_state_message, CONTROL_QOS, raw=True)
        self.get_logger().info(f"law {self.law_name}, model {self.model.subject.name}, reference "
                               f"{self.mode.value}, commands on {commands_topic(name)}")
        self.law_event()
        # real time (exo_ros_common.realtime; exo-bringup --mode realtime switches rt_measures on):
        # the process measures, once per process, now that the node is built; a realtime event says
        # what applied, controller_summary what the GC did
        self.rt_report: realtime.RealtimeReport | None = None
        self.gc_guard: realtime.GcGuard | None = None
        settings = realtime.settings_of(p)
        if settings is not None:
            self.rt_report, self.gc_guard = realtime.apply_once(settings, self.get_name())
            self.event("realtime", node=self.get_name(), **self.rt_report.to_dict())
            msg = self.rt_report.message()
            if msg:
                self.get_logger().warning(msg)

    def _warm_answer_path(self, rounds: int = 3) -> None:
        """Every step of answering a state, ``rounds`` times on a state of zeros, before
        the node subscribes, with no effect: decoding a state, picking its joints, the desired
        state from a stream follower of its own (five samples pushed), the law's output (from
        its initial state; the law is a function of it), the sensing and the delay line (on
        copies: their noise draws and their state stay untouched), encoding a command and the
        controller state (its bytes, or the rclpy message). Nothing is published.
        First calls cost more than later ones (code run for the first time, and as much a cold
        cache after seconds of waiting: docs/realtime.md, fifth session), and in real time a slow
        first answer delays the loop. So: once at the start, then once per desired sample until
        the first answer (:meth:`on_desired`)."""
        z = np.zeros(6)
        state = JointStateEncoder(JOINT_NAMES).encode(0, z, z, z, "")
        follower = StreamFollower(self.mode, self.reference, self.follower.timeout_ns * 1e-9)
        for k in range(5):  # 0-40 ms: every mode's look-ahead around 20 ms
            follower.push(k * 10_000_000, z, z)
        sensor, delay = copy.deepcopy(self.sensor), copy.deepcopy(self.delay)
        law_state = self.laws[self.law_name].initial_state()
        for k in range(rounds):
            view = self.decoder.decode(state)
            qa, qda = self.names.pick_arrays(view.names, view.position, view.velocity)
            desired = follower.at(20_000_000 + k * 1_000_000)
            follower.take_events()
            qa, qda, out, applied = self._compute(sensor, delay, law_state, desired, qa, qda)
            law_state = out.state
            tau, parts = applied[:6], (applied[6:12], applied[12:])
            self.encoder.encode(0, (), (), tau[self.order], "")
            self._controller_state(0, desired.t, (desired.q, desired.qd, desired.qdd), qa, qda, tau, parts)

    def event(self, kind: str, **data) -> None:
        self.event_pub.publish(String(data=json.dumps({"event": kind, **data})))

    def law_event(self) -> None:
        """Record the law in force (at start and at every switch) on the events topic."""
        self.event("law", controller=self.law_name, model=self.model.subject.name,
                   stamp_ns=self.last_stamp_ns, gains=self.gains.to_dict(), reference_mode=self.mode.value)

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
            self.laws = {n: make_law(n, self.dynamics, self.gains, settings=self.law_settings)
                         for n in LAW_NAMES}
        if changed or changed_law:  # a new law (or new gains) starts from its initial state
            self.law_state = self.laws[self.law_name].initial_state()
            self.law_state_due.restart()
            self.law_event()

    # ------------------------------------------------------------------ the desired stream
    def on_desired(self, data: bytes) -> None:
        """One desired sample (serialized JointState): into the buffer, or skipped and counted."""
        try:
            view = self.desired_decoder.decode(data)
            q, qd = self.desired_names.pick_arrays(view.names, view.position, view.velocity)
            self.follower.push(view.stamp_ns, q, qd)
        except ExoError as exc:  # WireError, MessageError, SampleRejected
            self.counts["rejected_samples"] += 1
            self.get_logger().warning(f"skipping desired sample ({self.counts['rejected_samples']} so far): "
                                      f"{exc}", throttle_duration_sec=1.0)
            return
        data = self.queue.take()
        if data is not None:
            self.on_state(data)
            if self.direct is not None:  # its command to the composed plant, now that this call is done
                self.direct.flush()
        elif self.answered == 0:  # before the first answer, the answer path kept warm (docs/realtime.md)
            self.queue.ready()    # (the start gate asked of the graph now, not on the first state)
            self._warm_answer_path(1)

    def on_desired_matched(self, info) -> None:
        """The desired stream's publishers changed: when the last one leaves, a state waiting for
        its samples is answered as late (held, then lost: :meth:`StreamFollower.source_gone`)."""
        if info.current_count > 0:
            return
        self.follower.source_gone()
        if self.retry is None:  # (the start gate's retry, when open, takes the pending state itself)
            data = self.queue.take()
            if data is not None:
                self.on_state(data)
                if self.direct is not None:
                    self.direct.flush()

    # ------------------------------------------------------------------ states
    def on_state_message(self, data: bytes) -> None:
        """A state from the subscription (composed with the plant and linked directly: those come
        by :meth:`on_state` from the plant's callback, and the subscription is detached from the
        executor, :mod:`exo_bringup.direct`; a copy that still arrives here is dropped)."""
        if self.direct is None:
            self.on_state(data)

    def on_state(self, data: bytes) -> None:
        """A measured state (serialized JointState, decoded by exo_ros_common.wire); when it is
        answered is :class:`exo_control.answering.StateQueue`."""
        answer = self.queue.arrive(data)
        if answer is None:  # the start gate is closed: answered once the commands are heard
            if self.retry is None:
                self.retry = self.create_timer(0.01, self._retry_pending,
                                               clock=Clock(clock_type=ClockType.STEADY_TIME))
            return
        superseded = answer.superseded
        try:
            view = self.decoder.decode(data)
            qa, qda = self.names.pick_arrays(view.names, view.position, view.velocity)
        except ExoError as exc:  # WireError, MessageError, NonFiniteError, ...: skip this message
            self.counts["bad_states"] += 1
            self.get_logger().error(f"skipping state: {exc}", throttle_duration_sec=1.0)
            return
        ns = view.stamp_ns
        desired = self.follower.at(ns, superseded)
        for kind, fields in self.follower.take_events():
            self.event(kind, **fields)
            self.get_logger().info(kind.replace("_", " "))
        if isinstance(desired, Wait):  # FOR_SAMPLES: answered when they arrive; STREAM_LOST: no command
            self.queue.hold(data)
            return
        q_d, qd_d, qdd_d, t = desired.q, desired.qd, desired.qdd, desired.t
        frame = HOLD_FRAME if desired.held else ""
        try:
            qa, qda, out, applied = self._compute(self.sensor, self.delay, self.law_state, desired, qa, qda)
        except ExoError as exc:
            self.counts["bad_states"] += 1
            self.get_logger().error(f"skipping state: {exc}", throttle_duration_sec=1.0)
            return
        used, self.law_state = self.law_state, out.state  # once per control update (exo_control.laws.base)
        tau, parts = applied[:6], (applied[6:12], applied[12:])
        self.last_stamp_ns = ns
        data = self.encoder.encode(ns, (), (), tau[self.order], frame)
        self.cmd_pub.publish(data)
        if self.direct is not None:  # the composed plant takes it in this callback (exo_bringup.direct)
            self.direct.command(data)
        self.answered += 1
        if (self.answered - 1) % self.state_every == 0:
            self.state_pub.publish(self._controller_state(ns, t, (q_d, qd_d, qdd_d), qa, qda, tau, parts))
        if self.law_state_due.due(self.answered):
            self._publish_law_state(ns, used)

    def _compute(self, sensor, delay, law_state, desired: DesiredAt, qa, qda):
        """The answer's arithmetic for one state: what the law sees (``sensor``: true state +
        noise, if any), the law's output on it (from ``law_state``) and the delay line's output
        (``delay``), (18,): tau, feed-forward, feedback, N m. Returns (qa, qda as the law saw
        them, the law's output, the delay line's output). The objects are passed in so that the
        warm-up (:meth:`_warm_answer_path`) runs this same code on copies."""
        qa, qda = sensor.measure(qa, qda)
        t = desired.t
        pel = self.reference.pelvis_acceleration(t) if self.pelvis == "prescribed" else None
        out = self.laws[self.law_name].torque_one(law_state, t, qa, qda, desired.q, desired.qd, desired.qdd, pel,
                                                  dt=self.period_s)
        parts = (np.concatenate((out.tau, out.feedforward, out.feedback), out=self._parts) if self.preallocate
                 else np.concatenate((out.tau, out.feedforward, out.feedback)))
        return qa, qda, out, delay.apply(parts)

    def _publish_law_state(self, ns: int, state) -> None:
        """The law's state in force at the state stamped ``ns`` (exo_control.law_state), if it has named state."""
        names = state_names(self.law_name)
        if names:
            enc = self.law_state_encoders.get(self.law_name)
            if enc is None:
                enc = self.law_state_encoders[self.law_name] = JointStateEncoder(names)
            self.law_state_pub.publish(enc.encode(ns, state, (), (), self.law_name))

    def _retry_pending(self) -> None:
        if not self.queue.ready():
            return
        self.destroy_timer(self.retry)
        self.retry = None
        data = self.queue.take()
        if data is not None:
            self.on_state(data)
            if self.direct is not None:
                self.direct.flush()

    def _controller_state(self, ns: int, t: float, desired, qa, qda, tau, parts) -> bytes | JointTrajectory:
        """The controller state for the state stamped ``ns``: its bytes (``rt_preallocate``) or
        the rclpy message (the reference path)."""
        if self.state_encoder is not None:
            return self._state_bytes(ns, t, desired, qa, qda, tau, parts)
        return self._state_msg(time_msg(ns), t, desired, qa, qda, tau, parts)

    def _state_bytes(self, ns: int, t: float, desired, qa, qda, tau, parts) -> bytes:
        """:meth:`_state_msg`'s message serialized by ``state_encoder``
        (:class:`exo_ros_common.wire_trajectory.JointTrajectoryEncoder`, laid out before the loop;
        the same message: ``test/test_wire_trajectory.py``). Arrays in the model's joint order,
        (6,); ``ns``: the state's stamp."""
        q_d, qd_d, qdd_d = desired
        return self.state_encoder.encode(ns, _from_start_ns(t), (q_d, qd_d, qdd_d, qa, qda, q_d - qa, qd_d - qda,
                                                                 tau, parts[0], parts[1]))

    def _state_msg(self, stamp, t, desired, qa, qda, tau, parts) -> JointTrajectory:
        """The controller state (exo_ros_common.interfaces): reference, feedback, error, output,
        then the output's feed-forward and feedback parts (``parts``: (ff, fb), N m), as an rclpy
        message (the reference path of :meth:`_state_bytes`)."""
        q_d, qd_d, qdd_d = desired
        o = self.order
        out = JointTrajectory()
        out.header.stamp = stamp
        out.joint_names = self.joints
        sec, nanosec = divmod(_from_start_ns(t), 1_000_000_000)
        points = [JointTrajectoryPoint(positions=q_d[o].tolist(), velocities=qd_d[o].tolist(),
                                       accelerations=np.asarray(qdd_d)[o].tolist()),
                  JointTrajectoryPoint(positions=qa[o].tolist(), velocities=qda[o].tolist()),
                  JointTrajectoryPoint(positions=(q_d - qa)[o].tolist(), velocities=(qd_d - qda)[o].tolist()),
                  JointTrajectoryPoint(effort=tau[o].tolist()),
                  JointTrajectoryPoint(effort=parts[0][o].tolist()),
                  JointTrajectoryPoint(effort=parts[1][o].tolist())]
        for p in points:
            p.time_from_start.sec, p.time_from_start.nanosec = sec, nanosec
        out.points = points
        return out

    def close(self) -> None:
        """At the stop: what was skipped, held or left unanswered (``controller_summary``)."""
        extra = {}
        if self.gc_guard is not None:
            extra = {"realtime": self.rt_report.to_dict(), "gc": self.gc_guard.stats()}
            realtime.release(self.get_name())
        self.event("controller_summary", answered=self.answered, reference_mode=self.mode.value, **self.counts, **extra,
                   superseded_states=self.queue.superseded,
                   held_states=self.follower.held, unanswered_states=self.follower.unanswered)


def _from_start_ns(t: float) -> int:
    """A controller state's ``time_from_start``, ns: the reference time ``t`` (s), 0 before
    the stream's first sample."""
    return max(0, int(round(t * 1e9)))


def main(args=None) -> int:
    return run(Controller, args)


if __name__ == "__main__":
    raise SystemExit(main())
