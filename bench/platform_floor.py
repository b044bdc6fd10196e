"""The platform's floor for real-time late periods: a loop that does nothing but keep the plant's
schedule, with the plant's real-time measures, on the plant's CPU (issue #20 item 3).

What it answers: of the late periods a real-time run counts, how many would an ideal loop, one
whose every period costs nothing, count on this machine at this moment? On a virtual machine the
hypervisor can take a vCPU away for milliseconds whatever the guest does (host steal); a loop
that sleeps to each period boundary also pays the wake-up. Both are the platform's, not the
stack's. ``bench/bench_graph.py --ablation`` runs this as a variant of its own, interleaved with
the real-time runs, so that the two are read side by side.

The loop is the plant's pacer (:meth:`exo_sim.plant_node.PlantSimulator.spin`) without the
plant: it sleeps to the next boundary epoch + k P, wakes, and counts the periods ended by then
with the plant's own rules (:func:`exo_sim.stepping.periods_ended`, :func:`exo_sim.stepping.next_tick`):
a wake-up more than half a period late makes periods caught up late, as it would in the plant. It is cyclictest's
measurement (absolute period boundaries, SCHED_FIFO, mlockall, a 0 us CPU latency request), in
Python, as the plant is.

Usage: ``python bench/platform_floor.py [--periods 2102] [--rate-hz 1000]``; prints one JSON
object: ``late_periods``, ``late_ticks`` (the ticks that came late), wake-up lateness p50 / p99 /
max (us), ``host_steal_pct`` over the loop, the measures that applied.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from exo_ros_common import realtime
from exo_sim.stepping import next_tick, periods_ended


def floor(periods: int, rate_hz: float, settings: realtime.RealtimeSettings | None = None,
          lead_s: float = 0.05) -> dict:
    """Keep the plant's schedule for ``periods`` periods at ``rate_hz`` with ``settings`` (the
    plant's defaults: :class:`exo_ros_common.realtime.RealtimeSettings`) applied to this process;
    time 0 is ``lead_s`` after the call. Returns the counts (see the module docstring)."""
    report, guard = realtime.apply(settings or realtime.RealtimeSettings())
    period = 1.0 / rate_hz
    lateness = np.empty(periods + 2)
    late_ticks: list[tuple[float, int]] = []
    late = ticks = 0
    k = 0
    before = realtime.CpuTimes.now()
    epoch = time.monotonic() + lead_s
    due_at = epoch + period
    while k < periods:
        wait = due_at - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        now = time.monotonic()
        if ticks < lateness.size:
            lateness[ticks] = now - due_at
        ticks += 1
        due = periods_ended(now, epoch, period)
        behind = min(due, periods) - k
        if behind > 1:
            late += behind - 1
            late_ticks.append((round(k * period, 6), behind - 1))
        k += max(behind, 0)
        due_at = next_tick(due_at, now, period)
    after = realtime.CpuTimes.now()
    guard.stop()
    realtime.release_cpu_latency()
    us = lateness[:min(ticks, lateness.size)] * 1e6
    steal = realtime.steal_share(before, after)
    return {"periods": periods, "rate_hz": rate_hz, "late_periods": late, "late_ticks": late_ticks[:64],
            "wake_late_us_p50": float(np.percentile(us, 50)), "wake_late_us_p99": float(np.percentile(us, 99)),
            "wake_late_us_max": float(us.max()),
            "host_steal_pct": None if steal is None else 100.0 * steal, "realtime": report.to_dict()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--periods", type=int, default=2102, help="periods to keep (a 2-cycle run at 1 kHz: 2102)")
    ap.add_argument("--rate-hz", type=float, default=1000.0)
    args = ap.parse_args()
    print(json.dumps(floor(args.periods, args.rate_hz)))


if __name__ == "__main__":
    main()
