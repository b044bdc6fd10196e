"""``exo-bringup``: start the four nodes, run, stop them in order, report.

One run per requested controller: the recorder and the gait player start as processes of their
own, the plant simulator and the controller in one process (``exo-plant-controller``, the
default: twice the lock-step speed of separate processes; ``--separate``: four processes, one
per node, as ``ros2 run`` starts them, for faults that hit one node) with the parameter files of
``config/`` (:mod:`exo_bringup.params_files`; plus ``--params-file`` extras and
the command-line choices), on a ROS_DOMAIN_ID of their own with loopback-only discovery and a
temporary log folder. Every option, parameter file and input file is checked first, against the
nodes' own parameter tables (:mod:`exo_bringup.nodes`): a bad one is a one-line error naming the
option or file, node and parameter, and nothing is started (exit code 2).

The plant steps once everyone is connected and exits when the requested cycles are done; then
the gait player, the controller and, last, the recorder (which takes what is still queued and
finishes the bag) are stopped with SIGINT, each waited for (composed, the controller has
ended with the plant, in its process); SIGKILL only after ``--stop-timeout``
seconds, and said so. If the controller dies during a run the plant goes on with the safe
torque to the end of the run (recorded; ``--separate``); a recorder that dies is reported too. SIGINT or
SIGTERM to exo-bringup stops the nodes the same way (plant first, recorder last).

Exit code: 0 when every run finished and every node exited cleanly (a stop by a signal
included); 3 if a run diverged (after the analysis); 1 if a node failed (which one is said,
with the tail of its log); 2 for a rejected input. Each run leaves a bag in ``--bag-dir`` and,
unless ``--no-analyze``, its metrics are printed (``exo-analyze``).

On a ROS 2 Jazzy install the same graph starts with
``ros2 launch exo_bringup exo_bringup.launch.py controller:=ct``.

Examples::

    exo-bringup                               # PD, PD+G and CT on the embedded default
    exo-bringup --controller ct --cycles 3 --subject P02 --speed 1.4
    exo-bringup --mode realtime --controller pd
    exo-bringup --controller ct --separate    # four processes, one per node
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

import yaml

from exo_control.desired import ReferenceMode
from exo_dynamics.boundary import error_boundary
from exo_dynamics.ranges import RANGES, OneLineParser, Range, option, shared
from exo_control.laws import LAW_NAMES, PAPER_LAWS
from exo_ros_common import stop
from exo_sim.disturbances import ARMATURE_HELP
from exo_ros_common.params import ParameterFileError, read_parameter_file

from . import foreign
from .nodes import BY_NAME, NODES, PLANT, RECORDER, STOP_ORDER, NodeProcess, RunChoices, processes, run_parameters
from .params_files import params_file

#: Plant exit codes (exo_sim.stepping).
PLANT_DIVERGED = 3
EXIT_OK, EXIT_FAILED, EXIT_INPUT, EXIT_DIVERGED = 0, 1, 2, 3


class InputError(ValueError):
    """A rejected option, parameter file or input file (one line)."""


@dataclass
class NodeOutcome:
    """How one node process ended (``name``: the process's; ``nodes``: the nodes it held)."""

    name: str
    code: int | None = None
    how: str = ""          # "finished", "SIGINT 0.12 s", "killed after 5 s", "died"
    log: Path | None = None
    nodes: tuple[str, ...] = ()


@dataclass
class RunResult:
    controller: str
    bag_dir: Path
    wall_s: float
    nodes: dict = field(default_factory=dict)   # process name -> NodeOutcome
    interrupted: bool = False
    diverged: bool = False
    failures: list = field(default_factory=list)

    def describe(self) -> str:
        order = list(dict.fromkeys(p for stage in STOP_ORDER for n in stage for p, o in self.nodes.items()
                                   if n in o.nodes))
        return ", ".join(f"{self.nodes[n].name} exit {self.nodes[n].code} ({self.nodes[n].how})" for n in order)


def _child_setup() -> None:  # pragma: no cover - runs in the child, between fork and exec
    """Signals held (pending, not lost) until the node's stop handlers are in; and the node gets
    SIGTERM if the bringup dies, even by SIGKILL (Linux PR_SET_PDEATHSIG): no orphan nodes."""
    stop.block_for_child()
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)
    except (OSError, AttributeError):
        pass


