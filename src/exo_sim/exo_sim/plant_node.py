"""Plant simulator node: integrates the 9-DOF model's legs under the received torques.

Publishes ``/joint_states`` (all nine coordinates named; position, velocity, and as effort the
torque held over the control period that ended at the stamp, N m; ``header.frame_id`` =
:attr:`exo_ros_common.frames.Frame.SAFE_TORQUE` on states that result from the safe torque) and, in lock-step mode, ``/clock``
whenever the simulated time is a multiple of ``clock_period_s`` (100 Hz by default) and at the
last state. Subscribes ``/<controller_name>/commands`` (sensor_msgs/JointState, ``effort`` by
joint name, the latest only), ``/desired_joint_states`` (its first sample is the initial desired
state, q_a(0) = q_d(0) + offsets; the samples are what the divergence check compares with),
``/exo_sim/events`` (the gait player's ``desired_stream`` event: the run's end; the
controller's ``desired_stream_lost`` / ``desired_stream_resumed``: it stops / resumes answering),
the recorder's ``/recorder/progress`` and the controller's liveliness ``/<controller_name>/alive``
(:data:`exo_ros_common.interfaces.ALIVE_QOS`).

Lock-step waits for a live controller: the answer to a state is waited for as long as the
controller is alive (its DDS liveliness; a controller without the liveliness topic: its commands
publisher in the graph), up to ``live_command_timeout_s``; the safe torque comes only once it is
gone (``command_timeout_s`` after the state went out) or past that bound. So a loaded machine, or
a controller paused for seconds, makes a run slower, never different.

The stepping protocol (lock-step handshake, stale commands, the watchdog and the safe torque,
the recorder's flow control, real-time pacing, catch-up and stalls) is
:class:`exo_sim.stepping.Stepper`, a plain class tested without ROS; this node converts messages
and timer calls for it. When it starts, and from what (``desired_source``: the desired stream's
first sample, or its own reference without a stream), is :class:`exo_sim.startup.Startup`: once
every topic of ``wait_for_topics`` has its subscribers (in lock-step also a publisher of the
commands matched: the hand-shake's first answer cannot be lost; by default someone listening to the
states: a lone plant driven by a user's own controller starts with its defaults; exo-bringup
passes the full graph's counts, :data:`exo_sim.plant_params.GRAPH_WAIT`, and ``wait_for_recorder``:
the recorder's own readers have matched every publisher, :mod:`exo_bag.ready`), the first sample has
arrived and the run's length is known (``duration_s``, else the ``desired_stream`` event's cycles;
without a stream: until stopped). It ends at the first
control period at or after that length (the last 100 Hz sample of the cycles at least one control
period before it, so that sample's torque is recorded):
exit code 0, or 3 if the legs diverged. In lock-step, with a recorder in the graph (a publisher on
``/recorder/progress`` at the start), it never runs more than ``record_window_steps`` states
ahead of what the recorder has written, and holds its end until the recorder has the last
state. In real time it first measures what one period costs it (``calibration`` event; a rate
it cannot sustain is said there and in the ``finished`` event).

A period is integrated by the compiled kernel (``engine: compiled``, the offline runner's numba
arithmetic: the same states as the numpy reference path, ``engine: numpy``, to rounding; a tenth
of its time). The kernel is loaded, or compiled the first time, before the node creates its
topics, so nothing waits on it once the node can be discovered.

Real time: the oldest command applied is ``max_command_age_periods``, lowered with
``command_age_guard`` to the running law's safe age at this rate and subject, the largest delay at
which the loop is stable at every pose of the workspace
(:func:`exo_study.workspace_stability.safe_command_age_periods`): the law comes from the controller's
``law`` event (at its start and at every switch; until the first one, 0: only fresh answers), a
``command_age`` event records each choice; the ages of every registered law at Table-2 gains are
computed at start-up, with the calibration, before the node subscribes (a node that listens is
ready: the player sets phase 0 once every node listens), so a switch does not stall the loop. A period without a command that young
gets the safe torque.

Events: ``/exo_sim/events`` (std_msgs/String, JSON): started, command_age, calibration, command_timeout,
commands_resumed, stall, recorder_stalled, diverged, finished. A malformed command, sample or
event is logged and ignored. Parameters: :data:`exo_sim.plant_params.PLANT` (``config/plant.yaml``).

``plant_model``: ``rigid`` (the paper's model, the default) or ``coupled`` (:mod:`exo_human`: the
human leg and the exoskeleton joined by cuffs, parameters from ``human_file``; stepped by
:class:`exo_sim.coupled_plant.CoupledSteppedPlant`, the offline coupled trial's integration). The
stepper steps either (:func:`exo_sim.coupled_plant.make_plant`); with ``coupled`` the node also
publishes the human's joint states and one WrenchStamped per cuff with every state
(:mod:`exo_sim.human_topics`), and waits for their subscribers as for its other topics.
"""

