"""Speed of the offline study: wall time and simulated seconds per wall second.

The issue's case: 5 subjects x 3 laws x 100 Monte Carlo trials, sampled control at 1 kHz, on the
embedded normative trajectory (each subject at one speed: its paper speed, M01 at 1.2 m/s), plus
the default study (the paper's seven conditions) in both modes for reference, and the cost of
the controller's sampled reference modes (hermite, hold, fd at 100 Hz) as ratios against the
exact reference measured in the same run, and the cost of the disturbed loop (exo_sim.disturbances:
1-period delay + sensor noise) as a ratio against the undisturbed loop.
Usage: ``python bench/bench_experiment.py [--trials N]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

from exo_control.desired import ReferenceMode
from exo_dynamics import ExoModel
from exo_gait_player.default import default_reference
from exo_sim import paper
from exo_sim.disturbances import Disturbances
from exo_sim.experiment import Condition, ExperimentSpec, run_experiment
from exo_sim.simulate import SimSettings


def conditions(pairs):
    return tuple(Condition(f"{s} ({v:g} m/s)", ExoModel.from_subject(s),
                           default_reference(v, extrapolate=True), speed_m_s=v) for s, v in pairs)


def run(label, conds, trials, modes, reference=ReferenceMode.EXACT, disturbances=Disturbances()):
    spec = ExperimentSpec(conditions=conds, trials=trials, modes=modes, reference_mode=reference,
                          disturbances=disturbances)
    t0 = time.perf_counter()
    res = run_experiment(spec)
    wall = time.perf_counter() - t0
    sim_s = sum(c.period for c in conds) * trials * len(spec.controllers) * len(modes)
    print(f"{label:<58} {wall:7.2f} s wall  {sim_s:8.0f} trial-s simulated  "
          f"{sim_s / wall:8.0f} simulated s per wall s  ({len(res.rows)} trials)")
    return wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=100)
    args = ap.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    five = conditions([("M01", 1.2), ("M02", 0.7), ("P01", 1.45), ("P02", 1.40), ("P03", 1.30)])
    wall = run("5 subjects x 3 laws x trials, sampled 1 kHz (goal < 10 s)", five, args.trials,
               (SimSettings("sampled", 1000.0),))
    print(f"  -> {'meets' if wall < 10 else 'MISSES'} the 10 s goal")
    seven = conditions(paper.CONDITIONS)
    run("paper's 7 conditions x 3 laws x trials, sampled 1 kHz", seven, args.trials,
        (SimSettings("sampled", 1000.0),))
    run("paper's 7 conditions x 3 laws x trials, continuous", seven, args.trials,
        (SimSettings("continuous"),))
    base = run("5 subjects, sampled 1 kHz, reference exact", five, args.trials, (SimSettings("sampled", 1000.0),))
    for mode in (ReferenceMode.HERMITE, ReferenceMode.HOLD, ReferenceMode.FD):
        w = run(f"5 subjects, sampled 1 kHz, reference {mode.value}@100Hz", five, args.trials,
                (SimSettings("sampled", 1000.0),), mode)
        print(f"  -> {mode.value}: {w / base:.2f} x the exact reference's wall time (same run)")
    dist = Disturbances(delay_periods=1, position_noise_sd_rad=1e-3, velocity_noise_sd_rad_s=1e-2)
    w = run("5 subjects, sampled 1 kHz, delay 1 + sensor noise", five, args.trials,
            (SimSettings("sampled", 1000.0),), disturbances=dist)
    print(f"  -> disturbed loop: {w / base:.2f} x the undisturbed wall time (same run)")


if __name__ == "__main__":
    main()