# ---------------------------------------------------------------------------- validation
def _check_values(values: dict, node: str, where: str) -> list[str]:
    table = BY_NAME.get(node)
    if table is None:
        return [f"{where}: expected parameters of the nodes {sorted(BY_NAME)}, got a section {node!r}"]
    return table.errors(values, where)


def _param_files(args) -> dict[str, dict[str, dict]]:
    """Every parameter file to pass (config/ defaults, then ``--params-file`` extras), checked."""
    files: dict[str, dict[str, dict]] = {}
    problems = []
    paths = [params_file(t.params_file) for t in NODES] + [Path(p) for p in args.params_file]
    for path in paths:
        try:
            sections = read_parameter_file(path)
        except ParameterFileError as exc:
            raise InputError(str(exc)) from None
        for node, values in sections.items():
            if node == "**":  # wildcard: each parameter must belong to some node
                for name, v in values.items():
                    owners = [t for t in NODES if name in t.names or name == "use_sim_time"]
                    if not owners:
                        problems.append(f"{path}: /**.{name}: expected a parameter of one of the nodes, got "
                                        f"an unknown name")
                    problems += [e for t in owners for e in t.errors({name: v}, str(path))]
                continue
            problems += _check_values(values, node, str(path))
        files[str(path)] = sections
    if problems:
        raise InputError(problems[0] + (f" (and {len(problems) - 1} more problem(s))" if len(problems) > 1 else ""))
    return files


def _writable_dir(path: Path, option: str) -> None:
    if path.exists() and not path.is_dir():
        raise InputError(f"{option} {path}: expected a directory, got an existing file")
    probe = path
    while not probe.exists():
        probe = probe.parent
    if not os.access(probe, os.W_OK | os.X_OK):
        raise InputError(f"{option} {path}: expected a writable directory, got no write permission in {probe}")


def validate(args) -> dict:
    """Check everything before any node starts; return the parsed parameter files.

    Raises
    ------
    InputError
        One line: the option or file, the node and parameter, what was expected and what was given.
    """
    from exo_dynamics import ExoModel
    from exo_dynamics.errors import ExoError

    files = _param_files(args)
    for option, subject in (("--subject", args.subject), ("--controller-subject", args.controller_subject)):
        if subject:
            try:
                ExoModel.from_subject(subject)
            except (ExoError, OSError) as exc:
                raise InputError(f"{option} {subject}: {exc}") from None
    if args.trajectory:
        from exo_gait_player.reference import GaitReference

        try:
            GaitReference.load(args.trajectory)
        except (ExoError, OSError, UnicodeDecodeError, ValueError) as exc:
            raise InputError(f"--trajectory {args.trajectory}: {str(exc).splitlines()[0]}") from None
    _writable_dir(args.bag_dir, "--bag-dir")
    _armature(args)
    if args.velocity_estimate is not None:
        if not args.velocity_estimate > 0:
            raise InputError(f"--velocity-estimate: expected a low-pass cutoff > 0 Hz or inf (none), got "
                             f"{args.velocity_estimate}")
        if args.velocity_noise_sd:
            raise InputError(f"--velocity-noise-sd: expected 0 with --velocity-estimate (the law sees the rate "
                             f"estimated from the angles), got {args.velocity_noise_sd}")
    if args.plant_model == "coupled":  # what the coupled plant does not model (exo_sim.coupled_plant)
        if args.pelvis != "held":
            raise InputError(f"--pelvis: expected held with --plant-model coupled, got {args.pelvis}")
        if args.torque_bandwidth or args.armature:
            raise InputError("--torque-bandwidth / --armature: expected none with --plant-model coupled (the "
                             f"ideal actuator), got {args.torque_bandwidth or ' '.join(args.armature)}")
    elif args.human_file:
        raise InputError(f"--human-file: expected only with --plant-model coupled, got {args.human_file}")
    for option in ("timeout", "stop_timeout", "realtime_lead"):
        v = getattr(args, option)
        if not v > 0:
            raise InputError(f"--{option.replace('_', '-')}: expected seconds > 0, got {v}")
    problems = []
    for node, values in _overrides(args, LAW_NAMES[0], Path("bag")).items():
        values = {k: v for k, v in values.items() if k not in ("settings_json",)}
        problems += _check_values(values, node, "command line")
    if problems:
        raise InputError(problems[0])
    return files


