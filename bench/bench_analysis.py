"""Speed of ``exo-analyze`` on a long bag: the issue's one-hour case at 1 kHz.

Writes (not timed) a bag shaped like the node graph's: ``/joint_states`` at 1 kHz (9 joints,
position, velocity, effort), ``/exo_controller/commands`` at 1 kHz (Float64MultiArray, 6),
``/desired_joint_states`` at 100 Hz, the latched reference, for ``--minutes`` of simulated time
(default 60: 3.6 M states + 3.6 M commands + 0.36 M desired), the plant following the
reference with an offset. Then times, in this process, the whole analysis (read and decode,
alignment on the 100 Hz grid, per-cycle metrics of every gait cycle) and, as the reference,
the read alone; prints messages per second. Goal: the one-hour bag in under 30 s.

Usage: ``python bench/bench_analysis.py [--minutes M] [--keep DIR]``
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from exo_dynamics.joints import COORDINATE_NAMES, JOINT_NAMES, TRUNK_UPRIGHT
from exo_gait_player.default import default_reference
from exo_gait_player.reference import encode_broadcast
from exo_analysis.analysis import analyze_bags
from exo_bag.writer import BagWriter
from exo_bag.reader import read_bag
from exo_bag.cdr import encode_float64_multiarray, encode_joint_state, encode_string


def write(path: Path, minutes: float) -> int:
    ref = default_reference(1.2)
    n = int(minutes * 60 * 1000)
    settings = {"controller": "ct", "subject": "M01", "speed_m_s": 1.2, "mode": "lockstep",
                "control_rate_hz": 1000.0,
                "effort_convention": "joint_states effort = torque held over the control period ending at the stamp"}
    cycles = int(np.ceil(n / 1000 / ref.period))
    count = 0
    with BagWriter(path, settings={**settings, "settings_json": json.dumps(settings)}) as w:
        c_ref = w.add_topic("/gait_reference", "std_msgs/msg/String")
        c_js = w.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        c_cmd = w.add_topic("/exo_controller/commands", "std_msgs/msg/Float64MultiArray")
        c_d = w.add_topic("/desired_joint_states", "sensor_msgs/msg/JointState")
        w.write(c_ref, encode_string(encode_broadcast(ref, 0, cycles, 100.0)), 0)
        block = 10_000
        for start in range(0, n, block):
            t = np.arange(start, min(n, start + block)) * 1e-3
            q, qd, _ = ref.evaluate(t)
            for i in range(len(t)):
                ns = (start + i) * 1_000_000
                pos = [TRUNK_UPRIGHT, *(q[i] + 0.01).tolist(), 0.0, 0.0]
                vel = [0.0, *qd[i].tolist(), 0.0, 0.0]
                eff = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 0.0, 0.0]
                w.write(c_js, encode_joint_state(ns, COORDINATE_NAMES, pos, vel, eff), ns)
                w.write(c_cmd, encode_float64_multiarray(eff[1:7]), ns + 1)
                count += 2
                if (start + i) % 10 == 0:
                    w.write(c_d, encode_joint_state(ns, JOINT_NAMES, q[i], qd[i]), ns + 2)
                    count += 1
    return count


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--keep", type=Path, help="write the bag here and keep it")
    args = ap.parse_args()
    work = args.keep or Path(tempfile.mkdtemp(prefix="exo_bench_analysis_"))
    bag = work / "long_bag"
    if not bag.exists():
        t0 = time.perf_counter()
        n = write(bag, args.minutes)
        print(f"wrote {n} messages ({args.minutes:g} min at 1 kHz) in {time.perf_counter() - t0:.0f} s "
              f"(not part of the measurement)")
    t0 = time.perf_counter()
    b = read_bag(bag, ["/joint_states", "/desired_joint_states"])
    t_read = time.perf_counter() - t0
    n = sum(s.message_count for s in b.summary.topics.values())
    del b
    t0 = time.perf_counter()
    rows, _, problems = analyze_bags([bag])
    t_all = time.perf_counter() - t0
    print(f"read + decode (state and desired): {t_read:.1f} s")
    print(f"whole analysis: {t_all:.1f} s for {n} messages = {n / t_all / 1e6:.2f} M msg/s, "
          f"{len(rows)} gait cycles; analysis/read ratio {t_all / t_read:.2f}")
    hour = t_all * 60 / args.minutes
    print(f"one hour at 1 kHz: {hour:.1f} s {'(measured)' if args.minutes == 60 else '(extrapolated)'}; "
          f"goal < 30 s: {'met' if hour < 30 else 'MISSED'}")
    if problems.get(str(bag)):
        print("problems:", problems[str(bag)][:3])
    if not args.keep:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
