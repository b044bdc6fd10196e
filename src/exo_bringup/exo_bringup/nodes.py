"""The node set of the stack, once: what ``exo-bringup`` starts, in which order it starts and
stops them, and every node's parameter table (the launch file reads this too).

Start order: the recorder first (it must hear everything), then the controller and the gait
player, the plant last (it starts stepping once everyone is connected). Stop order: the plant
first (it ends the run), then the player and the controller, the recorder last (it takes what is
still queued, then finishes the bag).

Processes (:func:`processes`): with ``compose`` (exo-bringup's default) the plant and the controller in
one process (:data:`PLANT_AND_CONTROLLER`, ``exo-plant-controller``: manual composition on one
executor), else one per node (``--separate``). A process stops at the first stage that names one of its nodes, so the composed
process stops with the plant, and the controller ends with it.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path

from exo_bag.recorder_params import RECORDER
from exo_control.controller_params import CONTROLLER
from exo_gait_player.player_params import PLAYER
from exo_ros_common.params import NodeParameters
from exo_sim.plant_params import GRAPH_WAIT, PLANT

#: Every node, in start order.
NODES: tuple[NodeParameters, ...] = (RECORDER, CONTROLLER, PLAYER, PLANT)
#: Stop order, in stages (the nodes of a stage are stopped together).
STOP_ORDER: tuple[tuple[str, ...], ...] = ((PLANT.node,), (PLAYER.node, CONTROLLER.node), (RECORDER.node,))
BY_NAME = {n.node: n for n in NODES}
__all__ = ["BY_NAME", "CONTROLLER", "NODES", "PLANT", "PLANT_AND_CONTROLLER", "PLAYER", "RECORDER", "STOP_ORDER",
           "NodeProcess", "RunChoices", "processes", "run_parameters"]


@dataclass(frozen=True)
class NodeProcess:
    """One process of the graph and the nodes it holds.

    Attributes
    ----------
    name : str
        The process's name (a single node's: the node's name; logs and outcomes are keyed by it).
    executable, package : str
        Console script / ``ros2 run`` executable and its package.
    module : str
        ``<pkg>.entry:<name>``: what ``python -m <pkg>.entry <name>`` runs.
    nodes : tuple of NodeParameters
        Its nodes, the lead first (the process ends with it).
    """

    name: str
    executable: str
    package: str
    module: str
    nodes: tuple[NodeParameters, ...]

    @classmethod
    def single(cls, table: NodeParameters) -> "NodeProcess":
        """The process of one node (its own executable)."""
        return cls(table.node, table.executable, table.package, table.module, (table,))

    @property
    def node_names(self) -> tuple[str, ...]:
        return tuple(t.node for t in self.nodes)


#: The plant and the controller in one process (exo_bringup.composed, manual composition).
PLANT_AND_CONTROLLER = NodeProcess("plant_simulator+exo_controller", "exo-plant-controller", "exo_bringup",
                                   "exo_bringup.entry:plant_controller", (PLANT, CONTROLLER))


def processes(compose: bool = False) -> tuple[NodeProcess, ...]:
    """The graph's processes in start order: one per node, or (``compose``) the recorder, the gait
    player, then the plant and the controller in one process (where the plant starts: last)."""
    if not compose:
        return tuple(NodeProcess.single(t) for t in NODES)
    held = set(PLANT_AND_CONTROLLER.node_names)
    return tuple(NodeProcess.single(t) for t in NODES if t.node not in held) + (PLANT_AND_CONTROLLER,)


@dataclass(frozen=True)
class RunChoices:
    """One run's choices: ``exo-bringup``'s options and the launch file's arguments (both
    built from this one dataclass; :func:`run_parameters` turns it into node parameters).

    SI units; ``trajectory`` is a processed reference file (empty: the embedded normative model
    at ``speed_m_s``); ``controller_subject`` empty means the plant's ``subject``;
    ``initial_offset_deg`` empty means the seeded offsets; the disturbances (actuator delay,
    sensor noise, saturation) are the controller's (:mod:`exo_control.sensing`), the actuator's
    torque bandwidth (0: none) and armature (empty: none) the plant's, as the offline runner's
    options of the same names. ``velocity_estimate_hz`` is the controller's velocity estimate
    from the angles (:class:`exo_control.sensing.VelocityEstimate`): 0 none (the measured rate),
    a low-pass cutoff in Hz, or inf (the plain finite difference); exo-experiment's
    ``--velocity-estimate``. The ``controller_*`` mismatch fields are the controller's model mismatch
    (:class:`exo_control.mismatch.ModelMismatch`; scales: thigh, shank, foot, empty = 1 1 1; the
    random draw is the offline trial 0's), exo-experiment's options of the same names.
    ``compose``: the plant and the controller in one process (:func:`processes`; the default,
    False: one process per node); no parameter of any node changes.
    """

    controller: str = "ct"
    mode: str = "lockstep"
    subject: str = "M01"
    controller_subject: str = ""
    trajectory: str = ""
    speed_m_s: float = 1.2
    cycles: int = 1
    seed: int = 0
    control_rate_hz: float = 1000.0
    pelvis: str = "held"
    reference_mode: str = "hermite"
    initial_offset_deg: tuple = ()
    realtime_lead_s: float = 1.0
    delay_periods: int = 0
    position_noise_sd_rad: float = 0.0
    velocity_noise_sd_rad_s: float = 0.0
    noise_seed: int = 0
    torque_limit_nm: tuple = ()
    torque_bandwidth_hz: float = 0.0
    armature_kg_m2: tuple = ()
    velocity_estimate_hz: float = 0.0
    controller_mass_error: float = 0.0
    controller_mass_scale: tuple = ()
    controller_length_scale: tuple = ()
    controller_inertia_scale: tuple = ()
    controller_random_mismatch_percent: float = 0.0
    controller_mismatch_seed: int = 0
    bag_dir: str = ""
    compose: bool = True
    #: the plant (exo_sim.coupled_plant.PLANT_MODELS): rigid (the paper's) | coupled (exo_human);
    #: human_file: the coupled plant's parameters ("" = config/human.yaml)
    plant_model: str = "rigid"
    human_file: str = ""

    @classmethod
    def field_types(cls) -> dict[str, type]:
        """name -> the type a launch argument's text converts to."""
        conv = {"str": str, "float": float, "int": int, "tuple": tuple, "bool": bool}
        return {f.name: conv[f.type if isinstance(f.type, str) else f.type.__name__] for f in fields(cls)}


#: Real time: the player publishes each sample this long before its time (lock-step: the player's
#: default, 20 ms, as the simulated clock waits for everyone).
REALTIME_LOOKAHEAD_S = 0.1


def recorder_publishers(coupled: bool) -> list[str]:
    """The recorder's ``wait_for_publishers`` for exo-bringup's graph: one publisher of each stream
    (the player's desired samples; the plant's clock, states and, coupled, the human topics; the
    controller's commands, controller state and law state). The events and parameter events have
    several publishers: their latched history, or what the recorder discovers, covers them."""
    from exo_ros_common.topics import (CLOCK, DESIRED, STATE, commands_topic, controller_state_topic,
                                       human_topics, law_state_topic)

    topics = [DESIRED, CLOCK, STATE, commands_topic(), controller_state_topic(), law_state_topic()]
    if coupled:
        topics += list(human_topics())
    return [f"{t}=1" for t in topics]


def run_parameters(c: RunChoices) -> dict[str, dict]:
    """The run's parameters as ``{node name: {parameter: value}}``: the last parameter file of
    every node, after its ``config/<node>.yaml``."""
    lockstep = c.mode == "lockstep"
    reference = {"reference_file": str(Path(c.trajectory).resolve())} if c.trajectory else {
        "speed_m_s": float(c.speed_m_s)}
    # the first samples must reach the plant (its time 0 and initial state), the controller and the
    # recorder: the player starts the run only once all three are matched
    player = {"use_sim_time": lockstep, "cycles": int(c.cycles), "wait_for_topics": ["/desired_joint_states=3"],
              **reference}
    if not lockstep:  # real time: phase 0 once the plant, controller and recorder listen, + the lead
        player["realtime_lead_s"] = float(c.realtime_lead_s)
        player["lookahead_s"] = REALTIME_LOOKAHEAD_S  # a player late by tens of ms on a busy machine
        # the stream is in the loop: the process measures, below the plant's and the controller's priority
        player["rt_measures"] = True  # priority: config/gait_player.yaml (40)
        # the plant starts its clock at phase 0: everything it waits for must be there first
        player["wait_for_topics"] += [w for w in GRAPH_WAIT if not w.startswith("/clock")]
    # the full graph's needs (a lone plant's defaults start on less): everyone subscribed, and
    # time 0 from the player's stream
    plant = {"mode": c.mode, "subject": c.subject, "control_rate_hz": float(c.control_rate_hz),
             "seed": int(c.seed), "pelvis": c.pelvis, "wait_for_topics": list(GRAPH_WAIT),
             "desired_source": "stream", **reference}
    recorder_topics = None
    if c.plant_model != "rigid":  # the coupled plant's outputs: recorded, and waited for like the states
        from exo_ros_common.topics import DEFAULT_TOPICS, human_topics

        plant.update(plant_model=c.plant_model, human_file=str(Path(c.human_file).resolve()) if c.human_file else "")
        plant["wait_for_topics"] += [f"{t}=1" for t in human_topics()]
        recorder_topics = [f"{t}={ty}" for t, ty in {**DEFAULT_TOPICS, **human_topics()}.items()]
    if c.initial_offset_deg:
        plant["initial_offset_deg"] = [float(x) for x in c.initial_offset_deg]
    if c.torque_bandwidth_hz:
        plant["torque_bandwidth_hz"] = float(c.torque_bandwidth_hz)
    if any(c.armature_kg_m2):
        plant["armature_kg_m2"] = [float(x) for x in c.armature_kg_m2]
    ctrl = {"controller": c.controller, "subject": c.controller_subject or c.subject, "pelvis": c.pelvis,
            "reference_mode": c.reference_mode, **reference,
            "wait_command_subscribers": 2}  # the plant and the recorder
    # disturbances, as the offline runner's trial 0 of condition 0 with this seed
    for name in ("delay_periods", "noise_seed"):
        if getattr(c, name):
            ctrl[name] = int(getattr(c, name))
    for name in ("position_noise_sd_rad", "velocity_noise_sd_rad_s"):
        if getattr(c, name):
            ctrl[name] = float(getattr(c, name))
    if c.velocity_estimate_hz:
        ctrl.update(velocity_estimate=True, control_rate_hz=float(c.control_rate_hz),
                    velocity_estimate_cutoff_hz=(float(c.velocity_estimate_hz)
                                                 if c.velocity_estimate_hz != float("inf") else 0.0))
    for name in ("controller_mass_error", "controller_random_mismatch_percent"):
        if getattr(c, name):
            ctrl[name] = float(getattr(c, name))
    if c.controller_mismatch_seed:
        ctrl["controller_mismatch_seed"] = int(c.controller_mismatch_seed)
    for q in ("mass", "length", "inertia"):
        if getattr(c, f"controller_{q}_scale"):
            ctrl[f"controller_{q}_scale"] = [float(x) for x in getattr(c, f"controller_{q}_scale")]
    if c.torque_limit_nm:
        ctrl["torque_limit"] = [float(x) for x in c.torque_limit_nm]
    if not lockstep:  # the controller's process measures too (exo_ros_common.realtime; the plant's follow its mode)
        ctrl["rt_measures"] = True
        if c.compose:  # nothing of the composed loop crosses DDS: its DDS threads stay on the other CPU
            plant["rt_dds_affinity"] = ctrl["rt_dds_affinity"] = False
    recorder = {"bag_dir": str(c.bag_dir), "use_sim_time": False, "nice": 0 if lockstep else 10,
                "wait_for_publishers": recorder_publishers(c.plant_model != "rigid")}
    if recorder_topics is not None:
        recorder["topics"] = recorder_topics
    # no first message before the recorder's readers have matched it (exo_bag.ready): the plant's
    # first state (and so the controller's first command) and the player's first sample
    plant["wait_for_recorder"] = player["wait_for_recorder"] = True
    return {RECORDER.node: recorder, PLAYER.node: player, CONTROLLER.node: ctrl, PLANT.node: plant}