# ---------------------------------------------------------------------------- one run
def _overrides(args, controller: str, bag_dir: Path) -> dict[str, dict]:
    """This run's choices as ``{node: parameters}`` (one more parameter file, the last one)."""
    return run_parameters(RunChoices(
        controller=controller, mode=args.mode, subject=args.subject, controller_subject=args.controller_subject or "",
        trajectory=args.trajectory or "", speed_m_s=float(args.speed), cycles=args.cycles, seed=args.seed,
        control_rate_hz=float(args.control_rate), pelvis=args.pelvis, reference_mode=args.reference_mode,
        initial_offset_deg=tuple(args.initial_offset_deg or ()), realtime_lead_s=float(args.realtime_lead),
        delay_periods=args.delay_periods, position_noise_sd_rad=args.position_noise_sd,
        velocity_noise_sd_rad_s=args.velocity_noise_sd, noise_seed=args.noise_seed,
        torque_limit_nm=tuple(args.torque_limit or ()), torque_bandwidth_hz=args.torque_bandwidth,
        armature_kg_m2=_armature(args), velocity_estimate_hz=args.velocity_estimate or 0.0,
        controller_mass_error=args.controller_mass_error,
        controller_mass_scale=tuple(args.controller_mass_scale or ()),
        controller_length_scale=tuple(args.controller_length_scale or ()),
        controller_inertia_scale=tuple(args.controller_inertia_scale or ()),
        controller_random_mismatch_percent=args.controller_random_mismatch,
        controller_mismatch_seed=args.controller_mismatch_seed, bag_dir=str(bag_dir), compose=args.compose,
        plant_model=args.plant_model, human_file=str(args.human_file or "")))


def _only_recorded(recorder: dict, files: dict) -> None:
    """Keep of the recorder's ``wait_for_publishers`` the topics it records, as the parameter
    files leave them (a ``--params-file`` may record fewer topics: the recorder would refuse to
    wait for one it does not record)."""
    topics = RECORDER["topics"].default
    for sections in files.values():
        topics = sections.get(RECORDER.node, {}).get("topics", topics)
    recorded = {str(e).partition("=")[0] for e in recorder.get("topics", topics)}
    recorder["wait_for_publishers"] = [w for w in recorder["wait_for_publishers"]
                                       if w.partition("=")[0] in recorded] or [""]


def _mismatch(args):
    """The controller's model mismatch of the command line (exo_control.mismatch.ModelMismatch)."""
    from exo_control.mismatch import ModelMismatch

    return ModelMismatch(args.controller_mass_error, True,
                         *(tuple(getattr(args, f"controller_{q}_scale") or (1.0,) * 3) for q in ("mass", "length", "inertia")),
                         args.controller_random_mismatch, args.controller_mismatch_seed)


def _armature(args) -> tuple[float, ...]:
    """``--armature`` as 6 inertias, kg m^2 (zeros: none)."""
    from exo_dynamics.errors import ExoError
    from exo_sim.disturbances import armature_from_words

    try:
        return armature_from_words(args.armature)
    except ExoError as exc:
        raise InputError(str(exc)) from None


