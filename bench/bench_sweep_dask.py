"""Throughput of a sweep: the serial path against a local Dask cluster, measured in the same run.

The sweep is ``config/sweep_example.yaml`` (18 points: delay x torque bandwidth x armature, M01 at
three speeds and P02, three laws) with ``--trials`` Monte Carlo trials. Every figure is simulated
trial-seconds per wall second (the sum of every row's cycle duration over the sweep's wall time,
results written); the ratios are what to compare (the VM is shared: absolute times are noisy).

Cases, each into a fresh folder, interleaved over ``--rounds`` rounds (best of the rounds):

- serial: :func:`exo_study.sweep.run_sweep`, the compiled kernel on every core (the reference);
- a local cluster of ``--workers`` worker processes, one thread each, the kernel on one thread per
  task, chunks of ``--chunk-trials`` (and of every value given);
- the same cluster with its workers as threads of this process.

The clusters are started, and every worker warmed (imports, the kernel's cache), before the clock
starts; their start-up is printed on its own.

Usage: ``python bench/bench_sweep_dask.py [--trials N] [--workers N] [--chunk-trials N ...] [--rounds N]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import tempfile
import time
from pathlib import Path

import pyarrow.parquet as pq

from exo_study import sweep
from exo_study.sweep_dask import ClusterOptions, WorkerKind, open_client, run_sweep_dask

ROOT = Path(__file__).resolve().parents[1]


def _spec(folder: Path, trials: int) -> sweep.SweepSpec:
    text = (ROOT / "config" / "sweep_example.yaml").read_text().replace("trials: 20 ", f"trials: {trials} ")
    f = folder / f"sweep_{trials}.yaml"
    f.write_text(text)
    return sweep.load_sweep(f)


def _trial_seconds(out: Path) -> float:
    return float(sum(pq.read_table(out / "results.parquet", columns=["period_s"]).column(0).to_pylist()))


def _timed(label: str, out: Path, run) -> float:
    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    run(out)
    wall = time.perf_counter() - t0
    ts = _trial_seconds(out)
    print(f"  {label:<58} {wall:7.2f} s wall {ts:8.0f} trial-s {ts / wall:7.0f} trial-s/s")
    return ts / wall


def _warm(spec: sweep.SweepSpec) -> None:
    """One trial of point 0 on the calling worker: imports, conditions, the kernel's cache."""
    sweep.run_chunk(spec, sweep.Chunk(0, 0, 1))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=60, help="trials per subject and point (default 60)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--chunk-trials", type=int, nargs="+", default=[20, 60])
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
          f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    with tempfile.TemporaryDirectory(prefix="exo_bench_sweep_") as tmp:
        tmp = Path(tmp)
        spec = _spec(tmp, args.trials)
        print(f"sweep: {len(spec.points)} points x 4 conditions (M01 at 3 speeds, P02 at 1) x "
              f"{len(spec.controllers)} laws x {args.trials} trials")
        _warm(spec)
        best: dict[str, float] = {}
        clusters = {}
        stack = []
        for kind in (WorkerKind.PROCESSES, WorkerKind.THREADS):
            t0 = time.perf_counter()
            cm = open_client(ClusterOptions(workers=args.workers, kind=kind))
            client = cm.__enter__()
            stack.append(cm)
            client.run(_warm, spec)
            print(f"local cluster of {args.workers} worker {kind.value}: started and warmed in "
                  f"{time.perf_counter() - t0:.1f} s")
            clusters[kind] = client
        try:
            for r in range(args.rounds):
                print(f"round {r + 1}")
                cases = [("serial (run_sweep, kernel on every core)",
                          lambda out: sweep.run_sweep(spec, out, figures=False))]
                for kind, client in clusters.items():
                    for c in args.chunk_trials:
                        cases.append((f"dask {args.workers} {kind.value}, chunks of {c} trials",
                                      lambda out, client=client, c=c: run_sweep_dask(spec, out, client, c,
                                                                                     figures=False)))
                for label, run in cases:
                    rate = _timed(label, tmp / "out", run)
                    best[label] = max(best.get(label, 0.0), rate)
        finally:
            for cm in reversed(stack):
                cm.__exit__(None, None, None)
    serial = best.pop("serial (run_sweep, kernel on every core)")
    print(f"best of {args.rounds}: serial {serial:.0f} trial-s/s")
    for label, rate in best.items():
        print(f"  {label:<58} {rate:7.0f} trial-s/s  -> {rate / serial:.2f} x serial")
    print(f"load average at the end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
