"""Speed of the node graph: lock-step steps per wall second, real-time timing, CPU per process.

Measured on the four separate node processes of ``exo-bringup`` (loopback DDS, EventsExecutor):

- lock-step: control steps per wall second over a run (the plant's own count and clock),
  beside a minimal two-process ping-pong with the same QoS, executor and loop (the ceiling),
  measured in the same run, and the CPU each node process spent per step (from /proc while the
  run goes: where a step's CPU goes);
- real time (computed torque and PD at 1 kHz, optionally under ``../shared/tools/under-load``):
  achieved rate, period error, periods caught up, safe-torque periods, stalls (count, longest),
  state-to-command latency, divergences, from each run's ``finished`` event.

Usage: ``python bench/bench_graph.py [--cycles N] [--runs R] [--realtime-runs K]``; under load:
``../shared/tools/under-load .venv/bin/python bench/bench_graph.py --lockstep-runs 0 --realtime-runs 10``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from exo_ros_common.domain import isolated_environment

HERE = Path(__file__).resolve().parent
TICK = os.sysconf("SC_CLK_TCK")


def pingpong(n: int) -> float:
    env = isolated_environment()
    echo = subprocess.Popen([sys.executable, str(HERE / "pingpong.py"), "echo"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        out = subprocess.run([sys.executable, str(HERE / "pingpong.py"), "stepper", str(n)], env=env,
                             capture_output=True, text=True, timeout=300).stdout
    finally:
        echo.terminate()
        echo.wait(timeout=10)
    return float(out.split("steps_per_s")[1].split()[0])


def _cpu_s(pid: int) -> float | None:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / TICK
    except (OSError, IndexError, ValueError):
        return None


def one_run(mode: str, rate: float, cycles: int, law: str) -> tuple[Path, dict]:
    """One exo-bringup run as a subprocess; (bag, CPU seconds per node process)."""
    out = Path(tempfile.mkdtemp(prefix="exo_bench_graph_"))
    cmd = [sys.executable, "-m", "exo_bringup.entry", "bringup", "--controller", law, "--mode", mode,
           "--control-rate", str(rate), "--cycles", str(cycles), "--bag-dir", str(out), "--no-analyze"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    first = p.stdout.readline()
    logs = Path(first.split("logs in ")[1].strip()) if "logs in" in first else None
    cpu: dict[str, float] = {}
    at_start: dict[str, float] = {}

    def sample():  # CPU of each node from the plant's start of stepping to its last reading
        while p.poll() is None:
            pids = logs / f"{law}_pids.txt" if logs else None
            plant_log = logs / f"{law}_plant_simulator.log" if logs else None
            started = bool(plant_log and plant_log.exists() and "event started" in plant_log.read_text())
            if pids and pids.exists() and started:
                for line in pids.read_text().split():
                    name, pid = line.split("=")
                    v = _cpu_s(int(pid))
                    if v is not None:
                        at_start.setdefault(name, v)
                        cpu[name] = v - at_start[name]
            time.sleep(0.01)

    t = threading.Thread(target=sample)
    t.start()
    rest, _ = p.communicate(timeout=900)
    t.join()
    if p.returncode not in (0, 3):
        raise SystemExit(f"bringup failed ({p.returncode}): {first}{rest}")
    return next(b for b in out.iterdir() if b.is_dir()), cpu


def finished(bag: Path) -> dict:
    from exo_analysis.analysis import load_bag

    run = load_bag(bag)
    fin = [e for e in run.events if e.get("event") == "finished"][-1]
    fin["diverged"] = any(e.get("event") == "diverged" for e in run.events)
    fin["stall_events"] = [e for e in run.events if e.get("event") == "stall"]
    return fin


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cycles", type=int, default=4)
    ap.add_argument("--lockstep-runs", type=int, default=3)
    ap.add_argument("--realtime-runs", type=int, default=1, help="per law (CT and PD, 1 kHz)")
    args = ap.parse_args()
    if args.lockstep_runs:
        ref, rates, cpus = [], [], []
        for _ in range(args.lockstep_runs):  # interleaved, so both see the same machine
            ref.append(pingpong(3000))
            bag, cpu = one_run("lockstep", 1000.0, args.cycles, "ct")
            fin = finished(bag)
            rates.append(fin["steps_per_wall_s"])
            cpus.append({k: v / fin["steps"] * 1e6 for k, v in cpu.items()})
        print(f"lock-step, 4 processes, CT, {args.cycles} cycles x {args.lockstep_runs} runs: "
              f"{statistics.median(rates):.0f} steps/s median (min {min(rates):.0f}, max {max(rates):.0f})")
        print(f"  minimal 2-process ping-pong, same loop and QoS, same run: {statistics.median(ref):.0f} round "
              f"trips/s; ratio graph / ping-pong {statistics.median(rates) / statistics.median(ref):.2f} "
              f"(per run: {', '.join(f'{r / p:.2f}' for r, p in zip(rates, ref))})")
        names = sorted({k for c in cpus for k in c})
        print("  CPU per step, us (median over runs; from the start of stepping to the end, 10 ms "
              "sampling, clock ticks of 10 ms): " +
              ", ".join(f"{n} {statistics.median(c.get(n, 0.0) for c in cpus):.0f}" for n in names))
    for law in ("ct", "pd"):
        runs = []
        for _ in range(args.realtime_runs):
            bag, _ = one_run("realtime", 1000.0, max(2, args.cycles // 2), law)
            runs.append(finished(bag))
        if not runs:
            continue
        div = sum(r["diverged"] for r in runs)

        def med(key):
            vals = [r[key] for r in runs if r.get(key) is not None]
            return statistics.median(vals) if vals else float("nan")

        print(f"real time 1 kHz, {law.upper()}, {len(runs)} run(s): {div} diverged; achieved {med('achieved_rate_hz'):.0f} Hz "
              f"(median); periods caught up {med('missed_periods'):.0f}, safe-torque periods {med('safe_steps'):.0f} "
              f"of {med('steps'):.0f}; stalls {med('stalls'):.0f}, longest {max(r['longest_stall_periods'] for r in runs)} "
              f"periods; latency p50 {med('latency_ms_p50'):.2f} ms, p99 {med('latency_ms_p99'):.2f} ms, max "
              f"{max((r['latency_ms_max'] or 0) for r in runs):.1f} ms; period error p99 {med('period_error_us_p99'):.0f} us")
        for r in runs:
            print("  " + json.dumps({k: round(v, 3) if isinstance(v, float) else v for k, v in r.items()
                                    if k not in ("event", "t_s", "stall_events")}))


if __name__ == "__main__":
    main()
