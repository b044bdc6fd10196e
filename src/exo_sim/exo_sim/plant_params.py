"""The plant simulator node's parameters (ROS-free: the node, exo-bringup and the launch file
read this one table). Defaults and units as in ``config/plant.yaml``."""

from __future__ import annotations

from exo_dynamics.joints import JOINT_NAMES
from exo_ros_common.params import (NodeParameters, ParamSpec, integer, number, one_of, wait_for_recorder_spec,
                                   parse_topic_counts, topic_counts, vector)
from exo_ros_common.realtime import parameter_specs as realtime_specs

parse_wait = parse_topic_counts  # (the plant node parses its wait_for_topics with it)
#: A lone plant (``ros2 run``, a user's own controller): start once someone listens to the states.
DEFAULT_WAIT = ["/joint_states=1"]
#: What the full graph needs (exo-bringup passes it): the controller and the recorder on the
#: states, the recorder on the clock, commands, controller state and events, the player on the clock.
GRAPH_WAIT = ["/clock=2", "/joint_states=2", "/exo_controller/commands=2",
              "/exo_controller/controller_state=1", "/exo_sim/events=1"]


def _offsets_check(v):
    if v is None or (isinstance(v, (list, tuple)) and len(v) == 0):
        return None
    ok = isinstance(v, (list, tuple)) and len(v) == 6 and all(
        isinstance(x, (int, float)) and not isinstance(x, bool) and abs(x) < 90 for x in v)
    return None if ok else f"expected 6 finite offsets in clinical degrees (|x| < 90, order {list(JOINT_NAMES)}), got {v!r}"


def _human_file_check(v):
    """The coupled plant's parameter file: readable, and every value in its documented range
    (:meth:`exo_human.HumanParams.load`; "" = the packaged ``config/human.yaml``)."""
    if not isinstance(v, str):
        return f"expected a path to a human.yaml (\"\" = config/human.yaml), got {v!r}"
    from exo_dynamics.errors import ExoError
    from exo_human import HumanParams

    try:
        HumanParams.load(v or None)
    except ExoError as exc:
        return f"expected a valid human parameter file, got {exc}"
    return None


