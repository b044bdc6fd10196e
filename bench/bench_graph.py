"""Speed of the node graph: lock-step steps per wall second, real-time timing, CPU per process.

Measured on the four separate node processes of ``exo-bringup`` (loopback DDS, EventsExecutor):

- lock-step: control steps per wall second over a run (the plant's own count and clock),
  beside a minimal two-process ping-pong with the same QoS, executor and loop (the ceiling),
  measured in the same run, interleaved; and the CPU each node process spent per step (from
  /proc while the run goes), split by thread: ``main`` (Python, rclpy, serialisation, the DDS
  write, which runs in the publishing thread), ``dds.shm`` (Fast DDS's shared-memory receive
  threads), ``dds.ev`` (its timed events: heartbeats, acknowledgements), other ``dds.*``;
- with ``--profile``: where the main thread's time goes, per operation (py-spy sampling the
  threads that hold the GIL, so waiting is not counted; see :data:`OPERATIONS`), in us per step;
- with ``--compare-env VAR=VALUE`` (repeatable): every lock-step run and ping-pong done once
  with each such variable and once as is, interleaved, for before/after in the same run (for
  example ``EXO_SPIN_LOOP=once``, the main loop before it served a slice of events per
  iteration, or ``PYTHONPATH=<a checkout's src/* folders, joined by :>`` for older code);
- with ``--compose``: every lock-step run done once more with the plant and the controller in one
  process (``exo-bringup --compose``: manual composition on one EventsExecutor), interleaved with
  the separate-process runs and the ping-pong (the composed process's CPU is one figure,
  ``plant_simulator+exo_controller``);
- with ``--period-cpu``: only the CPU each 1 ms period costs the composed real-time process
  (plant + controller, CT, every real-time measure on), per thread group, as is and with each
  ``--compare-env`` (the code before a change), interleaved; ``--markdown FILE --label L`` writes
  it as a section of FILE (give it a label of its own: a section of the same label is replaced);
- real time (computed torque and PD at 1 kHz, optionally under ``../shared/tools/under-load``):
  achieved rate, period error, periods caught up, safe-torque periods, stalls (count, longest),
  state-to-command latency, divergences, the calibration's verdict, from each run's events.

On a shared machine absolute numbers mean little: read the ratio to the ping-pong of the same
run, and the load average printed with it.

Usage: ``python bench/bench_graph.py [--cycles N] [--lockstep-runs R] [--realtime-runs K]
[--profile] [--compare-env VAR=VALUE] [--compose]``; under load:
``../shared/tools/under-load .venv/bin/python bench/bench_graph.py --lockstep-runs 0 --realtime-runs 10``.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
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


def pingpong(n: int, env_extra: dict | None = None) -> float:
    env = {**isolated_environment(), **(env_extra or {})}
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


def _thread_group(tid: str, pid: int, comm: str) -> str:
    if tid == str(pid):
        return "main"
    if comm.startswith("dds."):
        kind = comm.split(".")[1]
        return "dds.shm" if kind == "shm" else "dds.ev" if kind == "ev" else "dds.other"
    return "other"


def _threads_cpu_s(pid: int) -> dict[str, float]:
    """CPU seconds of each live thread of ``pid``: ``{tid: (group, seconds)}``; the scheduler's
    on-CPU time (``/proc/<pid>/task/<tid>/schedstat``, ns) where the kernel has it, else the
    clock ticks of ``stat`` (10 ms: over a 2-second run, +/- 5 us per period)."""
    out = {}
    try:
        tasks = list(Path(f"/proc/{pid}/task").iterdir())
    except OSError:
        return out
    for t in tasks:
        try:
            comm = (t / "comm").read_text().strip()
            try:
                seconds = int((t / "schedstat").read_text().split()[0]) * 1e-9
            except (OSError, IndexError, ValueError):
                fields = (t / "stat").read_text().rsplit(")", 1)[1].split()
                seconds = (int(fields[11]) + int(fields[12])) / TICK
        except (OSError, IndexError, ValueError):
            continue
        out[t.name] = (_thread_group(t.name, pid, comm), seconds)
    return out


#: --profile: py-spy samples of the GIL-holding thread, attributed to the innermost frame that
#: matches one of these (file or function fragments), in this order of precedence per frame.
OPERATIONS = (
    ("executor: wait, take, deserialize, dispatch", ("node_main.py", "events_executor")),
    ("publish: serialize + DDS write", ("rclpy/publisher.py",)),
    ("rclpy message objects (build / deserialize)", ("/msg/_",)),
    ("rclpy.ok / context", ("rclpy/context.py", "rclpy/utilities.py")),
    ("graph queries (subscription counts)", ("get_subscription_count", "count_subscribers", "count_publishers")),
    ("time source (/clock)", ("rclpy/time_source.py", "rclpy/clock.py", "rclpy/time.py")),
    ("timers", ("rclpy/timer.py",)),
    ("logging (rosout)", ("rclpy/logging", "rcutils_logger", "impl/rcutils")),
    ("wire codec (exo_ros_common.wire)", ("exo_ros_common/wire.py",)),
    ("recorder: batch take", ("exo_bag/take.py",)),
    ("recorder: bag write", ("exo_bag/writer.py", "mcap/")),
    ("control law + model", ("exo_control/laws.py", "exo_control/gains.py", "exo_dynamics/")),
    ("plant integration", ("exo_sim/plant.py", "exo_sim/simulate.py")),
    ("reference evaluation", ("exo_gait_player/reference.py", "exo_gait_player/fourier.py")),
    ("stepping protocol", ("exo_sim/stepping.py",)),
    ("node callbacks (the rest)", ("_node.py",)),
)


def _operation(stack: list[str]) -> str:
    for frame in reversed(stack):
        for name, keys in OPERATIONS:
            if any(k in frame for k in keys):
                return name
    return "other Python"


def _py_spy() -> str | None:
    exe = Path(sys.executable).with_name("py-spy")
    return str(exe) if exe.exists() else shutil.which("py-spy")


def spy_shares(path: Path) -> dict[str, float]:
    """Share of each operation in a py-spy raw file's samples (0..1)."""
    counts: dict[str, int] = {}
    try:
        lines = path.read_text().splitlines()
    except OSError:
        return {}
    for line in lines:
        stack, _, n = line.rpartition(" ")
        if not stack or not n.isdigit():
            continue
        op = _operation(stack.split(";"))
        counts[op] = counts.get(op, 0) + int(n)
    total = sum(counts.values())
    return {k: v / total for k, v in counts.items()} if total else {}


