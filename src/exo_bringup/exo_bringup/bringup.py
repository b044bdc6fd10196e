"""``exo-bringup``: start the four nodes as separate processes, run, stop, report.

One run per requested controller: recorder, controller, gait player and plant simulator start
as separate processes with the parameter files of ``config/`` (plus ``--params-file`` extras and
the command-line choices), on a ROS_DOMAIN_ID of their own with loopback-only discovery and a
temporary log folder. The plant starts stepping once everyone is connected and exits when the
requested cycles are done; the others are then stopped with SIGINT (SIGKILL after a grace
period). Any node that fails (non-zero exit, or a hang) fails the whole command loudly, with
the tail of its log. Each run leaves a bag in ``--bag-dir`` and, unless ``--no-analyze``, its
metrics are printed (``exo-analyze``).

On a ROS 2 Jazzy install the same graph starts with
``ros2 launch exo_sim exo_bringup.launch.py controller:=ct``.

Examples::

    exo-bringup                               # PD, PD+G and CT on the embedded default
    exo-bringup --controller ct --cycles 3 --subject P02 --speed 1.4
    exo-bringup --mode realtime --controller pd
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
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

import yaml

from exo_control.gains import Gains, read_ros_parameters
from exo_control.laws import LAW_NAMES
from exo_dynamics.config import config_path
from exo_dynamics.errors import ConfigFileError

NODES = (  # (name, module, parameter file)
    ("recorder", "exo_bag.recorder_node", "recorder.yaml"),
    ("controller", "exo_control.controller_node", "controller.yaml"),
    ("gait_player", "exo_gait_player.player_node", "gait_player.yaml"),
    ("plant", "exo_sim.plant_node", "plant.yaml"),
)


class BringupError(RuntimeError):
    """A node failed or hung."""


def _die_with_parent() -> None:  # pragma: no cover - runs in the child, between fork and exec
    """Linux: the node gets SIGTERM if the bringup dies, even by SIGKILL (no orphan nodes)."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _raise_on_signal(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


@dataclass
class RunResult:
    controller: str
    bag_dir: Path
    wall_s: float
    exit_codes: dict
    logs: dict


def run_graph(controller: str, bag_dir: Path, args, log_dir: Path, env: dict) -> RunResult:
    """One run of the four-node graph; raises BringupError if a node fails."""
    lockstep = args.mode == "lockstep"
    player = {"use_sim_time": lockstep, "cycles": args.cycles}
    if args.trajectory:
        player["reference_file"] = str(Path(args.trajectory).resolve())
    else:
        player["speed_m_s"] = float(args.speed)
    if not lockstep:  # real time: phase 0 a little in the future, so every node is up
        player["start_time_s"] = time.time() + args.realtime_lead
    plant = {"mode": args.mode, "subject": args.subject, "control_rate_hz": float(args.control_rate),
             "seed": args.seed, "pelvis": args.pelvis}
    if args.initial_offset_deg:
        plant["initial_offset_deg"] = [float(x) for x in args.initial_offset_deg]
    ctrl = {"controller": controller, "subject": args.controller_subject or args.subject,
            "pelvis": args.pelvis}
    params = read_ros_parameters(config_path("controller.yaml"), "exo_controller")
    for extra in args.params_file:
        try:
            params.update(read_ros_parameters(extra, "exo_controller"))
        except ConfigFileError:  # the extra file may configure other nodes only
            pass
    settings = {"controller": controller, "subject": args.subject,
                "controller_subject": ctrl["subject"], "mode": args.mode,
                "control_rate_hz": float(args.control_rate), "seed": args.seed,
                "initial_offset_deg": plant.get("initial_offset_deg"), "cycles": args.cycles,
                "trajectory": args.trajectory or f"normative@{args.speed:g}", "speed_m_s": args.speed,
                "pelvis": args.pelvis, "gains": Gains.from_parameters(params, "controller parameters").to_dict(),
                "effort_convention": "joint_states effort = torque held over the control period ending at the stamp",
                "started": datetime.now().isoformat(timespec="seconds")}
    recorder = {"bag_dir": str(bag_dir), "settings_json": json.dumps(settings),
                "use_sim_time": False}
    overrides = {"recorder": recorder, "controller": ctrl, "gait_player": player, "plant": plant}
    # this run's choices, as one more parameter file (the later file wins): YAML keeps the types
    node_names = {"recorder": "recorder", "controller": "exo_controller",
                  "gait_player": "gait_player", "plant": "plant_simulator"}
    run_params = log_dir / f"{controller}_run_parameters.yaml"
    run_params.write_text(yaml.safe_dump({node_names[n]: {"ros__parameters": v}
                                          for n, v in overrides.items()}, sort_keys=False))
    procs, logs, files = {}, {}, []
    t0 = time.monotonic()
    try:
        for name, module, pfile in NODES:
            cmd = [sys.executable, "-m", module, "--ros-args", "--params-file", str(config_path(pfile))]
            for extra in args.params_file:
                cmd += ["--params-file", str(extra)]
            cmd += ["--params-file", str(run_params)]
            logs[name] = log_dir / f"{controller}_{name}.log"
            f = open(logs[name], "w")
            files.append(f)
            procs[name] = subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, env=env,
                                           start_new_session=True,
                                           preexec_fn=_die_with_parent if sys.platform == "linux" else None)
        deadline = time.monotonic() + args.timeout
        while procs["plant"].poll() is None:  # any node dying early ends the run at once
            dead = {n: p.returncode for n, p in procs.items() if p.poll() is not None}
            if dead:
                break
            if time.monotonic() > deadline:
                raise BringupError(f"plant did not finish within {args.timeout} s")
            time.sleep(0.05)
        time.sleep(0.3)  # let the last messages reach the recorder
        for name in ("gait_player", "controller", "recorder"):
            if procs[name].poll() is None:
                procs[name].send_signal(signal.SIGINT)
        deadline = time.monotonic() + args.stop_timeout
        for name, p in procs.items():
            try:
                p.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
    finally:
        for name, p in procs.items():
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
                p.returncode = -9 if p.returncode in (None, 0) else p.returncode
        for f in files:
            f.close()
    codes = {name: p.returncode for name, p in procs.items()}
    result = RunResult(controller, bag_dir, time.monotonic() - t0, codes, logs)
    failed = {n: c for n, c in codes.items() if c != 0}
    if failed:
        tails = "\n".join(f"--- {n} (exit {c}), {logs[n]}:\n" + "".join(open(logs[n]).readlines()[-15:])
                          for n, c in failed.items())
        raise BringupError(f"node(s) failed: {failed}\n{tails}")
    return result