def _settings(args, controller: str, files: dict, ctrl: dict) -> dict:
    """The run's settings stored in the bag."""
    from exo_control.gains import Gains
    from exo_sim.plant import EFFORT_CONVENTION

    params = {}
    for sections in files.values():
        params.update(sections.get("exo_controller", {}))
    params.update({k: v for k, v in ctrl.items() if k in ("kp", "kd", "torque_limit")})
    gains = Gains.from_parameters(params, "controller parameters")
    return {"controller": controller, "subject": args.subject, "controller_subject": ctrl["subject"],
            "mode": args.mode, "control_rate_hz": float(args.control_rate), "seed": args.seed,
            "initial_offset_deg": [float(x) for x in args.initial_offset_deg] if args.initial_offset_deg else None,
            "cycles": args.cycles, "trajectory": args.trajectory or f"normative@{args.speed:g}",
            "speed_m_s": args.speed, "pelvis": args.pelvis, "reference_mode": args.reference_mode,
            "disturbances": {"delay_periods": args.delay_periods, "position_noise_sd_rad": args.position_noise_sd,
                             "velocity_noise_sd_rad_s": args.velocity_noise_sd, "noise_seed": args.noise_seed,
                             "torque_bandwidth_hz": args.torque_bandwidth or None,
                             "armature_kg_m2": list(_armature(args)) if args.armature else None,
                             "velocity_estimate": args.velocity_estimate is not None,
                             "velocity_estimate_cutoff_hz": (args.velocity_estimate if args.velocity_estimate
                                                             not in (None, float("inf")) else None)},
            "gains": gains.to_dict(), "model_mismatch": _mismatch(args).to_dict(),
            "effort_convention": EFFORT_CONVENTION.value, "started": datetime.now().isoformat(timespec="seconds"),
            "plant_model": args.plant_model, **_human_settings(args)}


def _human_settings(args) -> dict:
    """The coupled plant's parameters as the bag stores them (nothing for the rigid plant)."""
    if args.plant_model == "rigid":
        return {}
    from exo_human import HumanParams

    params = HumanParams.load(args.human_file or None)
    return {"human": {**params.to_dict(), "source": params.source}}


class Graph:
    """The node processes of one run (each holding one or more nodes), keyed by process name;
    stopped in order (SIGKILL only as the last resort)."""

    def __init__(self, env: dict, log_dir: Path, tag: str, stop_timeout: float):
        self.env, self.log_dir, self.tag, self.stop_timeout = env, log_dir, tag, stop_timeout
        self.procs: dict[str, subprocess.Popen] = {}
        self.outcomes: dict[str, NodeOutcome] = {}

    def start(self, process: NodeProcess, param_files: list[str]) -> None:
        module, entry = process.module.split(":")
        cmd = [sys.executable, "-m", module, entry, "--ros-args"]
        for f in param_files:
            cmd += ["--params-file", f]
        log = self.log_dir / f"{self.tag}_{process.name}.log"
        with open(log, "w") as f:
            self.procs[process.name] = subprocess.Popen(
                cmd, stdout=f, stderr=subprocess.STDOUT, env=self.env, start_new_session=True,
                preexec_fn=_child_setup if sys.platform == "linux" else None)
        self.outcomes[process.name] = NodeOutcome(process.name, log=log, nodes=process.node_names)

    def process_of(self, node: str) -> str:
        """The name of the process holding ``node`` (KeyError: none started)."""
        for p, o in self.outcomes.items():
            if node in o.nodes:
                return p
        raise KeyError(f"no process of node {node!r} started")

    def outcome(self, node: str) -> NodeOutcome:
        """The outcome of the process holding ``node``."""
        return self.outcomes[self.process_of(node)]

    def poll(self) -> dict[str, int]:
        """Processes that have exited since the last call: process name -> exit code."""
        out = {}
        for name, p in self.procs.items():
            o = self.outcomes[name]
            if o.code is None and p.poll() is not None:
                o.code, o.how = p.returncode, "exited by itself"
                out[name] = p.returncode
        return out

    def stop(self, *nodes: str) -> None:
        """SIGINT to the processes of these nodes together (a process once, whichever of its
        nodes is named), wait up to the stop timeout, SIGKILL as the last resort (said so)."""
        t0 = time.monotonic()
        live = []
        names = dict.fromkeys(p for p, o in self.outcomes.items() for n in nodes if n in o.nodes)
        for name in names:
            p, o = self.procs.get(name), self.outcomes.get(name)
            if p is None or o.code is not None:
                continue
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
            live.append(name)
        for name in live:
            p, o = self.procs[name], self.outcomes[name]
            try:
                p.wait(timeout=max(0.0, t0 + self.stop_timeout - time.monotonic()))
                o.code, o.how = p.returncode, f"stopped by SIGINT in {time.monotonic() - t0:.2f} s"
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
                o.code, o.how = -9, f"KILLED: no exit within {self.stop_timeout:g} s of SIGINT"

    def stop_all(self) -> None:
        """In STOP_ORDER's stages: the plant, then the player and the controller, the recorder last
        (a composed plant and controller: with the plant's stage)."""
        for stage in STOP_ORDER:
            self.stop(*stage)

    def kill_all(self) -> None:
        for name, p in self.procs.items():
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                p.wait()
                o = self.outcomes[name]
                if o.code is None:
                    o.code, o.how = -9, "KILLED (the bringup was ending)"


