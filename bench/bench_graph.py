"""Speed of the node graph: lock-step steps per wall second, and real-time timing.

Measured on the four separate node processes of ``exo-bringup`` (loopback DDS, EventsExecutor):

- lock-step: control steps per wall second over a run (the plant's own count and clock),
  beside a minimal two-process ping-pong with the same QoS, executor and loop (the ceiling);
  goal: at least 1,000 steps/s (a 1 kHz loop at least real time);
- real time at 100 Hz and 1 kHz (computed torque; PD is unstable at 100 Hz): achieved rate,
  p50 / p99 / max period error of the plant's timer, periods missed (caught up after a VM stall),
  state-to-command latency (the recorder's receive times of a state and of the controller's
  answer to it) and messages lost (states without an answer, states not recorded).

Usage: ``python bench/bench_graph.py [--cycles N] [--runs R]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from exo_ros_common.domain import isolated_environment
from exo_analysis.analysis import load_bag
from exo_bringup.bringup import main as bringup

HERE = Path(__file__).resolve().parent


def pingpong(n: int) -> float:
    env = isolated_environment()
    echo = subprocess.Popen([sys.executable, str(HERE / "pingpong.py"), "echo"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        out = subprocess.run([sys.executable, str(HERE / "pingpong.py"), "stepper", str(n)], env=env,
                             capture_output=True, text=True, timeout=120).stdout
    finally:
        echo.terminate()
        echo.wait(timeout=10)
    return float(out.split("steps_per_s")[1].split()[0])


def one_run(mode: str, rate: float, cycles: int, law: str) -> Path:
    out = Path(tempfile.mkdtemp(prefix="exo_bench_graph_"))
    args = ["--controller", law, "--mode", mode, "--control-rate", str(rate), "--cycles", str(cycles),
            "--bag-dir", str(out), "--no-analyze"]
    if bringup(args) != 0:
        raise SystemExit(f"bringup failed: {args}")
    return next(p for p in out.iterdir() if p.is_dir())


def finished(bag: Path) -> dict:
    return [e for e in load_bag(bag).events if e.get("event") == "finished"][-1]


def latency_and_loss(bag: Path) -> dict:
    """State -> command latency from the recorder's receive times (a command carries the stamp
    of the state it answers); losses."""
    from mcap_ros2.reader import read_ros2_messages

    from exo_ros_common.interfaces import command_stamp

    state_log, answer_log = {}, {}
    for m in read_ros2_messages(str(next(bag.glob("*.mcap"))),
                                topics=["/joint_states", "/exo_controller/commands"]):
        if m.channel.topic == "/joint_states":
            s = m.ros_msg.header.stamp
            state_log[s.sec * 10 ** 9 + s.nanosec] = m.log_time_ns
        else:
            answer_log[command_stamp(m.ros_msg.layout)] = m.log_time_ns
    common = sorted(set(state_log) & set(answer_log))
    lat = np.array([answer_log[k] - state_log[k] for k in common]) * 1e-6
    return {"latency_ms_p50": float(np.percentile(lat, 50)), "latency_ms_p99": float(np.percentile(lat, 99)),
            "latency_ms_max": float(lat.max()), "states_recorded": len(state_log),
            "states_without_answer": len(set(state_log) - set(answer_log))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cycles", type=int, default=5)
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    ref = [pingpong(3000) for _ in range(args.runs)]
    rates = []
    for _ in range(args.runs):
        rates.append(finished(one_run("lockstep", 1000.0, args.cycles, "ct"))["steps_per_wall_s"])
    print(f"lock-step, 4 processes, CT, {args.cycles} cycles x {args.runs} runs: "
          f"{statistics.median(rates):.0f} steps/s median (min {min(rates):.0f}, max {max(rates):.0f}); "
          f"goal >= 1000")
    print(f"  minimal 2-process ping-pong, same loop and QoS: {statistics.median(ref):.0f} round trips/s; "
          f"ratio graph/ping-pong {statistics.median(rates) / statistics.median(ref):.2f}")
    for rate in (100.0, 1000.0):
        bag = one_run("realtime", rate, max(2, args.cycles // 2), "ct")
        f = finished(bag)
        ll = latency_and_loss(bag)
        print(f"real time {rate:g} Hz (CT): achieved {f['achieved_rate_hz']:.1f} Hz, period error p50 "
              f"{f['period_error_us_p50']:.0f} us, p99 {f['period_error_us_p99']:.0f} us, max "
              f"{f['period_error_us_max']:.0f} us, {f['missed_periods']} periods missed and caught up; "
              f"state->command latency p50 {ll['latency_ms_p50']:.2f} ms, p99 {ll['latency_ms_p99']:.2f} ms, "
              f"max {ll['latency_ms_max']:.2f} ms; {ll['states_without_answer']} of {ll['states_recorded']} "
              f"states unanswered, {f['steps'] + 1 - ll['states_recorded']} not recorded")
        print("  " + json.dumps({k: round(v, 3) if isinstance(v, float) else v for k, v in {**f, **ll}.items()
                                if k not in ("event", "t_s")}))


if __name__ == "__main__":
    main()