#: Round trips of the ping-pong of each run: a few seconds, about the length of a lock-step run of
#: 4 cycles, so both see the machine's load over a similar stretch (3,000, half a second, gave the
#: same ping-pong code 4,218 and 7,604 round trips/s as medians of two variants in one series).
PINGPONG_ROUND_TRIPS = 15000

SPY_RATE_HZ = 400
SPY_SECONDS = 4


def _processes(pids: Path) -> dict[str, int]:
    """``<law>_pids.txt`` (node=PID lines) as process name -> PID (the nodes of one process joined
    by ``+``, as exo-bringup names it)."""
    nodes: dict[int, list[str]] = {}
    for line in pids.read_text().split():
        name, pid = line.split("=")
        nodes.setdefault(int(pid), []).append(name)
    order = ("plant_simulator", "exo_controller")  # a composed process's name: the lead first
    return {"+".join(sorted(n, key=lambda x: order.index(x) if x in order else len(order))): pid
            for pid, n in nodes.items()}


def _schedstat(pid: int) -> tuple[int, int, int] | None:
    """The main thread's (on-CPU ns, run-queue wait ns, time slices) from /proc (schedstat)."""
    try:
        a, b, c = Path(f"/proc/{pid}/task/{pid}/schedstat").read_text().split()[:3]
        return int(a), int(b), int(c)
    except (OSError, ValueError):
        return None


