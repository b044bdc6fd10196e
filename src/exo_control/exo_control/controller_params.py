"""The controller node's parameters (ROS-free: the node, exo-bringup and the launch file read
this one table). Defaults and units as in ``config/controller.yaml`` (the paper's Table 2)."""

from __future__ import annotations

from exo_dynamics.joints import JOINT_NAMES
from exo_ros_common.params import NodeParameters, ParamSpec, integer, number, one_of, permutation_of, vector
from exo_ros_common.realtime import parameter_specs as realtime_specs

from .desired import ReferenceMode
from .gains import KD_MAX, KP_MAX, NODE, TABLE2_KD, TABLE2_KP, TORQUE_LIMIT_MAX, Gains, read_ros_parameters
from .laws import LAW_NAMES


CONTROLLER = NodeParameters(
    node="exo_controller", executable="exo-controller", package="exo_control",
    module="exo_control.entry:controller", params_file="controller.yaml", specs=(
        ParamSpec("controller", "ct", "control law: pd | pd_g | ct | adaptive | sliding_mode (changeable at run time)",
                  one_of(*LAW_NAMES), read_only=False),
        ParamSpec("joints", list(JOINT_NAMES), "joint order of the effort command array", permutation_of(JOINT_NAMES)),
        ParamSpec("kp", TABLE2_KP, "proportional gains, N m/rad (joints order; changeable at run time)",
                  vector(6, lo=0.0, lo_open=True, hi=KP_MAX, unit="N m/rad", names=JOINT_NAMES), read_only=False),
        ParamSpec("kd", TABLE2_KD, "derivative gains, N m s/rad (joints order; changeable at run time)",
                  vector(6, lo=0.0, lo_open=True, hi=KD_MAX, unit="N m s/rad", names=JOINT_NAMES), read_only=False),
        ParamSpec("torque_limit", [0.0] * 6, "per-joint torque saturation, N m; 0 = none (changeable at "
                  "run time)", vector(6, lo=0.0, hi=TORQUE_LIMIT_MAX, unit="N m", names=JOINT_NAMES),
                  read_only=False),
        ParamSpec("adaptive_time_constant_cycles", 1.0, "adaptive law: adaptation time constant of every "
                  "parameter alone, in cycles of the nominal gait (Gamma's rule, exo_control.laws.adaptive)",
                  number(lo=0.0, lo_open=True, unit="cycles")),
        ParamSpec("adaptive_armature_max_kg_m2", [0.2, 0.2, 0.2], "adaptive law: upper bound of the estimated "
                  "armature, hip, knee, ankle (both sides), kg m^2", vector(3, lo=0.0, unit="kg m^2")),
        ParamSpec("sliding_mode_mismatch_percent", 30.0, "sliding-mode law: the stated model mismatch its gain "
                  "K covers (every mass, length and inertia factor within +/- this), %",
                  number(lo=0.0, hi=99.999, unit="%")),
        ParamSpec("sliding_mode_armature_bound_kg_m2", [0.1, 0.1, 0.1], "sliding-mode law: the unknown armature "
                  "its gain K covers, hip, knee, ankle (both sides), kg m^2", vector(3, lo=0.0, unit="kg m^2")),
        ParamSpec("subject", "M01", "the controller's model: preset or subject YAML"),
        ParamSpec("exoskeleton", True, "include the exoskeleton masses in the model"),
        ParamSpec("pelvis", "held", "held | prescribed: compensate the reference's pelvis vertical motion "
                  "(computed torque)", one_of("held", "prescribed")),
        ParamSpec("reference_mode", "hermite", "how the desired stream is evaluated at a state's time: hermite "
                  "(cubic Hermite between the samples) | fd (finite differences) | exact | hold (the analytic "
                  "reference of reference_file / speed_m_s, phase 0 at the stream's first sample)",
                  one_of(*[m.value for m in ReferenceMode])),
        ParamSpec("stream_timeout_s", 0.05, "real time, the stream late: hold the newest desired sample for at most "
                  "this long past it, then publish no command (the plant's safe torque), s",
                  number(lo=0.0, hi=10.0, unit="s")),
        ParamSpec("reference_file", "", "exact / hold modes and the prescribed pelvis: the player's reference "
                  "file (empty = the embedded normative model at speed_m_s)"),
        ParamSpec("speed_m_s", 1.2, "exact / hold modes and the prescribed pelvis: the embedded model's walking "
                  "speed (the player's), m/s", number(lo=0.1, hi=3.0, unit="m/s")),
        ParamSpec("delay_periods", 0, "actuator delay: each command is published this many states after the state "
                  "it was computed from (zero torque before the first), control periods", integer(lo=0, hi=1000)),
        ParamSpec("position_noise_sd_rad", 0.0, "sensor noise: SD of the Gaussian noise added to the joint angles the "
                  "law sees, rad", number(lo=0.0, hi=1.0, unit="rad")),
        ParamSpec("velocity_noise_sd_rad_s", 0.0, "sensor noise: SD of the Gaussian noise added to the joint rates "
                  "the law sees, rad/s", number(lo=0.0, hi=100.0, unit="rad/s")),
        ParamSpec("noise_seed", 0, "seed of the sensor noise (the offline runner's --noise-seed)", integer(lo=0)),
        ParamSpec("noise_trial", 0, "the offline trial whose noise (and random model mismatch) this run draws "
                  "(row seed (0, trial))", integer(lo=0)),
        ParamSpec("controller_mass_error", 0.0, "model mismatch: every segment mass of the controller's model x "
                  "(1 + this), dimensionless, > -1 (exo_control.mismatch)", number(lo=-1.0, lo_open=True)),
        ParamSpec("controller_mass_scale", [1.0, 1.0, 1.0], "model mismatch: the controller's thigh, shank, foot "
                  "mass x these factors (both sides alike)", vector(3, lo=0.0, lo_open=True)),
        ParamSpec("controller_length_scale", [1.0, 1.0, 1.0], "model mismatch: the controller's thigh, shank, foot "
                  "length (and centre-of-mass distance) x these factors", vector(3, lo=0.0, lo_open=True)),
        ParamSpec("controller_inertia_scale", [1.0, 1.0, 1.0], "model mismatch: the controller's thigh, shank, foot "
                  "centroidal inertia x these factors", vector(3, lo=0.0, lo_open=True)),
        ParamSpec("controller_random_mismatch_percent", 0.0, "model mismatch: each of the nine factors also x (1 + "
                  "U(-x, x) %), drawn for the offline trial noise_trial with controller_mismatch_seed, %",
                  number(lo=0.0, hi=99.999, unit="%")),
        ParamSpec("controller_mismatch_seed", 0, "seed of the random model mismatch (exo-experiment's "
                  "--controller-mismatch-seed)", integer(lo=0)),
        ParamSpec("velocity_estimate", False, "the law sees the rate estimated from the (noisy) angles: backward "
                  "difference over one control period, then a first-order low-pass (exo_control.sensing."
                  "VelocityEstimate), instead of the measured rate"),
        ParamSpec("velocity_estimate_cutoff_hz", 0.0, "cutoff of the velocity estimate's low-pass, Hz; 0 = none "
                  "(the plain finite difference)", number(lo=0.0, unit="Hz")),
        ParamSpec("control_rate_hz", 1000.0, "control rate the velocity estimate's difference divides by (the "
                  "plant's control_rate_hz), Hz", number(lo=0.0, lo_open=True, unit="Hz")),
        ParamSpec("controller_name", "exo_controller", "topic prefix: /<controller_name>/commands"),
        ParamSpec("wait_command_subscribers", 0, "answer states only once the commands have this many matched "
                  "subscriptions (exo-bringup: 2, the plant and the recorder, so no command is published before "
                  "the recorder hears it); a start gate: once open it stays open; 0 = no wait", integer(lo=0, hi=100)),
        ParamSpec("state_every_n", 10, "publish the controller state for every n-th state (10: 100 Hz at "
                  "a 1 kHz loop, enough for live plots; each message costs the loop a DDS publish)",
                  integer(lo=1)),
        # real time (issue #20 item 3; exo_ros_common.realtime): the controller does not know the loop's
        # mode, so off by default; exo-bringup switches it on in real time
        *realtime_specs(on_by_default=False, fifo_priority=50),
        ParamSpec("rt_preallocate", True, "hot path: the command's parts, the command's bytes and the "
                  "controller state's bytes in buffers allocated before the loop (false: new arrays per state "
                  "and the controller state as an rclpy message, as before issue #20)", read_only=True),
    ))


def gains_from_file(path) -> Gains:
    """The gains of a ROS parameter file, its controller section checked against
    :data:`CONTROLLER` first (what ``exo-bringup`` refuses, ``exo-experiment --gains`` refuses
    too: an unknown parameter, an integer array, a value out of range).

    Raises
    ------
    ConfigFileError
        The file's first problem, one line (and how many more).
    """
    from exo_dynamics.errors import ConfigFileError

    from exo_dynamics.yamlio import load_yaml

    values = read_ros_parameters(path, NODE)
    data = load_yaml(path)
    if NODE not in data and f"/{NODE}" not in data:  # a /** section: the other nodes' names are theirs
        values = {k: v for k, v in values.items() if k in CONTROLLER.names}
    problems = CONTROLLER.errors(values, str(path))
    if problems:
        raise ConfigFileError(problems[0] + (f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""))
    return Gains.from_parameters(values, f"{path}: {NODE}")