def _parser() -> argparse.ArgumentParser:
    doc = __doc__.split("\n\n")
    p = argparse.ArgumentParser(prog="exo-bringup", description="\n\n".join(doc[:2]),
                                epilog="\n\n".join(doc[2:]),
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--controller", nargs="+", choices=LAW_NAMES, default=list(LAW_NAMES))
    p.add_argument("--subject", default="M01", help="preset or subject YAML (plant and, by default, controller)")
    p.add_argument("--controller-subject", help="the controller's model, if different (model mismatch)")
    p.add_argument("--speed", type=float, default=1.2, help="walking speed of the embedded model, m/s")
    p.add_argument("--trajectory", help="processed reference (.json from exo-gait) instead of the embedded model")
    p.add_argument("--cycles", type=int, default=1)
    p.add_argument("--seed", type=int, default=0, help="initial offsets: trial 0 of exo-experiment --seed")
    p.add_argument("--initial-offset-deg", nargs=6, type=float, metavar="DEG")
    p.add_argument("--control-rate", type=float, default=1000.0, metavar="HZ")
    p.add_argument("--pelvis", choices=("held", "prescribed"), default="held")
    p.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    p.add_argument("--realtime-lead", type=float, default=3.0, help="s until phase 0 in real-time mode")
    p.add_argument("--params-file", action="append", default=[], help="extra ROS parameter file(s)")
    p.add_argument("--bag-dir", type=Path, default=Path("bags"), help="where the bags go (default bags/)")
    p.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID (default: a free one)")
    p.add_argument("--timeout", type=float, default=300.0, help="s before a hung run is killed")
    p.add_argument("--stop-timeout", type=float, default=5.0, help="s for the nodes to stop after SIGINT")
    p.add_argument("--no-analyze", action="store_true", help="only record, print counts")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    # SIGTERM / SIGHUP end the bringup through its `finally` blocks, which stop every node
    previous = {sig: signal.signal(sig, _raise_on_signal) for sig in (signal.SIGTERM, signal.SIGHUP)}
    try:
        return _run(args)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _run(args) -> int:
    from exo_ros_common.domain import isolated_environment

    log_dir = Path(tempfile.mkdtemp(prefix="exo_bringup_"))
    env = isolated_environment(args.domain_id, str(log_dir))
    print(f"exo-bringup: ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}, localhost discovery, logs in {log_dir}")
    stamp = datetime.now().strftime("%Y%m%d_%H%M%S")
    results = []
    try:
        for law in args.controller:
            bag = args.bag_dir / f"{stamp}_{Path(args.subject).stem}_{law}"
            print(f"exo-bringup: {law}: running the graph ({args.mode}) -> {bag}", flush=True)
            res = run_graph(law, bag, args, log_dir, env)
            results.append(res)
            print(f"exo-bringup: {law}: done in {res.wall_s:.1f} s, every node exited with 0", flush=True)
    except BringupError as exc:
        print(f"exo-bringup: FAILED: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as exc:
        print(f"exo-bringup: interrupted ({exc or 'SIGINT'}); every node stopped", file=sys.stderr)
        return 130
    bags = [r.bag_dir for r in results]
    if args.no_analyze:
        from exo_bag.reader import summarize_bag

        for b in bags:
            s = summarize_bag(b)
            counts = {name: t.message_count for name, t in s.topics.items()}
            print(f"{b}: {counts}")
        return 0
    from exo_analysis.cli import main as analyze

    return analyze([str(b) for b in bags] + ["--out", str(args.bag_dir / f"{stamp}_analysis")])


if __name__ == "__main__":
    sys.exit(main())