PLANT = NodeParameters(
    node="plant_simulator", executable="exo-plant", package="exo_sim", module="exo_sim.entry:plant",
    params_file="plant.yaml", specs=(
        ParamSpec("plant_model", "rigid", "rigid (the paper's model: one rigid body per segment) | coupled "
                  "(exo_human: human leg and exoskeleton joined by visco-elastic cuffs; its parameters in "
                  "human_file)", one_of("rigid", "coupled")),
        ParamSpec("human_file", "", "coupled: the cuff, misalignment, passive-moment, joint-damping and "
                  "human_effort parameters (units and ranges in the file); \"\" = config/human.yaml",
                  _human_file_check),
        ParamSpec("human_step_ratio", 1.0, "coupled: h x max_rate of its RK4 sub-steps (exo_human.CoupledSettings."
                  "step_ratio; RK4 is stable to about 2.8)", number(lo=0.0, lo_open=True, hi=2.5)),
        ParamSpec("mode", "lockstep", "lockstep (simulated time, deterministic) | realtime (wall clock)",
                  one_of("lockstep", "realtime")),
        ParamSpec("subject", "M01", "the simulated subject: preset (M01 M02 P01 P02 P03) or subject YAML path"),
        ParamSpec("exoskeleton", True, "include the exoskeleton component masses"),
        ParamSpec("control_rate_hz", 1000.0, "torque loop rate, Hz", number(lo=1.0, hi=20000.0, unit="Hz")),
        ParamSpec("max_plant_dt", 1e-3, "largest RK4 sub-step within a control period, s",
                  number(lo=0.0, lo_open=True, hi=0.01, unit="s")),
        ParamSpec("initial_offset_deg", None, "initial offsets l_hip..r_ankle, clinical deg; unset = uniform "
                  "+/-5 deg drawn with `seed` (trial 0 of the offline runner)", _offsets_check,
                  dynamic_typing=True),
        ParamSpec("seed", 0, "seed of the initial offsets", integer(lo=0)),
        ParamSpec("torque_bandwidth_hz", 0.0, "actuator: cutoff of the first-order lag of the applied torque "
                  "behind the command, Hz; 0 = none (the paper's ideal actuator)", number(lo=0.0, unit="Hz")),
        ParamSpec("armature_kg_m2", [0.0] * 6, "actuator: motor reflected inertia N^2 J added to each joint "
                  "(order l_hip..r_ankle), kg m^2; presets in config/actuators.yaml (exo-bringup --armature NAME)",
                  vector(6, lo=0.0, unit="kg m^2", names=JOINT_NAMES)),
        ParamSpec("pelvis", "held", "held | prescribed (the reference's pelvis vertical motion)",
                  one_of("held", "prescribed")),
        ParamSpec("duration_s", 0.0, "length of the run, s; 0 = the gait player's cycles (its desired_stream "
                  "event) with a desired stream, until stopped without one", number(lo=0.0, unit="s")),
        ParamSpec("desired_source", "auto", "stream (the first /desired_joint_states sample is time 0 and the "
                  "initial desired state) | reference (no stream: the embedded model at speed_m_s, or "
                  "reference_file, from time 0) | auto (stream if the topic has a publisher once wait_for_topics "
                  "hold, else reference)", one_of("auto", "stream", "reference")),
        ParamSpec("reference_file", "", "prescribed pelvis, or desired_source reference: the player's reference "
                  "file (empty = the embedded normative model at speed_m_s)"),
        ParamSpec("speed_m_s", 1.2, "prescribed pelvis, or desired_source reference: the embedded model's walking "
                  "speed (the player's), m/s",
                  number(lo=0.1, hi=3.0, unit="m/s")),
        ParamSpec("command_timeout_s", 0.5, "lock-step: wall time without the answer to a state, the controller "
                  "gone (no liveliness), before the safe torque; real time: stall length announced as "
                  "command_timeout, s", number(lo=0.0, lo_open=True, unit="s")),
        ParamSpec("first_command_timeout_s", 30.0, "lock-step: the same for the run's first state (the "
                  "controller's start on a loaded machine), s", number(lo=0.0, lo_open=True, unit="s")),
        ParamSpec("live_command_timeout_s", 30.0, "lock-step: wall time without the answer while the controller "
                  "is alive, before the safe torque (a live controller that never answers), s",
                  number(lo=0.0, lo_open=True, unit="s")),
        ParamSpec("max_command_age_periods", 1, "real time: oldest command applied, in control periods "
                  "(1: one period of delay); with command_age_guard, an upper bound", integer(lo=0, hi=100)),
        ParamSpec("command_age_guard", True, "real time: lower max_command_age_periods to the running law's "
                  "safe age at this rate and subject (stable at every pose of the workspace: "
                  "exo_study.workspace_stability.safe_command_age_periods; the law from the controller's law "
                  "event, the most cautious of the three until then)"),
        ParamSpec("safe_torque", "damping", "zero | damping (tau = -safe_damping qd): the torque when "
                  "no valid command is there", one_of("zero", "damping")),
        ParamSpec("safe_damping", 20.0, "damping of the safe torque, N m s/rad",
                  number(lo=0.0, unit="N m s/rad")),
        ParamSpec("controller_name", "exo_controller", "topic prefix of the commands: /<name>/commands"),
        ParamSpec("wait_for_topics", DEFAULT_WAIT, "topic=count: subscriber counts to wait for before starting",
                  topic_counts()),
        wait_for_recorder_spec(),
        ParamSpec("startup_timeout_s", 60.0, "give up waiting for the reference and the subscribers, s",
                  number(lo=0.0, lo_open=True, unit="s")),
        ParamSpec("executor", "events", "events (rclpy EventsExecutor) | single", one_of("events", "single")),
        ParamSpec("engine", "compiled", "integration of a period: compiled (numba, the offline runner's "
                  "kernel arithmetic; pelvis held; the coupled plant: exo_human.compiled) | numpy (the reference "
                  "path); the same states to rounding",
                  one_of("compiled", "numpy")),
        ParamSpec("clock_period_s", 0.01, "lock-step: publish /clock when the simulated time is a multiple "
                  "of this (0.01 = 100 Hz, the desired stream's rate; 0 = every control period), s",
                  number(lo=0.0, unit="s")),
        ParamSpec("record_window_steps", 200, "lock-step flow control: the most states published and not yet "
                  "acknowledged by the recorder (fewer than the publishers' 1000-message queues); 0 = off",
                  integer(lo=0, hi=900)),
        ParamSpec("record_timeout_s", 10.0, "wall time to wait for a silent recorder before going on without "
                  "flow control, s", number(lo=0.0, lo_open=True, unit="s")),
        # real time (issue #20 item 3; exo_ros_common.realtime): applied in mode realtime only
        *realtime_specs(on_by_default=True, fifo_priority=50),
        ParamSpec("rt_preallocate", True, "hot path: serialise the states into a buffer allocated before the "
                  "loop (false: a new message per state, as before issue #20)", read_only=True),
        ParamSpec("rt_direct", True, "composed with its controller (exo-plant-controller): each state goes to "
                  "the controller and its command back by a direct call in the same callback (no DDS round "
                  "trip in the period; the topics are published as before); false: through DDS",
                  read_only=True),
    ))