def run_graph(controller: str, bag_dir: Path, args, files: dict, log_dir: Path, env: dict,
              observer: Observer) -> RunResult:
    """One run of the four-node graph, stopped in order; the outcome of every node."""
    settings = json.dumps(_settings(args, controller, files, _overrides(args, controller, bag_dir)["exo_controller"]))
    run_params = log_dir / f"{controller}_run_parameters.yaml"

    def write_run_params() -> None:
        # this run's choices, as the last parameter file; written again once the recorder is
        # up, so that a real-time phase 0 (now + --realtime-lead) is counted from then
        overrides = _overrides(args, controller, bag_dir)
        overrides["recorder"]["settings_json"] = settings
        _only_recorded(overrides["recorder"], files)
        run_params.write_text(yaml.safe_dump({n: {"ros__parameters": v} for n, v in overrides.items()},
                                             sort_keys=False))

    write_run_params()
    extra = [str(Path(p).resolve()) for p in args.params_file]
    graph = Graph(env, log_dir, controller, args.stop_timeout)
    result = RunResult(controller, bag_dir, 0.0, graph.outcomes)
    t0 = time.monotonic()
    plant = next(p.name for p in processes(args.compose) if PLANT in p.nodes)
    # a foreign graph on the domain (another run, a publisher on our topics) refuses the run
    watch = foreign.GraphWatch.start(env, log_dir / f"{controller}_graph_watch.log",
                                     {n: 1 for p in processes(args.compose) for n in p.node_names})
    try:
        found = watch.wait_ready(args.timeout, stop.requested)
        if found:
            result.failures.append(f"refused: {found}")
            return result
        if stop.requested():  # before any node started: nothing to stop
            result.interrupted = True
            return result
        for process in processes(args.compose):
            graph.start(process, [*(str(params_file(t.params_file)) for t in process.nodes), *extra, str(run_params)])
            if RECORDER in process.nodes:  # the recorder hears everything the others publish, from their start
                _wait_recording(graph, observer, args.timeout)
                write_run_params()
        (log_dir / f"{controller}_pids.txt").write_text(  # node=PID (nodes of one process: the same PID)
            "".join(f"{n}={graph.procs[p].pid}\n" for p, o in graph.outcomes.items() for n in o.nodes))
        deadline = time.monotonic() + args.timeout
        while True:
            dead = {n: c for n, c in graph.poll().items() if n != plant}
            for name, code in dead.items():
                result.failures.append(f"{name} died during the run (exit {code})")
            if dead and (graph.process_of(RECORDER.node) in dead or not observer.plant_started()):
                print(f"exo-bringup: {controller}: {', '.join(dead)} died "
                      f"{'before the run started' if not observer.plant_started() else '(no recording)'}; "
                      f"stopping the run", file=sys.stderr, flush=True)
                break
            for name, code in dead.items():
                # the controller or the player died: the plant goes on (safe torque) to the end
                # of its run, which the bag records; the failure is reported afterwards
                print(f"exo-bringup: {controller}: {name} died (exit {code}); the plant goes on to "
                      f"the end of the run", file=sys.stderr, flush=True)
            found = watch.problem()
            if found:
                result.failures.append(f"stopped: {found}; the bag may hold its messages")
                break
            if graph.outcomes[plant].code is not None:
                graph.outcomes[plant].how = "finished the run" if graph.outcomes[plant].code in (
                    0, PLANT_DIVERGED) else "FAILED"
                break
            if stop.requested():
                result.interrupted = True
                break
            if time.monotonic() > deadline:
                result.failures.append(f"the plant did not finish within --timeout {args.timeout:g} s")
                break
            observer.spin(0.05)
        watch.signal()  # it ends beside the nodes' stop
        graph.stop_all()
    finally:
        graph.kill_all()
        watch.stop()
    result.wall_s = time.monotonic() - t0
    pc = graph.outcomes[plant].code
    result.diverged = pc == PLANT_DIVERGED
    for name, o in graph.outcomes.items():
        if o.code not in (0, None) and not (name == plant and o.code == PLANT_DIVERGED):
            if not any(f.startswith(name) for f in result.failures):
                result.failures.append(f"{name} exit {o.code} ({o.how})")
    return result