from __future__ import annotations

import json
import math
import time

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState, TimeReference
from std_msgs.msg import Empty, String

from exo_control.gains import TABLE2_KD, TABLE2_KP
from exo_control.laws import LAW_NAMES
from exo_dynamics import ExoModel
from exo_dynamics.errors import ExoError
from exo_dynamics.finite import all_finite
from exo_dynamics.joints import COORDINATE_NAMES, JOINT_NAMES
from exo_ros_common.interfaces import (ALIVE_QOS, CLOCK, CLOCK_QOS, CONTROL_QOS, DESIRED, DESIRED_QOS, EVENTS,
                                       EVENTS_QOS, PROGRESS, PROGRESS_QOS, STATE, STREAM_QOS, Frame,
                                       commands_topic, controller_alive_topic)
from exo_ros_common.messages import NameMap, stamp_ns, time_msg
from exo_ros_common.node_main import declare_all, run
from exo_ros_common import realtime
from exo_ros_common.recorder_gate import RecorderGate
from exo_ros_common.wire import JointStateDecoder, JointStateEncoder
from exo_ros_common.wire_buffer import BufferedJointStateEncoder

from .coupled_plant import check_coupled_options, coupled_plant_of, make_plant, warm_up_coupled
from .disturbances import Disturbances
from .plant import EFFORT_CONVENTION, SteppedPlant, StreamedDesired, initial_offsets_deg, warm_up
from .plant_params import PLANT, parse_wait
from .startup import Calibration, DesiredSource, StartPlan, Startup, calibrate
from .stepping import EXIT_ERROR, EndReason, Mode, SafeTorque, Stepper, SteppingSettings, next_tick


def float_tuple(v) -> tuple:
    """Gains as a comparable tuple of floats."""
    return tuple(float(x) for x in v)


_TABLE2 = (float_tuple(TABLE2_KP), float_tuple(TABLE2_KD))

#: Real time: a plant whose own work takes more than this share of a period cannot keep up
#: (the controller, the recorder and DDS need the rest).
SUSTAINABLE_SHARE = 0.5
#: The last period of a run without a length (until stopped).
UNTIL_STOPPED = 2 ** 62
#: Real time: events that can come at the control rate (a stall ends, commands resume) are
#: published and recorded at once but not logged one by one while the run goes: one rclpy log
#: line costs about 0.4 ms of the loop's thread (measured, docs/realtime.md), so logging each
#: stall made the next one; their count is logged with the ``finished`` event.
QUIET_IN_REALTIME = frozenset({"stall", "commands_resumed"})