def one_run(mode: str, rate: float, cycles: int, law: str, env_extra: dict | None = None,
            profile: bool = False, compose: bool = False, params: Path | None = None,
            sched: dict | None = None, ok_codes: tuple = (0, 3)) -> tuple[Path, dict, dict, dict]:
    """One exo-bringup run as a subprocess (``compose``: the plant and the controller in one
    process; ``params``: one more parameter file); (bag, CPU seconds per node process, CPU seconds
    per process and thread group, py-spy files per process). ``sched``, if given, gets per process
    the main thread's (on-CPU s, run-queue wait s, time slices) over the run."""
    out = Path(tempfile.mkdtemp(prefix="exo_bench_graph_"))
    cmd = [sys.executable, "-m", "exo_bringup.entry", "bringup", "--controller", law, "--mode", mode,
           "--control-rate", str(rate), "--cycles", str(cycles), "--bag-dir", str(out), "--no-analyze",
           # (exo-bringup composes by default since issue #20; a --compare-env commit before that
           # rejects --separate: pass --compose only there, by an older bench)
           *(["--compose"] if compose else ["--separate"]), *(["--params-file", str(params)] if params else [])]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         env={**os.environ, **(env_extra or {})})
    first = p.stdout.readline()
    logs = Path(first.split("logs in ")[1].strip()) if "logs in" in first else None
    cpu: dict[str, float] = {}
    at_start: dict[str, float] = {}
    threads: dict[str, dict] = {}        # node -> tid -> (group, seconds at the latest reading)
    threads_start: dict[str, dict] = {}
    spies: dict[str, Path] = {}
    spy_procs = []

    def sample():  # CPU of each node from the plant's start of stepping to its last reading
        while p.poll() is None:
            pids = logs / f"{law}_pids.txt" if logs else None
            plant_log = next(iter(sorted(logs.glob(f"{law}_plant_simulator*.log"))), None) if logs else None
            started = bool(plant_log and plant_log.exists() and "event started" in plant_log.read_text())
            if pids and pids.exists() and started:
                for name, pid in _processes(pids).items():
                    v = _cpu_s(int(pid))
                    th = _threads_cpu_s(int(pid))
                    if v is None or not th:
                        continue  # gone (a zombie keeps only its main thread: not a reading)
                    at_start.setdefault(name, v)
                    cpu[name] = v - at_start[name]
                    ss = _schedstat(int(pid))
                    if sched is not None and ss is not None:
                        first = sched.setdefault(name + ".start", ss)
                        sched[name] = tuple((x - y) * (1e-9 if i < 2 else 1) for i, (x, y) in enumerate(zip(ss, first)))
                    threads_start.setdefault(name, th)
                    threads.setdefault(name, {}).update(th)
                    if profile and name not in spies and _py_spy():
                        spies[name] = out / f"spy_{name}.txt"
                        spy_procs.append(subprocess.Popen(
                            [_py_spy(), "record", "--gil", "-r", str(SPY_RATE_HZ), "-d", str(int(SPY_SECONDS)),
                             "-f", "raw", "-o", str(spies[name]), "-p", str(pid)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
            time.sleep(0.01)

    t = threading.Thread(target=sample)
    t.start()
    rest, _ = p.communicate(timeout=900)
    t.join()
    for sp in spy_procs:
        sp.wait(timeout=60)
    if p.returncode not in ok_codes:
        raise SystemExit(f"bringup failed ({p.returncode}): {first}{rest}")
    by_thread: dict[str, dict[str, float]] = {}
    for name, th in threads.items():
        groups: dict[str, float] = {}
        for tid, (group, v) in th.items():
            groups[group] = groups.get(group, 0.0) + v - threads_start[name].get(tid, (group, 0.0))[1]
        by_thread[name] = groups
    return next(b for b in out.iterdir() if b.is_dir()), cpu, by_thread, spies


def finished(bag: Path) -> dict:
    from exo_analysis.analysis import load_bag

    run = load_bag(bag)
    fin = [e for e in run.events if e.get("event") == "finished"][-1]
    fin["diverged"] = any(e.get("event") == "diverged" for e in run.events)
    fin["stall_events"] = [e for e in run.events if e.get("event") == "stall"]
    return fin


def _load() -> str:
    return "load average " + " ".join(f"{x:.1f}" for x in os.getloadavg()) + f" on {os.cpu_count()} CPUs"


def lockstep(args) -> None:
    variants = []  # (name, environment, composed)
    for i, spec in enumerate(args.compare_env or []):
        var, _, value = spec.partition("=")
        variants.append((f"[{i + 1}] {var}={value}", {var: value}, False))
    variants.append(("as is", {}, False))
    if args.compose:
        variants.append(("composed: plant + controller in one process (--compose)", {}, True))
    res = {name: {"ref": [], "rates": [], "cpus": [], "threads": [], "ops": [], "loads": []}
           for name, _, _ in variants}
    print(f"lock-step, CT, {args.cycles} cycles x {args.lockstep_runs} runs; {_load()}", flush=True)
    for i in range(args.lockstep_runs):  # interleaved, so every variant sees the same machine
        k = i % len(variants)  # each round starts with another variant (no fixed order effect)
        for name, env, composed in variants[k:] + variants[:k]:
            r = res[name]
            before = pingpong(PINGPONG_ROUND_TRIPS, env)
            bag, cpu, threads, spies = one_run("lockstep", 1000.0, args.cycles, "ct", env, args.profile, composed)  # noqa
            r["loads"].append(os.getloadavg()[0])
            # the run's reference: the ping-pongs just before and just after it (the machine's
            # other load moves the ping-pong 2x within minutes)
            r["ref"].append((before + pingpong(PINGPONG_ROUND_TRIPS, env)) / 2)
            fin = finished(bag)
            steps, rate = fin["steps"], fin["steps_per_wall_s"]
            r["rates"].append(rate)
            r["cpus"].append({k: v / steps * 1e6 for k, v in cpu.items()})
            r["threads"].append({k: {g: v / steps * 1e6 for g, v in th.items()} for k, th in threads.items()})
            r["ops"].append({k: spy_shares(f) for k, f in spies.items()})
    print(f"  ({_load()} at the end)")
    pooled = statistics.median(x for name, _, _ in variants for x in res[name]["ref"])
    print(f"ping-pong over the whole series: {pooled:.0f} round trips/s median (each run's reference below: the "
          f"mean of the ping-pongs just before and after it)")
    for name, _, _ in variants:
        r = res[name]
        ratios = [g / p for g, p in zip(r["rates"], r["ref"])]
        print(f"{name}: (1-min load average after each run: {', '.join(f'{x:.1f}' for x in r['loads'])})")
        print(f"  lock-step {statistics.median(r['rates']):.0f} steps/s median (min {min(r['rates']):.0f}, "
              f"max {max(r['rates']):.0f}); minimal 2-process ping-pong, same loop and QoS, same run: "
              f"{statistics.median(r['ref']):.0f} round trips/s; ratio graph / ping-pong "
              f"{statistics.median(ratios):.2f} median (per run: {', '.join(f'{x:.2f}' for x in ratios)}; "
              f"ratio of the medians {statistics.median(r['rates']) / statistics.median(r['ref']):.2f}); "
              f"to the series' ping-pong {statistics.median(r['rates']) / pooled:.2f}")
        names = sorted({k for c in r["cpus"] for k in c})
        print("  CPU per step, us (median over runs; from the start of stepping to the end, 10 ms "
              "sampling, clock ticks of 10 ms): " +
              ", ".join(f"{n} {statistics.median(c.get(n, 0.0) for c in r['cpus']):.0f}" for n in names) +
              f"; sum {sum(statistics.median(c.get(n, 0.0) for c in r['cpus']) for n in names):.0f}")
        for n in names:
            groups = sorted({g for t in r["threads"] for g in t.get(n, {})})
            print(f"    {n} by thread: " + ", ".join(
                f"{g} {statistics.median(t.get(n, {}).get(g, 0.0) for t in r['threads']):.0f}" for g in groups))
        if args.profile:  # shares of the GIL-holding samples, times the main thread's CPU per step
            for n in names:
                main_us = statistics.median(t.get(n, {}).get("main", 0.0) for t in r["threads"])
                ops = {o for run in r["ops"] for o in run.get(n, {})}
                vals = {o: statistics.median(run.get(n, {}).get(o, 0.0) for run in r["ops"]) for o in ops}
                if not vals:
                    continue
                print(f"    {n} main thread by operation (py-spy --gil, {SPY_SECONDS:g} s at {SPY_RATE_HZ} Hz; "
                      f"share of samples x main-thread CPU {main_us:.0f} us/step): " +
                      ", ".join(f"{o} {v * 100:.0f}% ~{v * main_us:.0f} us"
                                for o, v in sorted(vals.items(), key=lambda x: -x[1]) if v >= 0.005))


#: The real-time ablation (issue #20 item 3): every measure switched off alone, and all of them,
#: for the composed process (exo-bringup's default) and the four processes; parameters of the
#: plant, the controller and the gait player (exo_ros_common.realtime, config/plant.yaml), given
#: as (plant, controller, player); a process-wide measure is switched off in every node.
_OFF = {"rt_affinity": False, "rt_fifo_priority": 0, "rt_mlockall": False, "rt_gc": "default",
        "rt_cpu_latency": False}


def _all(**kw) -> tuple[dict, dict, dict]:
    return dict(kw), dict(kw), dict(kw)


ABLATION = (
    ("composed: all measures", True, ({}, {}, {})),
    ("composed: no direct link", True, ({"rt_direct": False}, {}, {})),
    ("composed: no preallocation", True, ({"rt_preallocate": False}, {"rt_preallocate": False}, {})),
    ("composed: GC default", True, _all(rt_gc="default")),
    ("composed: no SCHED_FIFO", True, _all(rt_fifo_priority=0)),
    ("composed: no CPU pinning", True, _all(rt_affinity=False)),
    ("composed: no mlockall", True, _all(rt_mlockall=False)),
    ("composed: no CPU latency request", True, _all(rt_cpu_latency=False)),
    ("composed: gait player on the other CPU", True, ({}, {}, {"rt_cpus": [0]})),
    ("composed: none (as before issue #20)", True, ({**_OFF, "rt_direct": False, "rt_preallocate": False},
                                                    {**_OFF, "rt_preallocate": False}, dict(_OFF))),
    ("separate: all measures", False, ({}, {}, {})),
    ("separate: no SCHED_FIFO", False, _all(rt_fifo_priority=0)),
    ("separate: no CPU pinning", False, _all(rt_affinity=False)),
    ("separate: no CPU latency request", False, _all(rt_cpu_latency=False)),
    ("separate: plant and controller on their own CPUs", False, ({}, {"rt_cpus": [0]}, {"rt_affinity": False})),
    ("separate: none (as before issue #20)", False, ({**_OFF, "rt_preallocate": False},
                                                     {**_OFF, "rt_preallocate": False}, dict(_OFF))),
)


#: The ablation's reference row: bench/platform_floor.py, the plant's schedule kept by a loop
#: that does nothing, with the plant's real-time measures on its CPU (the late periods that no
#: code can avoid on this machine at that moment).
FLOOR = "platform floor: a loop that does nothing (bench/platform_floor.py)"


def platform_floor(periods: int) -> dict:
    """One run of :mod:`platform_floor` for ``periods`` periods at 1 kHz, as an ablation row."""
    out = subprocess.run([sys.executable, str(HERE / "platform_floor.py"), "--periods", str(periods)],
                         capture_output=True, text=True, check=True)
    floor = json.loads(out.stdout)
    steal = floor["host_steal_pct"]
    return {"missed_periods": floor["late_periods"], "host_steal_share": None if steal is None else steal / 100.0,
            "load_1min": os.getloadavg()[0], "realtime": floor["realtime"], "floor": floor}


def _steal_pct(run: dict) -> float | None:
    """The share of the machine's CPU time the hypervisor took during a real-time run, % (the
    plant's ``finished`` event, /proc/stat; None where it is not known)."""
    v = run.get("host_steal_share")
    return None if v is None else 100.0 * v


def _params_file(folder: Path, nodes: tuple[dict, dict, dict]) -> Path:
    import yaml

    plant, ctrl, player = nodes
    # The configuration's SCHED_FIFO priorities (plant and controller 50, the player 40), written
    # out so that a --compare-env series against a checkout from before they were the default
    # (rt_fifo_priority 0 there) measures the same variants
    plant, ctrl, player = ({"rt_fifo_priority": 50, **plant}, {"rt_fifo_priority": 50, **ctrl},
                           {"rt_fifo_priority": 40, **player})
    nodes = (plant, ctrl, player)
    path = folder / f"rt_{abs(hash(json.dumps(nodes, sort_keys=True)))}.yaml"
    nodes = json.loads(json.dumps({"plant_simulator": {"ros__parameters": plant},  # no shared objects:
                                   "exo_controller": {"ros__parameters": ctrl},     # rcl refuses YAML aliases
                                   "gait_player": {"ros__parameters": player}}))
    path.write_text(yaml.safe_dump(nodes))
    return path


def _ct_rmse(bag: Path) -> float | None:
    """The run's CT RMSE over its cycles (mean of the cycles'), deg."""
    from exo_analysis.analysis import analyze_bags

    rows = analyze_bags([bag])[0]
    vals = [r["rmse_deg"] for r in rows if r["rmse_deg"] is not None]
    return statistics.mean(vals) if vals else None


def ablation(args) -> str:
    """Real-time CT runs of every :data:`ABLATION` variant, interleaved round by round (each round
    in another order) with the platform floor (:data:`FLOOR`), beside one lock-step run of the
    same inputs (the reference RMSE); the markdown section of the results."""
    folder = Path(tempfile.mkdtemp(prefix="exo_bench_rt_"))
    variants = [v for v in ABLATION if not args.only or any(o in v[0] for o in args.only)]
    envs = [("", {})]  # --compare-env: each variant also with each environment (before/after code)
    for i, spec in enumerate(args.compare_env or []):
        var, _, value = spec.partition("=")
        envs.append((f" [{i + 1}] {var}={value if len(value) < 40 else '...' + value[-37:]}", {var: value}))
    variants = [(name + tag, compose, nodes, env) for name, compose, nodes in variants for tag, env in envs]
    variants.append((FLOOR, None, None, {}))  # the platform's own late periods, in every round
    cycles = args.rt_cycles
    ref_bag, *_ = one_run("lockstep", 1000.0, cycles, "ct", compose=True)
    ref = _ct_rmse(ref_bag)
    periods = finished(ref_bag)["steps"]
    res = {name: [] for name, *_ in variants}
    loads = [os.getloadavg()]
    print(f"real-time ablation, CT 1 kHz, {cycles} cycles x {args.ablation_runs} rounds x {len(variants)} variants; "
          f"lock-step reference RMSE {ref:.3f} deg; {_load()}", flush=True)
    for i in range(args.ablation_runs):
        k = i % len(variants)
        for name, compose, nodes, env in variants[k:] + variants[:k]:
            if name == FLOOR:
                fin = platform_floor(periods)
                res[name].append(fin)
                print(f"  {name}: late {fin['missed_periods']}, wake-up late p99 {fin['floor']['wake_late_us_p99']:.0f} "
                      f"us, max {fin['floor']['wake_late_us_max'] / 1e3:.1f} ms, host steal "
                      f"{_steal_pct(fin) or float('nan'):.1f} %", flush=True)
                continue
            sched: dict = {}
            bag, cpu, _, _ = one_run("realtime", 1000.0, cycles, "ct", env_extra=env, compose=compose,
                                     params=_params_file(folder, nodes), sched=sched,
                                     ok_codes=(0, 1, 3))  # 1: no period ran on a command (a starved run: a result)
            fin = finished(bag)  # (a failed start has no finished event: that raises, as it should)
            fin["rmse_deg"] = _ct_rmse(bag)
            fin["load_1min"] = os.getloadavg()[0]
            fin["sched"] = {n: v for n, v in sched.items() if not n.endswith(".start")}
            fin["cpu"] = cpu
            res[name].append(fin)
            print(f"  {name}: late {fin.get('missed_periods')}, safe {fin['safe_steps']}, latency p99 "
                  f"{fin.get('latency_ms_p99') or float('nan'):.2f} ms, RMSE {fin['rmse_deg'] or float('nan'):.3f} "
                  f"deg, load {fin['load_1min']:.1f}", flush=True)
    loads.append(os.getloadavg())

    def med(runs, f):
        vals = [f(r) for r in runs]
        vals = [v for v in vals if v is not None]
        return statistics.median(vals) if vals else float("nan")

    def wait_us(r):  # run-queue wait of the control processes' main threads per control period
        procs = [v for n, v in r["sched"].items() if "plant" in n or "controller" in n]
        return sum(v[1] for v in procs) / max(r["steps"], 1) * 1e6 if procs else None

    lines = [f"### {args.label}", "",
             f"`{' '.join(['python', 'bench/bench_graph.py', *sys.argv[1:]])}`, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; "
             f"CT at 1 kHz, {cycles} cycles ({res[variants[0][0]][0]['steps'] if res[variants[0][0]] else '?'} periods) per run, "
             f"{args.ablation_runs} interleaved rounds of {len(variants)} variants; load average "
             f"{' '.join(f'{x:.1f}' for x in loads[0])} at the start, {' '.join(f'{x:.1f}' for x in loads[1])} at the end, "
             f"on {os.cpu_count()} CPUs. Medians over the rounds; lock-step reference (same inputs, composed) RMSE "
             f"{ref:.3f} deg.", "",
             "| variant | late periods | safe-torque periods | command timeouts | latency p50 / p99 / max, ms | "
             "period error p99, us | CT RMSE, deg (x lock-step) | GC collections, max pause ms | run-queue wait, us/period | "
             "1-min load | host steal, % | measures (plant) |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name, *_ in variants:
        runs = res[name]
        if not runs:
            continue
        if name == FLOOR:
            meas = ", ".join(f"{m}: {v['outcome']}" for m, v in runs[0]["realtime"].items())
            lines.append(f"| {name} | {med(runs, lambda r: r['missed_periods']):.0f} | - | - | wake-up late "
                         f"{med(runs, lambda r: r['floor']['wake_late_us_p50']) / 1e3:.2f} / "
                         f"{med(runs, lambda r: r['floor']['wake_late_us_p99']) / 1e3:.2f} / "
                         f"{med(runs, lambda r: r['floor']['wake_late_us_max']) / 1e3:.1f} | - | - | - | - | "
                         f"{med(runs, lambda r: r['load_1min']):.1f} | {med(runs, _steal_pct):.1f} | {meas} |")
            continue
        rm = med(runs, lambda r: r["rmse_deg"])
        applied = runs[0].get("realtime") or {}
        meas = ", ".join(f"{m}: {v['outcome']}" for m, v in applied.items()) or "-"
        lines.append(
            f"| {name} | {med(runs, lambda r: r.get('missed_periods')):.0f} | {med(runs, lambda r: r['safe_steps']):.0f} | "
            f"{med(runs, lambda r: r.get('command_timeouts')):.0f} | "
            f"{med(runs, lambda r: r.get('latency_ms_p50')):.2f} / {med(runs, lambda r: r.get('latency_ms_p99')):.2f} / "
            f"{med(runs, lambda r: r.get('latency_ms_max')):.1f} | {med(runs, lambda r: r.get('period_error_us_p99')):.0f} | "
            f"{rm:.3f} ({rm / ref:.2f}) | {med(runs, lambda r: (r.get('gc') or {}).get('collections')):.0f}, "
            f"{med(runs, lambda r: (r.get('gc') or {}).get('pause_ms_max')):.2f} | {med(runs, wait_us):.1f} | "
            f"{med(runs, lambda r: r['load_1min']):.1f} | {med(runs, _steal_pct):.1f} | {meas} |")
    lines += ["", "Per run (late periods / safe-torque periods / latency p99 ms / RMSE deg / host steal %):", ""]
    for name, *_ in variants:
        if name == FLOOR:
            lines.append(f"- {name}: " + "; ".join(
                f"{r['missed_periods']} / - / {r['floor']['wake_late_us_p99'] / 1e3:.2f} (wake-up) / - / "
                f"{_steal_pct(r) if _steal_pct(r) is not None else float('nan'):.1f}" for r in res[name]))
            continue
        lines.append(f"- {name}: " + "; ".join(
            f"{r.get('missed_periods')} / {r['safe_steps']} / {r.get('latency_ms_p99') or float('nan'):.2f} / "
            f"{r['rmse_deg'] or float('nan'):.3f} / {_steal_pct(r) if _steal_pct(r) is not None else float('nan'):.1f}"
            for r in res[name]))
    return _emit(lines, args)


#: ``--period-cpu``: the composed real-time process's CPU is read per thread group; these are
#: the groups printed (``other``: rclpy's and numpy's helper threads, if any ran).
CPU_GROUPS = ("main", "dds.ev", "dds.shm", "dds.other", "other")
#: The composed process (plant + controller) in :func:`_processes`' naming.
COMPOSED = "plant_simulator+exo_controller"


def period_cpu(args) -> str:
    """CPU per 1 ms control period of the composed real-time process (``exo-bringup --mode realtime
    --compose``, CT at 1 kHz, every measure on: SCHED_FIFO as :func:`_params_file` sets it), as is
    and with each ``--compare-env`` (for example ``PYTHONPATH=<an older checkout's src/*>``: the
    code before a change), interleaved round by round; the markdown section of the results.

    The CPU is the scheduler's on-CPU time of every thread of the process (``schedstat``, ns)
    from the plant's start of stepping to its last reading, divided by the periods stepped;
    split by thread group (:data:`CPU_GROUPS`); the other processes (recorder, gait player)
    beside it. Ratios are to the first ``--compare-env`` variant (the reference, measured in the
    same series), else to "as is". A run that did not sustain its rate (periods caught up late or
    on the safe torque: the controller answers fewer states) costs less per period, so the
    medians are also given over the sustained runs alone."""
    folder = Path(tempfile.mkdtemp(prefix="exo_bench_cpu_"))
    envs = []
    for i, spec in enumerate(args.compare_env or []):
        var, _, value = spec.partition("=")
        envs.append((f"[{i + 1}] {var}={value if len(value) < 40 else '...' + value[-37:]}", {var: value}))
    envs.append(("as is", {}))
    params = _params_file(folder, ({}, {}, {}))
    cycles = args.rt_cycles
    res: dict[str, list] = {name: [] for name, _ in envs}
    loads = [os.getloadavg()]
    print(f"CPU per period of the composed real-time process, CT 1 kHz, {cycles} cycles x {args.period_cpu_runs} "
          f"rounds x {len(envs)} variants; {_load()}", flush=True)
    for i in range(args.period_cpu_runs):
        k = i % len(envs)
        for name, env in envs[k:] + envs[:k]:
            sched: dict = {}
            bag, cpu, threads, _ = one_run("realtime", 1000.0, cycles, "ct", env_extra=env, compose=True,
                                           params=params, sched=sched, ok_codes=(0, 1, 3))
            fin = finished(bag)
            steps = max(fin["steps"], 1)
            row = {"groups": {g: v / steps * 1e6 for g, v in threads.get(COMPOSED, {}).items()},
                   "others": {n: sum(th.values()) / steps * 1e6 for n, th in threads.items() if n != COMPOSED},
                   "wait": (sched[COMPOSED][1] / steps * 1e6) if COMPOSED in sched else None,
                   "late": fin.get("missed_periods"), "safe": fin["safe_steps"],
                   "p99": fin.get("latency_ms_p99"), "steps": fin["steps"], "load": os.getloadavg()[0],
                   "sustained": bool(fin.get("sustained"))}
            row["total"] = sum(row["groups"].values())
            res[name].append(row)
            print(f"  {name}: {row['total']:.0f} us/period (" +
                  ", ".join(f"{g} {v:.0f}" for g, v in sorted(row["groups"].items())) +
                  f"), late {row['late']}, safe {row['safe']}, latency p99 {row['p99'] or float('nan'):.2f} ms, "
                  f"load {row['load']:.1f}", flush=True)
    loads.append(os.getloadavg())

    def med(rows, f):
        vals = [v for v in (f(r) for r in rows) if v is not None]
        return statistics.median(vals) if vals else float("nan")

    ref_name = envs[0][0]
    ref_total = med(res[ref_name], lambda r: r["total"])
    ref_main = med(res[ref_name], lambda r: r["groups"].get("main"))
    # a run with many periods caught up late or on the safe torque does less work per period (the
    # controller answers only the newest state): the runs that sustained the rate compare alike
    ref_sustained = med([r for r in res[ref_name] if r["sustained"]], lambda r: r["total"])
    others = sorted({n for rows in res.values() for r in rows for n in r["others"]})
    lines = [f"### {args.label}", "",
             f"`{' '.join(['python', 'bench/bench_graph.py', *sys.argv[1:]])}`, "
             f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; composed process (plant + controller), CT at "
             f"1 kHz, {cycles} cycles ({res[envs[0][0]][0]['steps'] if res[envs[0][0]] else '?'} periods) per run, "
             f"every real-time measure on (SCHED_FIFO 50); {args.period_cpu_runs} interleaved rounds of {len(envs)} "
             f"variants; load average {' '.join(f'{x:.1f}' for x in loads[0])} at the start, "
             f"{' '.join(f'{x:.1f}' for x in loads[1])} at the end, on {os.cpu_count()} CPUs. CPU: the scheduler's "
             f"on-CPU time of the process's threads (schedstat) over the run, per period; medians over the rounds; "
             f"ratios to {ref_name}.", "",
             "| variant | CPU, us/period (x ref) | sustained runs only: CPU, us/period (x ref; runs) | "
             "main thread (x ref) | " + " | ".join(g for g in CPU_GROUPS[1:]) +
             " | " + " | ".join(f"{n}, us/period" for n in others) +
             " | late periods | safe-torque periods | latency p99, ms | main-thread run-queue wait, us/period |",
             "| --- " * (8 + len(CPU_GROUPS) - 1 + len(others)) + "|"]
    for name, _ in envs:
        rows = res[name]
        if not rows:
            continue
        tot = med(rows, lambda r: r["total"])
        main = med(rows, lambda r: r["groups"].get("main"))
        kept = [r for r in rows if r["sustained"]]
        sus = med(kept, lambda r: r["total"])
        lines.append(
            f"| {name} | {tot:.0f} ({tot / ref_total:.2f}) | {sus:.0f} ({sus / ref_sustained:.2f}; {len(kept)}) | "
            f"{main:.0f} ({main / ref_main:.2f}) | " +
            " | ".join(f"{med(rows, lambda r, g=g: r['groups'].get(g, 0.0)):.0f}" for g in CPU_GROUPS[1:]) + " | " +
            " | ".join(f"{med(rows, lambda r, n=n: r['others'].get(n)):.0f}" for n in others) +
            f" | {med(rows, lambda r: r['late']):.0f} | {med(rows, lambda r: r['safe']):.0f} | "
            f"{med(rows, lambda r: r['p99']):.2f} | {med(rows, lambda r: r['wait']):.1f} |")
    lines += ["", "Per run (CPU us/period: total / main thread; late periods; sustained):", ""]
    for name, _ in envs:
        lines.append(f"- {name}: " + "; ".join(f"{r['total']:.0f} / {r['groups'].get('main', 0.0):.0f}; {r['late']}; "
                                               f"{'yes' if r['sustained'] else 'no'}" for r in res[name]))
    return _emit(lines, args)


def _emit(lines: list[str], args) -> str:
    """A section's lines as text: printed, and written into ``--markdown`` under ``--label``."""
    text = "\n".join(lines + [""])
    print(text)
    if args.markdown:
        _write_section(Path(args.markdown), args.label, text)
    return text


def _write_section(path: Path, label: str, text: str) -> None:
    """Put ``text`` (a ``### label`` section) into ``path``: in place of a section of the same
    label, else before the ``<!-- end of bench results -->`` marker, else at the end (every other
    part of the file is kept)."""
    marker = "<!-- end of bench results -->"
    old = path.read_text() if path.exists() else ""
    head = f"### {label}\n"
    body = text.rstrip() + "\n\n"
    if head in old:
        start = old.index(head)
        ends = [x for x in (old.find("\n### ", start + len(head)), old.find(marker, start)) if x >= 0]
        end = min(ends) + (1 if ends and old[min(ends)] == "\n" else 0) if ends else len(old)
        new = old[:start] + body + old[end:]
    elif marker in old:
        new = old.replace(marker, body + marker)
    else:
        new = old + ("\n" if old and not old.endswith("\n") else "") + body
    path.write_text(new)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cycles", type=int, default=4)
    ap.add_argument("--lockstep-runs", type=int, default=3)
    ap.add_argument("--realtime-runs", type=int, default=1, help="per law (CT and PD, 1 kHz)")
    ap.add_argument("--profile", action="store_true", help="py-spy each node: main-thread time per operation")
    ap.add_argument("--compose", action="store_true",
                    help="also run every lock-step run with the plant and the controller in one process "
                         "(exo-bringup --compose), interleaved")
    ap.add_argument("--compare-env", metavar="VAR=VALUE", action="append",
                    help="also run every lock-step run and ping-pong (with --ablation: every real-time variant) with this "
                         "variable set (interleaved; "
                         "repeatable: one variant each)")
    ap.add_argument("--ablation", action="store_true",
                    help="real-time ablation: CT runs of every measure switched off alone (composed and separate), "
                         "interleaved; no other runs unless asked for")
    ap.add_argument("--ablation-runs", type=int, default=3, help="rounds of the ablation")
    ap.add_argument("--rt-cycles", type=int, default=2, help="cycles per real-time ablation run")
    ap.add_argument("--only", action="append", help="ablation variants whose name contains this (repeatable)")
    ap.add_argument("--label", default="idle", help="ablation: the section's title (e.g. 'under load')")
    ap.add_argument("--markdown", help="ablation: write the results as a section of this file (docs/realtime.md)")
    ap.add_argument("--period-cpu", action="store_true",
                    help="CPU per control period of the composed real-time process (CT, 1 kHz), as is and with each "
                         "--compare-env, interleaved; no other runs")
    ap.add_argument("--period-cpu-runs", type=int, default=3, help="rounds of --period-cpu")
    args = ap.parse_args()
    if args.period_cpu:
        period_cpu(args)
        return
    if args.ablation:
        ablation(args)
        return
    if args.lockstep_runs:
        lockstep(args)
    for law in ("ct", "pd"):
        runs = []
        for _ in range(args.realtime_runs):
            bag, *_ = one_run("realtime", 1000.0, max(2, args.cycles // 2), law)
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