class Observer:
    """What exo-bringup observes of the graph, on the run's domain (a node of its own, no log
    scraping): the recorder is ready once its acknowledgement publisher is in the graph (created
    after every recording subscription), the plant has started once its ``started`` event is on
    the events topic (latched: heard however late the observer joins)."""

    def __init__(self, env: dict):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        from std_msgs.msg import String

        from exo_ros_common.interfaces import EVENTS, EVENTS_QOS

        for key in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR"):  # this process joins the run's graph
            os.environ[key] = env[key]
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=int(env["ROS_DOMAIN_ID"]),
                   signal_handler_options=SignalHandlerOptions.NO)  # exo_ros_common.stop handles signals
        self.node = rclpy.create_node("exo_bringup_observer", context=self.context,
                                      start_parameter_services=False)
        self.started: set[str] = set()
        self.node.create_subscription(String, EVENTS, self._on_event, EVENTS_QOS)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _on_event(self, msg) -> None:
        try:
            event = json.loads(msg.data)
        except ValueError:
            return
        if isinstance(event, dict) and event.get("event") == "started":
            self.started.add(str(event.get("epoch_ns")))

    def spin(self, timeout_s: float) -> None:
        self.executor.spin_once(timeout_sec=timeout_s)

    def recorder_ready(self) -> bool:
        from exo_ros_common.interfaces import PROGRESS

        return self.node.count_publishers(PROGRESS) > 0

    def plant_started(self) -> bool:
        return bool(self.started)

    def reset(self) -> None:
        """Between runs: the next plant's start is a new ``started`` event."""
        self.started.clear()

    def close(self) -> None:
        import rclpy

        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _wait_recording(graph: Graph, observer: Observer, timeout: float) -> None:
    """Until the recorder is ready (observed in the graph), it exits, a stop signal, or timeout."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not stop.requested():
        if graph.procs[graph.process_of(RECORDER.node)].poll() is not None:
            return  # the main loop reports it
        if observer.recorder_ready():
            return
        observer.spin(0.02)


def _tail(path: Path, n: int = 15) -> str:
    try:
        return "".join(path.read_text(errors="replace").splitlines(keepends=True)[-n:])
    except OSError:
        return ""


# ---------------------------------------------------------------------------- command line
def _parser() -> argparse.ArgumentParser:
    doc = __doc__.split("\n\n")
    p = OneLineParser(prog="exo-bringup", description="\n\n".join(doc[:2]),
                                epilog="\n\n".join(doc[2:]),
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--controller", nargs="+", choices=LAW_NAMES, default=list(PAPER_LAWS))
    p.add_argument("--subject", default="M01", help="preset or subject YAML (plant and, by default, controller)")
    p.add_argument("--controller-subject", help="the controller's model, if different (model mismatch)")
    p.add_argument("--speed", type=shared("speed"), default=1.2, help="walking speed of the embedded model, m/s")
    p.add_argument("--trajectory", help="processed reference (.json from exo-gait) instead of the embedded model")
    p.add_argument("--cycles", type=shared("cycles"), default=1)
    p.add_argument("--seed", type=shared("seed"), default=0, help="initial offsets: trial 0 of exo-experiment --seed")
    p.add_argument("--initial-offset-deg", nargs=6, type=shared("initial-offset-deg"), metavar="DEG")
    p.add_argument("--control-rate", type=shared("control-rate"), default=1000.0, metavar="HZ")
    p.add_argument("--pelvis", choices=("held", "prescribed"), default="held")
    p.add_argument("--delay-periods", type=shared("delay-periods"), default=0, metavar="N",
                   help="actuator delay of N control periods (the controller's delay_periods)")
    p.add_argument("--position-noise-sd", type=shared("position-noise-sd"), default=0.0, metavar="RAD",
                   help="sensor noise on the joint angles the law sees, SD in rad")
    p.add_argument("--velocity-noise-sd", type=shared("velocity-noise-sd"), default=0.0, metavar="RAD_S",
                   help="sensor noise on the joint rates the law sees, SD in rad/s")
    p.add_argument("--noise-seed", type=shared("noise-seed"), default=0, help="seed of the sensor noise (exo-experiment's)")
    p.add_argument("--torque-limit", nargs=6, type=shared("torque-limit"), metavar="NM",
                   help="per-joint torque saturation, N m (0 = none on that joint)")
    p.add_argument("--torque-bandwidth", type=option("--torque-bandwidth", Range(0.0, 1e6, unit="Hz")), default=0.0, metavar="HZ",
                   help="actuator torque bandwidth: first-order lag with this cutoff, Hz (the plant's "
                        "torque_bandwidth_hz; default 0: none)")
    p.add_argument("--armature", nargs="+", metavar="PRESET|KG_M2", help=ARMATURE_HELP)
    p.add_argument("--controller-mass-error", type=shared("controller-mass-error"), default=0.0, metavar="FRACTION",
                   help="model mismatch: every segment mass of the controller's model x (1 + FRACTION)")
    for q in ("mass", "length", "inertia"):
        p.add_argument(f"--controller-{q}-scale", nargs=3, type=option(f"--controller-{q}-scale", RANGES["controller-scale"]), metavar=("THIGH", "SHANK", "FOOT"),
                       help=f"model mismatch: the controller's thigh, shank, foot {q} x these factors (> 0)")
    p.add_argument("--controller-random-mismatch", type=shared("controller-random-mismatch"), default=0.0, metavar="PERCENT",
                   help="model mismatch: each controller factor also x (1 + U(-PERCENT, PERCENT) %%), the draw of "
                        "exo-experiment's trial 0 (condition 0) with --controller-mismatch-seed")
    p.add_argument("--controller-mismatch-seed", type=shared("controller-mismatch-seed"), default=0, metavar="S",
                   help="seed of --controller-random-mismatch (exo-experiment's)")
    p.add_argument("--velocity-estimate", type=float, metavar="HZ|inf",
                   help="the controller's law sees the rate estimated from the measured angles (finite "
                        "difference over one control period, then a first-order low-pass with this cutoff; "
                        "inf: none) instead of the measured rate (exo-experiment's --velocity-estimate)")
    p.add_argument("--reference-mode", choices=[m.value for m in ReferenceMode], default="hermite",
                   help="how the controller evaluates the 100 Hz desired stream at each state: hermite "
                        "(interpolated, default), fd (finite differences), exact (the analytic reference, "
                        "the paper's protocol as a continuous-time law), hold (the 100 Hz table held)")
    p.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    p.add_argument("--plant-model", choices=("rigid", "coupled"), default="rigid",
                   help="the plant: rigid (the paper's model) | coupled (human leg and exoskeleton joined by "
                        "cuffs: docs/human_in_the_loop.md; its cuff, human and interaction topics recorded)")
    p.add_argument("--human-file", type=Path, metavar="YAML",
                   help="the coupled plant's parameters (default config/human.yaml; units and ranges there)")
    p.add_argument("--realtime-lead", type=shared("realtime-lead"), default=1.0,
                   help="real time: s from 'every node is connected' to phase 0")
    p.add_argument("--params-file", action="append", default=[], help="extra ROS parameter file(s)")
    p.add_argument("--bag-dir", type=Path, default=Path("bags"), help="where the bags go (default bags/)")
    p.add_argument("--domain-id", type=option("--domain-id", Range(0, 232, integer=True)), help="ROS_DOMAIN_ID (default: a free one)")
    p.add_argument("--timeout", type=shared("timeout"), default=300.0, help="s before a hung run is stopped")
    p.add_argument("--stop-timeout", type=shared("stop-timeout"), default=5.0,
                   help="s each node gets to exit after SIGINT before SIGKILL")
    p.add_argument("--no-analyze", action="store_true", help="only record, print counts")
    layout = p.add_mutually_exclusive_group()
    layout.add_argument("--compose", dest="compose", action="store_true", default=True,
                        help="the plant and the controller in one process (exo-plant-controller: one executor, "
                             "the same nodes, topics and QoS); the recorder and the gait player separate "
                             "(the default)")
    layout.add_argument("--separate", dest="compose", action="store_false",
                        help="four processes, one per node (as ros2 run starts them; for faults that hit one "
                             "node: a killed or paused controller)")
    return p


@error_boundary("exo-bringup")
def main(argv: list[str] | None = None) -> int:
    """``exo-bringup`` (see the module), inside the stack's error boundary."""
    stop.install(watchdog=False)  # its own stop takes the nodes' stop timeouts, in order
    try:
        args = _parser().parse_args(argv)
    except SystemExit as exc:  # --help, or a refused option (its one line is out already)
        return exc.code if isinstance(exc.code, int) else EXIT_INPUT
    try:
        files = validate(args)
    except InputError as exc:
        print(f"exo-bringup: {exc}", file=sys.stderr)
        return EXIT_INPUT
    if stop.requested():
        return EXIT_OK
    return _run(args, files)