class PlantSimulator(Node):
    """The plant: lock-step (simulated time) or real-time stepping of the legs."""

    PARAMETERS = PLANT

    def __init__(self, **kwargs):
        super().__init__(PLANT.node, **kwargs)
        p = declare_all(self, PLANT)
        self.mode = Mode(p["mode"])
        self.rate = p["control_rate_hz"]
        self.max_dt = p["max_plant_dt"]
        self.offsets = initial_offsets_deg(p["seed"], p["initial_offset_deg"])
        self.seed = p["seed"]
        self.pelvis = p["pelvis"]
        self.actuator = Disturbances(torque_bandwidth_hz=p["torque_bandwidth_hz"] or math.inf,
                                     armature_kg_m2=tuple(p["armature_kg_m2"]))
        self.pelvis_reference = None
        if self.pelvis == "prescribed":
            from exo_gait_player.stream import played_reference

            self.pelvis_reference = played_reference(p["reference_file"], p["speed_m_s"])
        self.wait_for = parse_wait(p["wait_for_topics"])
        self.startup = Startup(DesiredSource(p["desired_source"]), p["duration_s"], p["startup_timeout_s"],
                               time.monotonic())
        self.reference_file, self.speed_m_s = p["reference_file"], p["speed_m_s"]
        self.executor_kind = p["executor"]
        self.settings = SteppingSettings(
            mode=self.mode, command_timeout_s=p["command_timeout_s"],
            first_command_timeout_s=p["first_command_timeout_s"],
            live_command_timeout_s=p["live_command_timeout_s"],
            max_command_age=p["max_command_age_periods"], safe_torque=SafeTorque(p["safe_torque"]),
            safe_damping=p["safe_damping"], record_window=p["record_window_steps"],
            record_timeout_s=p["record_timeout_s"], clock_period_ns=int(round(p["clock_period_s"] * 1e9)))
        self.model = ExoModel.from_subject(p["subject"], exoskeleton=p["exoskeleton"])
        self.plant_model, self.human_step_ratio = p["plant_model"], p["human_step_ratio"]
        self.coupled = None  # exo_human.CoupledPlant (plant_model coupled)
        if self.plant_model == "coupled":  # refused at start: what the coupled plant does not model
            from exo_gait_player.stream import played_reference

            check_coupled_options(self.pelvis, self.actuator, p["engine"])
            # the human's own effort follows the gait of the player's reference (the same file / speed)
            self.coupled = coupled_plant_of(self.model, p["human_file"],
                                            played_reference(p["reference_file"], p["speed_m_s"]).evaluate)
        self.subject_param = p["subject"]
        self.age_guard = bool(p["command_age_guard"]) and self.mode is Mode.REALTIME
        self.law: str | None = None         # the controller's, from its law event
        self.command_age = self.settings.max_command_age
        self._ages: dict = {}               # law -> (age, safe age) at Table-2 gains
        if self.age_guard:  # until the controller says its law: only fresh answers (always the safest)
            self.command_age = 0
        self.engine = p["engine"]
        if self.engine == "compiled":
            try:  # before the node's topics exist: a first compile is not a start-up stall
                warm_up() if self.coupled is None else warm_up_coupled(self.coupled)
            except Exception as exc:  # noqa: BLE001 - numba or its cache unusable here: the reference path
                self.get_logger().warning(f"compiled engine unavailable ({type(exc).__name__}: {exc}); "
                                          f"integrating with numpy")
                self.engine = "numpy"
        from exo_control.desired import ReferenceMode, StreamBuffer

        self.buffer = StreamBuffer(ReferenceMode.HERMITE)
        self.desired_names = NameMap(JOINT_NAMES)
        self.desired_decoder = JointStateDecoder()
        self.cmd_names = NameMap(JOINT_NAMES)
        self.cmd_decoder = JointStateDecoder()
        self.calibration: Calibration | None = None
        self.plant: SteppedPlant | None = None
        self.stepper: Stepper | None = None
        self.end_k = 0
        self.epoch_ns = 0
        self.exit_code = 0
        self.finish_wall: float | None = None
        self.unlogged: dict[str, int] = {}  # real time: QUIET_IN_REALTIME events not logged, by kind
        # real time (issue #20, exo_ros_common.realtime): the process measures, applied before the
        # calibration; what applied goes into the started and finished events
        self.rt_settings = realtime.settings_of(p) if self.mode is Mode.REALTIME else None
        self.rt_report: realtime.RealtimeReport | None = None
        self.gc_guard: realtime.GcGuard | None = None
        self.rt_direct = bool(p["rt_direct"])
        self._cpu_at_start: realtime.CpuTimes | None = None  # the host's CPU times at the run's start
        self.direct = None  # a composed controller's direct link (exo_bringup.direct), set by the composition
        self.encoder = (BufferedJointStateEncoder if p["rt_preallocate"] else JointStateEncoder)(COORDINATE_NAMES)
        if self.mode is Mode.REALTIME:
            # Real-time start-up work, before the node's topics exist: the gait player sets phase 0
            # once every node listens, so a node that listens is ready. Done after subscribing (the
            # laws' ages in a thread, the calibration on the first watchdog tick), it held the
            # executor for 2-3 s on a busy machine: the first sample came after phase 0 and the
            # composed run caught up on the safe torque alone. The ages (numpy, BLAS threads)
            # before the process measures; the calibration under them.
            if self.age_guard:
                self._ages = {law: self._safe_age(law, None) for law in LAW_NAMES}
            self._apply_realtime()
            self.calibration = self._calibrate()
        self.clock_pub = self.create_publisher(ClockMsg, CLOCK, CLOCK_QOS)
        self.state_pub = self.create_publisher(JointState, STATE, STREAM_QOS)
        self.event_pub = self.create_publisher(String, EVENTS, EVENTS_QOS)
        self.human_topics = None
        if self.coupled is not None:
            from .human_topics import HumanTopics

            self.human_topics = HumanTopics(self, STREAM_QOS)
        self.create_subscription(JointState, DESIRED, self.on_desired, DESIRED_QOS, raw=True)
        self.create_subscription(String, EVENTS, self.on_event, EVENTS_QOS)
        self.controller_name = p["controller_name"]
        self.cmd_topic = commands_topic(p["controller_name"])
        self.cmd_sub = self.create_subscription(JointState, self.cmd_topic, self.on_command, CONTROL_QOS, raw=True)
        # the controller's liveliness (exo_ros_common.interfaces: ALIVE_QOS); None: no such topic heard
        self.alive_count: int | None = None
        self.controller_silent = False  # it said it stops answering (desired_stream_lost)
        self.create_subscription(Empty, controller_alive_topic(p["controller_name"]), lambda _msg: None, ALIVE_QOS,
                                 event_callbacks=SubscriptionEventCallbacks(liveliness=self.on_liveliness))
        self.create_subscription(TimeReference, PROGRESS, self.on_progress, PROGRESS_QOS)
        self.recorder_gate = RecorderGate(self, p["wait_for_recorder"])  # exo_ros_common.recorder_gate
        self.wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.watchdog = self.create_timer(0.02, self.on_watchdog, clock=self.wall)
        self.pace_at: float | None = None  # monotonic s of the next pacing tick (spin), None: not pacing
        self.pace_period = 1.0 / self.rate
        self.get_logger().info(f"plant {self.model.subject.name} ({self.plant_model}), {self.mode.value}, "
                               f"{self.rate:g} Hz")

    # ------------------------------------------------------------------ the stepper's sink
    def state(self, stamp, names, position, velocity, effort, safe: bool) -> None:
        if self.human_topics is not None:  # the coupled plant's outputs of this instant, first
            self.human_topics.publish(stamp, self.plant)
        # serialized here (exo_ros_common.wire): a tenth of rclpy's message building + serialising
        data = self.encoder.encode(stamp, position, velocity, effort, (Frame.SAFE_TORQUE if safe else Frame.NONE).value)
        self.state_pub.publish(data)
        if self.direct is not None:  # a composed controller answers in this callback (exo_bringup.direct)
            self.direct.state(data)

    def clock(self, stamp) -> None:
        self.clock_pub.publish(ClockMsg(clock=time_msg(stamp)))

    def event(self, kind: str, t_s: float, **data) -> None:
        if kind == "finished" and self.gc_guard is not None:  # under what the run was recorded
            data = {**data, "realtime": self.rt_report.to_dict(), "gc": self.gc_guard.stats()}
            realtime.release(self.get_name())
        if kind == "finished" and self.mode is Mode.REALTIME:  # was the VM stalled by its host?
            data = {**data, "host_steal_share": realtime.steal_share(self._cpu_at_start, realtime.CpuTimes.now())}
        if kind == "finished" and self.direct is not None:  # what went through the composed link
            data = {**data, "direct_link": {"states": self.direct.states, "commands": self.direct.commands,
                                            "superseded_states": self.direct.dropped}}
        self.event_pub.publish(String(data=json.dumps({"event": kind, "t_s": t_s, **data})))
        if self.mode is Mode.REALTIME and kind in QUIET_IN_REALTIME:
            self.unlogged[kind] = self.unlogged.get(kind, 0) + 1
            return
        if kind == "finished" and self.unlogged:
            self.get_logger().info("events of the run on /exo_sim/events, not logged one by one: " +
                                   ", ".join(f"{n} {k}" for k, n in sorted(self.unlogged.items())))
        self.get_logger().info(f"event {kind} {data if data else ''}".strip())
        if kind == "finished":
            self.finish_wall = time.monotonic()
            self.exit_code = self.stepper.exit_code if self.stepper is not None else 0

    # ------------------------------------------------------------------ start-up
    def on_desired(self, data: bytes) -> None:
        """A desired sample: the first one is the run's time 0 and initial desired state."""
        try:
            view = self.desired_decoder.decode(data)
            q, qd = self.desired_names.pick_arrays(view.names, view.position, view.velocity)
            self.buffer.push(view.stamp_ns, q, qd)
        except ExoError as exc:
            self.get_logger().warning(f"skipping desired sample: {exc}", throttle_duration_sec=1.0)
            return
        if self.startup.first_sample is None:
            self.startup.on_sample(view.stamp_ns, q, qd)
            self._try_start()

    def _safe_age(self, law: str, gains) -> tuple[int, int]:
        from exo_control.gains import Gains

        gains = None if gains is None else Gains(*gains)
        return self._safe_age_gains(law, gains)

    def _safe_age_gains(self, law: str, gains) -> tuple[int, int]:
        """(the age applied, the workspace-safe age) for ``law`` with ``gains`` (None: Table 2):
        the safe age capped by max_command_age_periods, and 0 when even the undelayed loop is
        unstable somewhere (the least delay the plant can give)."""
        from .loop_stability import safe_command_age_periods

        cap = self.settings.max_command_age
        safe = safe_command_age_periods(law, self.rate, self.subject_param, gains, limit=cap)
        return max(0, min(cap, safe)), safe

    def on_law(self, data: dict) -> None:
        """The controller's law event (at its start and at every switch): the safe command age."""
        from exo_control.gains import Gains

        law = data.get("controller")
        if law not in LAW_NAMES:
            self.get_logger().error(f"ignoring a law event: controller: expected one of {LAW_NAMES}, got {law!r}")
            return
        try:
            g = data.get("gains") or {}
            gains = (float_tuple(g["kp"]), float_tuple(g["kd"])) if "kp" in g and "kd" in g else None
            if gains is not None:
                Gains(*gains)  # checks them
        except (ExoError, TypeError, ValueError) as exc:
            self.get_logger().error(f"law event: {exc}; taking the law's age with Table-2 gains")
            gains = None
        if self.stepper is not None:  # a switch: only fresh answers until the new age is known
            self.stepper.set_max_command_age(0)
        self.law, self.command_age = law, 0
        ages = self._ages.get(law) if gains is None or gains == _TABLE2 else None
        self._apply_age(law, *(ages if ages is not None else self._safe_age(law, gains)))

    def _apply_age(self, law: str, age: int, safe: int) -> None:
        """The age of ``law`` (if it is still the running one): the stepper's, and a command_age event."""
        if law != self.law:
            return
        self.command_age = age
        if self.stepper is not None:
            self.stepper.set_max_command_age(age)
        t = self.stepper.plant.t if self.stepper is not None else 0.0
        self.event("command_age", t, controller=law, max_command_age_periods=age, safe_periods=safe,
                   configured_periods=self.settings.max_command_age, control_rate_hz=self.rate)
        if safe < 0:
            self.get_logger().warning(f"{law} at {self.rate:g} Hz is unstable at some poses even without "
                                      f"delay (docs/robustness.md): only fresh commands are applied")

    def on_event(self, msg: String) -> None:
        """The gait player's ``desired_stream`` event gives the run's length; the controller's
        ``desired_stream_lost`` / ``_resumed`` say it stops / resumes answering, its ``law`` event
        the command age (real time, ``command_age_guard``)."""
        from exo_control.desired import STREAM_LOST, STREAM_RESUMED
        from exo_gait_player.stream import EVENT, DesiredStream

        try:
            event = json.loads(msg.data)
            kind = event.get("event") if isinstance(event, dict) else None
        except ValueError as exc:
            self.get_logger().error(f"ignoring an event that is not JSON: {exc}")
            return
        if kind == "law":
            if self.age_guard:
                self.on_law(event)
            return
        if kind in (STREAM_LOST, STREAM_RESUMED):
            self.controller_silent = kind == STREAM_LOST
            self._controller_presence()
            return
        if self.startup.stream_length_s is not None or kind != EVENT:
            return
        try:
            stream = DesiredStream.from_event(event)
        except (ExoError, ValueError) as exc:
            self.get_logger().error(f"ignoring the desired_stream event: {exc}")
            return
        self.startup.on_stream_length(stream.cycles * stream.period_s)
        self.get_logger().info(f"desired stream: {stream.cycles} cycle(s) of {stream.period_s:.3f} s "
                               f"from {stream.source[:60]!r}")
        self._try_start()

    def _try_start(self) -> None:
        """Start once :class:`exo_sim.startup.Startup` has a plan (real time: at once, as the first
        sample comes just before phase 0); a start-up that timed out ends the node."""
        if self.stepper is not None or self.finished:
            return
        plan = self.startup.poll(time.monotonic(), self._missing(), self.count_publishers(DESIRED))
        if self.startup.failure is not None:
            self._fail(self.startup.failure)
        elif plan is not None and self._prepare(plan):
            self.start()

    def _fail(self, message: str) -> None:
        self.get_logger().error(message)
        self.exit_code = EXIT_ERROR
        self.finish_wall = time.monotonic()

    def _prepare(self, plan: StartPlan) -> bool:
        """The plant of the plan (False: it cannot be built, said so, the node ends)."""
        if plan.source is DesiredSource.STREAM:
            desired = StreamedDesired(self.buffer, self.pelvis_reference)
        else:
            from exo_gait_player.stream import played_reference

            desired = self.pelvis_reference or played_reference(self.reference_file, self.speed_m_s)
        try:
            plant = make_plant(self.plant_model, model=self.model, desired=desired, rate=self.rate,
                               max_dt=self.max_dt, offsets=self.offsets, pelvis=self.pelvis, initial=plan.initial,
                               actuator=self.actuator, engine=self.engine, coupled=self.coupled,
                               step_ratio=self.human_step_ratio)
        except ExoError as exc:
            self._fail(f"cannot start: {exc}")
            return False
        self.epoch_ns = plan.epoch_ns
        if plan.source is DesiredSource.REFERENCE and self.mode is Mode.REALTIME:
            self.epoch_ns = time.time_ns()  # no stream to follow: time 0 is now
        # The last state: the first control period at or after the run's length. The last 100 Hz
        # sample of the cycles is more than one period before it, so its torque is recorded.
        self.end_k = (int(math.ceil(plan.length_s * 1e9 / plant.period_ns - 1e-9)) if math.isfinite(plan.length_s)
                      else UNTIL_STOPPED)
        self.plant = plant
        self.get_logger().info(f"desired {plan.source.value}, time 0 at {self.epoch_ns * 1e-9:.3f} s: "
                               + (f"{plan.length_s:.3f} s, {self.end_k} control periods"
                                  if math.isfinite(plan.length_s) else "until stopped"))
        return True

    def _missing(self) -> list[str]:
        """wait_for_topics entries not satisfied yet (the clock only matters in lock-step). For the
        plant's own topics the count is of subscriptions *matched* to its publisher (what delivery
        needs: the graph can show a subscriber before the match, and a lost first state would stall
        the hand-shake); for the others, the graph's count."""
        own = {STATE: self.state_pub, CLOCK: self.clock_pub, EVENTS: self.event_pub}
        if self.human_topics is not None:
            own.update(self.human_topics.publishers())
        # the plant listens to the events topic itself (the stream's and the controller's events):
        # its own subscription is matched to its own publisher and is not one of the waited-for
        mine = {EVENTS: 1}
        missing = [f"{t}={c}" for t, c in self.wait_for
                   if not (t == CLOCK and self.mode is not Mode.LOCKSTEP)
                   and ((own[t].get_subscription_count() - mine.get(t, 0)) if t in own
                        else self.count_subscribers(t) - mine.get(t, 0)) < c]
        if self.mode is Mode.LOCKSTEP and self.cmd_sub.get_publisher_count() < 1:
            # the hand-shake needs the first answer: a publisher of the commands matched to us
            missing.append(f"a publisher of {self.cmd_topic}")
        if self.recorder_gate.missing:  # wait_for_recorder: the recorder's readers matched everyone
            missing.append(self.recorder_gate.missing)
        return missing

    def _calibrate(self) -> Calibration:
        """Real time: the plant's own cost of one period (integration, message, publish-sized
        work), measured on a copy of the plant before the run (:func:`exo_sim.startup.calibrate`)."""
        from exo_gait_player.default import default_reference

        probe = make_plant(self.plant_model, model=self.model, desired=self.pelvis_reference or default_reference(1.2),
                           rate=self.rate, max_dt=self.max_dt, offsets=self.offsets, pelvis=self.pelvis,
                           actuator=self.actuator, engine=self.engine, coupled=self.coupled,
                           step_ratio=self.human_step_ratio)
        zero = np.zeros(6)

        def one_period():
            probe.advance(zero)
            names, pos, vel, eff = probe.joint_state()
            self.encoder.encode(0, pos, vel, eff)

        return calibrate(one_period, 1.0 / self.rate, SUSTAINABLE_SHARE)

    def start(self) -> None:
        extra = {}
        epoch_s = 0.0
        if self.mode is Mode.REALTIME:
            self._apply_realtime()
            extra = (self.calibration or self._calibrate()).to_dict()
            self._cpu_at_start = realtime.CpuTimes.now()
            epoch_s = time.monotonic() + (self.epoch_ns - time.time_ns()) * 1e-9
        flow = self.mode is Mode.LOCKSTEP and self.count_publishers(PROGRESS) > 0
        self.stepper = Stepper(self.plant, self.settings, self, self.end_k, self.epoch_ns, epoch_s, flow)
        if self.direct is not None:  # a composed controller answers after each call (exo_bringup.direct)
            self.stepper = self.direct.guard(self.stepper)
        self.stepper.on_controller(self.controller_alive(), time.monotonic())
        self.stepper.set_max_command_age(self.command_age)
        self.event("started", 0.0, mode=self.mode.value, subject=self.model.subject.name,
                   control_rate_hz=self.rate, initial_offset_deg=self.offsets.tolist(), seed=self.seed,
                   pelvis=self.pelvis, end_s=(self.end_k * self.plant.period_ns * 1e-9 if self.end_k < UNTIL_STOPPED
                                              else None), epoch_ns=self.epoch_ns,
                   effort_convention=EFFORT_CONVENTION.value, flow_control=self.stepper.flow_control,
                   max_command_age_periods=self.command_age, command_age_guard=self.age_guard,
                   controller=self.law,
                   safe_torque=self.settings.safe_torque.value,
                   torque_bandwidth_hz=self.actuator.torque_bandwidth_hz if self.actuator.filtered else None,
                   armature_kg_m2=list(self.actuator.armature_kg_m2), engine=self.plant.engine,
                   realtime=self.rt_report.to_dict() if self.rt_report is not None else None,
                   direct_controller=self.direct is not None,
                   plant_model=self.plant_model,
                   human=(self.coupled.params.to_dict() | {"source": self.coupled.params.source,
                                                           "rk4_substeps": self.plant.sub}
                          if self.coupled is not None else None))
        if extra:
            self.event("calibration", 0.0, **extra)
            if not extra["sustainable"]:
                self.get_logger().warning(
                    f"real time at {self.rate:g} Hz is more than this machine sustains: one period costs "
                    f"the plant {extra['period_cost_us']:.0f} us of {extra['period_us']:.0f} us")
        self.stepper.start(time.monotonic())
        self._sync_pacer()

    # ------------------------------------------------------------------ inputs
    def on_command(self, data: bytes) -> None:
        """A command (serialized JointState: effort by joint name, stamp = the state it answers)."""
        if self.direct is not None:
            return  # the composed controller's commands come by direct call (exo_bringup.direct)
        self.take_command(data)

    def take_command(self, data: bytes) -> None:
        """A command's bytes, from the subscription or a composed controller's direct link."""
        try:
            view = self.cmd_decoder.decode(data)
            idx = self.cmd_names.index(view.names)
            if len(view.effort) != len(view.names):
                raise ValueError(f"expected {len(view.names)} efforts (one per name), got {len(view.effort)}")
            tau = np.asarray(view.effort, dtype=float)[idx]
            if not all_finite(tau):
                raise ValueError(f"expected finite torques, got {tau.tolist()}")
        except (ExoError, ValueError) as exc:
            if self.stepper is not None:
                self.stepper.on_bad_command()
            self.get_logger().error(f"ignoring command on {self.cmd_topic}: {exc}", throttle_duration_sec=1.0)
            return
        if self.stepper is None:
            return
        self.stepper.on_command(view.stamp_ns or None, tau, time.monotonic())
        self._sync_pacer()

    def on_liveliness(self, info) -> None:
        """The controller's liveliness changed (alive_count: live writers on its alive topic). Fast
        DDS never asserts a writer's automatic liveliness to a reader of the same participant, so
        a controller composed into this process "expires" one lease after its start: its liveliness
        then says nothing (it lives as long as this process), and its commands publisher counts."""
        self.alive_count = info.alive_count
        if info.alive_count == 0 and self._alive_writer_in_process():
            self.alive_count = None
        self.get_logger().info(f"controller liveliness: {info.alive_count} alive, {info.not_alive_count} not alive"
                               + (" (in this process)" if self.alive_count is None else ""))
        self._controller_presence()

    def _alive_writer_in_process(self) -> bool:
        """A writer of the alive topic in this process's DDS participant (the same GUID prefix, the
        first 12 bytes of an endpoint's GID, as one of our own endpoints)."""
        topic = controller_alive_topic(self.controller_name)
        ours = {bytes(i.endpoint_gid[:12]) for i in self.get_subscriptions_info_by_topic(topic)
                if i.node_name == self.get_name()}
        return any(bytes(i.endpoint_gid[:12]) in ours for i in self.get_publishers_info_by_topic(topic))

    def controller_alive(self) -> bool:
        """The controller is alive and answering: its DDS liveliness if it offers one, else its
        commands publisher in the graph; and it has not said it stopped answering."""
        if self.controller_silent:
            return False
        if self.alive_count is not None:
            return self.alive_count > 0
        return self.cmd_sub.get_publisher_count() > 0

    def _controller_presence(self) -> None:
        if self.stepper is not None:
            self.stepper.on_controller(self.controller_alive(), time.monotonic())
            self._sync_pacer()

    def on_progress(self, msg: TimeReference) -> None:
        if self.stepper is not None:
            self.stepper.on_progress(stamp_ns(msg.time_ref), time.monotonic())

    def on_watchdog(self) -> None:
        if self.stepper is None:
            self._try_start()
            return
        self._controller_presence()
        self.stepper.on_watchdog(time.monotonic())  # real time: the pacer's ticks only (Stepper.on_watchdog)
        self._sync_pacer()

    def _apply_realtime(self) -> None:
        """The process measures (once per process; a composed controller may have applied them),
        before the calibration so that it measures the period under them; one warning line for
        what did not apply (the run goes on)."""
        if self.rt_settings is None or self.rt_report is not None:
            return
        self.rt_report, self.gc_guard = realtime.apply_once(self.rt_settings, self.get_name())
        msg = self.rt_report.message()
        if msg:
            self.get_logger().warning(msg)

    def on_pace(self) -> None:
        if self.stepper is not None:
            self.stepper.on_timer(time.monotonic())
            self._sync_pacer()

    def _sync_pacer(self) -> None:
        """A control-period tick while the stepper paces (real time, or lock-step on the safe
        torque): the first one period after the next period boundary (real time; lock-step: one
        period from now), then one per period on the same phase (:meth:`spin`)."""
        want = self.stepper is not None and self.stepper.needs_pacer
        if want and self.pace_at is None:
            now = time.monotonic()
            self.pace_at = now + self.stepper.pacer_delay(now) + self.pace_period
        elif not want and self.pace_at is not None:
            self.pace_at = None

    def spin(self, executor) -> None:
        """One iteration of the process's loop (:func:`exo_ros_common.node_main.run` calls a node's
        own ``spin``; the composed controller has none): the executor's events until the next
        pacing tick is due (:attr:`pace_at`), then the tick, in this thread.

        Why not an rclpy timer at the control rate: the executor's timers run in a thread of their
        own that wakes every period to hand each tick to this one (two wake-ups per period, and
        that thread's CPU; ``bench/bench_graph.py --period-cpu``). Ticks keep the phase they
        started on; a tick that comes late is followed by the next one due after it (no burst),
        as an rclpy timer skips the ticks it missed."""
        due = self.pace_at
        if due is None:
            executor.spin_once(timeout_sec=0.1)
            return
        wait = due - time.monotonic()
        if wait > 0:
            executor.spin_once(timeout_sec=wait)
            due = self.pace_at
            if due is None or time.monotonic() < due:
                return  # an event came first (or the pacing stopped)
        self.pace_at = next_tick(due, time.monotonic(), self.pace_period)
        self.on_pace()

    @property
    def finished(self) -> bool:
        return self.finish_wall is not None

    def close(self) -> None:
        """On a stop signal mid-run: the ``finished`` event says so (then the node exits 0)."""
        if self.stepper is not None and not self.stepper.finished:
            self.stepper.abort(time.monotonic(), EndReason.STOPPED)


def _done(node: PlantSimulator) -> bool:
    return node.finished


def main(args=None) -> int:
    return run(PlantSimulator, args, done=_done)


if __name__ == "__main__":
    raise SystemExit(main())
