"""Sweep throughput of the adaptive and sliding-mode laws against computed torque, measured in
the same run (issue #22 target: the adaptive law's sweep throughput at least half of CT's).

The sweep is the robustness mismatch sweep's shape: random +/- 30 % model mismatch (each trial its
own controller model), 5 subjects at their first paper speed, ``--trials`` trials each, sampled at
1 kHz, one cycle per trial, the compiled engine on all cores (and, with ``--numpy``, the numpy
engine). Each law's run is repeated ``--rounds`` times in rotating order (the VM is shared: the
ratio of the medians is what to compare, absolute rates are noisy).

Usage: ``python bench/bench_adaptive.py [--trials N] [--rounds N] [--numpy]``. Every measurement
is printed as it is taken (the numpy engine is about two orders of magnitude slower: with
``--numpy`` use a few trials and one round).
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from exo_dynamics import ExoModel
from exo_gait_player.default import default_reference
from exo_study import paper
from exo_study.experiment import Condition, ExperimentSpec, run_experiment
from exo_sim.fast import Engine
from exo_sim.mismatch import ModelMismatch
from exo_sim.simulate import SimSettings

LAWS = ("ct", "adaptive", "sliding_mode")


def conditions():
    out = []
    for s in ("M01", "M02", "P01", "P02", "P03"):
        v = paper.paper_speed(s)[0]
        out.append(Condition(f"{s} ({v:g} m/s)", ExoModel.from_subject(s), default_reference(v, extrapolate=True),
                             speed_m_s=v))
    return tuple(out)


def rate(law, conds, trials, engine) -> float:
    spec = ExperimentSpec(conditions=conds, controllers=(law,), trials=trials, modes=(SimSettings("sampled", 1000.0),),
                          model_mismatch=ModelMismatch(random_percent=30.0), engine=engine)
    t0 = time.perf_counter()
    res = run_experiment(spec)
    return res.simulated_s / (time.perf_counter() - t0)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=40)
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--numpy", action="store_true", help="also the numpy engine")
    args = p.parse_args(argv)
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()}", flush=True)
    conds = conditions()
    engines = [Engine.COMPILED] + ([Engine.NUMPY] if args.numpy else [])
    for engine in engines:
        for law in LAWS:                       # warm-up: compile / load the cache, build the models
            rate(law, conds, 2, engine)
        rates = {law: [] for law in LAWS}
        for r in range(args.rounds):
            order = LAWS[r % len(LAWS):] + LAWS[:r % len(LAWS)]
            for law in order:
                rates[law].append(rate(law, conds, args.trials, engine))
                print(f"  engine {engine.value}, round {r + 1}/{args.rounds}: {law} {rates[law][-1]:.3g} trial-s/s",
                      flush=True)   # as measured: a long numpy run shows its progress
        med = {law: float(np.median(v)) for law, v in rates.items()}
        print(f"engine {engine.value}: 5 subjects x {args.trials} trials, random +/-30 % mismatch, sampled 1 kHz, "
              f"{args.rounds} rounds", flush=True)
        for law in LAWS:
            print(f"  {law:<13} median {med[law]:8.3g} trial-s/s  (rounds: {', '.join(f'{x:.3g}' for x in rates[law])})"
                  f"  ratio to CT {med[law] / med['ct']:.2f}", flush=True)


if __name__ == "__main__":
    main()