def _run(args, files) -> int:
    from exo_ros_common.domain import isolated_environment, release_domain

    log_dir = Path(tempfile.mkdtemp(prefix="exo_bringup_"))
    env = isolated_environment(args.domain_id, str(log_dir))
    try:
        return _run_all(args, files, log_dir, env)
    finally:
        if args.domain_id is None:
            release_domain(int(env["ROS_DOMAIN_ID"]))


def _run_all(args, files, log_dir: Path, env: dict) -> int:
    print(f"exo-bringup: ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}, localhost discovery, logs in {log_dir}",
          flush=True)
    stamp = datetime.now().strftime("%Y%m%d_%H%M%S")
    results = []
    observer = Observer(env)
    try:
        return _run_laws(args, files, log_dir, env, observer, stamp, results)
    finally:
        observer.close()


def _run_laws(args, files, log_dir: Path, env: dict, observer: Observer, stamp: str, results: list) -> int:
    for law in args.controller:
        if stop.requested():
            break
        observer.reset()
        bag = args.bag_dir / f"{stamp}_{Path(args.subject).stem}_{law}"
        print(f"exo-bringup: {law}: running the graph ({args.mode}) -> {bag}", flush=True)
        res = run_graph(law, bag, args, files, log_dir, env, observer)
        results.append(res)
        what = "interrupted by a signal; " if res.interrupted else ""
        print(f"exo-bringup: {law}: {what}done in {res.wall_s:.1f} s; nodes stopped in order: {res.describe()}",
              flush=True)
        if res.diverged:
            print(f"exo-bringup: {law}: the legs DIVERGED (the run ended early; its bag says when)",
                  file=sys.stderr, flush=True)
        if res.failures:
            tails = "\n".join(f"--- {o.name} (exit {o.code}), {o.log}:\n{_tail(o.log)}"
                              for o in res.nodes.values() if o.code not in (0, None, PLANT_DIVERGED))
            print(f"exo-bringup: {law}: FAILED: {'; '.join(res.failures)}\n{tails}", file=sys.stderr, flush=True)
            return EXIT_FAILED
    if stop.requested():
        print("exo-bringup: stopped by a signal; every node stopped in order, every bag finished", flush=True)
        return EXIT_OK
    code = EXIT_DIVERGED if any(r.diverged for r in results) else EXIT_OK
    bags = [r.bag_dir for r in results]
    if args.no_analyze:
        from exo_bag.reader import summarize_bag

        for b in bags:
            s = summarize_bag(b)
            counts = {name: t.message_count for name, t in s.topics.items()}
            print(f"{b}: {counts}")
        return code
    from exo_analysis.cli import main as analyze

    analyzed = analyze([str(b) for b in bags] + ["--out", str(args.bag_dir / f"{stamp}_analysis")])
    return code or analyzed


if __name__ == "__main__":
    sys.exit(main())
