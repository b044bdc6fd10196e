"""Benchmark of the coupled plant (exo_human): integrator accuracy/cost, throughput against the
rigid plant in the same run, convergence to the rigid model, and PD's loop-rate limit.

Writes the measured tables into docs/human_in_the_loop.md between the BENCH markers (the prose
around them is kept). Usage: ``python bench/bench_human.py [--quick]``.
"""

from __future__ import annotations

import argparse
import platform
import re
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from exo_control.laws import make_law
from exo_dynamics import ExoModel, Subject
from exo_dynamics.joints import clinical_rate_to_model
from exo_gait_player.default import default_reference
from exo_human import CoupledPlant, CoupledSettings, HumanParams, run_trials
from exo_study.protocol import initial_offsets_deg
from exo_sim.simulate import SimSettings, simulate

DOC = Path(__file__).resolve().parents[1] / "docs" / "human_in_the_loop.md"
SUBJECT = Subject.from_preset("M01")
MODEL = ExoModel.from_subject(SUBJECT)
REF = default_reference(1.2)


def radau_run(plant, law, offsets, duration):
    """The same sampled loop with scipy's implicit Radau over each control period (1 row)."""
    q0, qd0, _ = REF.evaluate(0.0)
    qa = q0 + clinical_rate_to_model(offsets[:1])
    x = plant.pack_state(plant.settle_human(qa), qa, qd0[None], qd0[None])[0]
    period = 1e-3
    out = []
    for k in range(int(round(duration / period))):
        t = k * period
        q_d, qd_d, qdd_d = REF.evaluate(t)
        tau = law(x[6:12][None], x[18:24][None], q_d[None], qd_d[None], qdd_d[None])[0]
        if k % 10 == 0:
            out.append(x[6:12].copy())
        sol = solve_ivp(lambda s, y: plant.derivative(y, tau, s)[0], (t, t + period), x, method="Radau",
                        rtol=1e-6, atol=1e-8)
        x = sol.y[:, -1]
    return np.array(out)


def accuracy_table(quick: bool) -> str:
    law = make_law("ct", MODEL)
    offsets = initial_offsets_deg(seed=11, condition_index=0, trials=1)
    full = 0.3 if quick else REF.period
    lines = ["| cuffs | integrator | sub-steps per 1 ms | max encoder error (rad) | max cuff force error (N) | "
             "wall s per trial-second |", "| --- | --- | --- | --- | --- | --- |"]
    base = HumanParams.load().with_misalignment_mm(knee=(0.0, 10.0))
    for label, factor, duration in (("default (4.5 kN/m)", 1.0, full), ("x10 (45 kN/m)", 10.0, full),
                                    ("x1000 (4.5 MN/m, first 0.3 s)", 1000.0, 0.3)):
        plant = CoupledPlant(SUBJECT, base.with_cuffs_scaled(factor))
        ref = run_trials(plant, law, REF, offsets, duration=duration,
                         settings=CoupledSettings(step_ratio=0.05)).result
        for ratio in (2.0, 1.0, 0.5, 0.25):
            t0 = time.perf_counter()
            r = run_trials(plant, law, REF, offsets, duration=duration,
                           settings=CoupledSettings(step_ratio=ratio)).result
            wall = time.perf_counter() - t0
            eq = np.abs(r.q_exo - ref.q_exo).max()
            ef = np.abs(r.cuff_force - ref.cuff_force).max()
            lines.append(f"| {label} | RK4, h = {ratio:g} / max_rate | {r.info['substeps']} | {eq:.2e} | {ef:.2e} | "
                         f"{wall / duration:.2f} |")
        rd = 0.1
        t0 = time.perf_counter()
        qr = radau_run(plant, law, offsets, rd)
        wall = time.perf_counter() - t0
        eq = np.abs(qr - ref.q_exo[0, :len(qr)]).max()
        lines.append(f"| {label} | scipy Radau (implicit) per period, rtol 1e-6 | adaptive | {eq:.2e} (first 0.1 s) "
                     f"| - | {wall / rd:.2f} |")
    return "\n".join(lines)


def throughput(rows: int) -> str:
    from dataclasses import replace

    from exo_sim.fast import simulate_compiled
    from exo_human import CoupledSettings

    law = make_law("ct", MODEL)
    offsets = initial_offsets_deg(seed=5, condition_index=0, trials=rows)
    q0, qd0, _ = REF.evaluate(0.0)
    qa0 = q0 + clinical_rate_to_model(offsets)
    qda0 = np.broadcast_to(qd0, qa0.shape)
    plant = CoupledPlant(SUBJECT, HumanParams.load())
    wearer = CoupledPlant(SUBJECT, replace(HumanParams.load(), human_effort=0.5), reference=REF.evaluate)
    plain = (lambda *a: law(*a))   # a plain callable: the compiled engine's per-period path
    compiled = CoupledSettings(engine="compiled")
    # compile / load the kernels outside the timing
    simulate_compiled(MODEL.leg_dynamics(), law, REF.evaluate, qa0[:1], qda0[:1], 0.02, SimSettings())
    run_trials(plant, law, REF, offsets[:1], duration=0.02, settings=compiled)
    run_trials(plant, plain, REF, offsets[:1], duration=0.02, settings=compiled)
    res = {}
    for rep in range(9):  # interleaved, best of nine (a compiled run takes tens of ms: a loaded machine)
        for key, fn in (
                ("rigid", lambda: simulate(MODEL.leg_dynamics(), law, REF.evaluate, qa0, qda0, REF.period, SimSettings())),
                ("rigid_compiled", lambda: simulate_compiled(MODEL.leg_dynamics(), law, REF.evaluate, qa0, qda0,
                                                             REF.period, SimSettings())),
                ("coupled", lambda: run_trials(plant, law, REF, offsets)),
                ("coupled_compiled", lambda: run_trials(plant, law, REF, offsets, settings=compiled)),
                ("coupled_compiled_effort", lambda: run_trials(wearer, law, REF, offsets, settings=compiled)),
                ("coupled_periods", lambda: run_trials(plant, plain, REF, offsets, settings=compiled))):
            if rep > 1 and key in ("rigid", "coupled"):  # the slow numpy paths: best of two
                continue
            t0 = time.perf_counter()
            out = fn()
            res.setdefault(key, []).append(time.perf_counter() - t0)
            if key == "coupled":
                sub = out.result.info["substeps"]
    trial_s = rows * REF.period
    v = {k: trial_s / min(t) for k, t in res.items()}
    return (f"| plant | trial-seconds per second ({rows} CT trials of one {REF.period:.3f} s cycle, 1 kHz sampled) |\n"
            f"| --- | --- |\n| rigid, numpy path (exo_sim.simulate, RK4 1 ms) | {v['rigid']:.2f} |\n"
            f"| rigid, compiled path (exo_sim.fast.simulate_compiled) | {v['rigid_compiled']:.2f} |\n"
            f"| coupled, numpy path (exo_human, default cuffs, {sub} RK4 sub-step(s) per ms) | {v['coupled']:.2f} |\n"
            f"| coupled, compiled path (exo_human.compiled.run_rows: the whole loop, the registered law inside) | "
            f"{v['coupled_compiled']:.2f} |\n"
            f"| coupled, compiled path, human_effort 0.5 (the wearer's torque tabulated at every RK4 stage) | "
            f"{v['coupled_compiled_effort']:.2f} |\n"
            f"| coupled, compiled per-period path (a plain callable law, called from Python each period) | "
            f"{v['coupled_periods']:.2f} |\n"
            f"| **ratio coupled / rigid, numpy paths** | **{v['coupled'] / v['rigid']:.2f}** (issue target >= 0.25) |\n"
            f"| **ratio coupled / rigid, compiled paths** | **{v['coupled_compiled'] / v['rigid_compiled']:.2f}** "
            f"(issue target >= 0.25) |\n"
            f"| coupled compiled / coupled numpy | {v['coupled_compiled'] / v['coupled']:.1f} |")


def convergence(quick: bool) -> str:
    base = HumanParams.load().rigid_limit_settings()
    offsets = initial_offsets_deg(seed=7, condition_index=0, trials=1)
    q0, qd0, _ = REF.evaluate(0.0)
    qa0 = q0 + clinical_rate_to_model(offsets)
    lines = ["| law | cuff stiffness x default | sub-steps | encoder RMS error (rad) | human RMS error (rad) | "
             "torque RMS error (N m) |", "| --- | --- | --- | --- | --- | --- |"]
    slopes = []
    plan = {"ct": (10.0, 100.0, 1000.0), "pd": (1000.0, 4000.0)}
    if quick:
        plan = {"ct": (10.0, 100.0)}
    for name, factors in plan.items():
        law = make_law(name, MODEL)
        rigid = simulate(MODEL.leg_dynamics(), law, REF.evaluate, qa0, np.broadcast_to(qd0, qa0.shape), REF.period,
                         SimSettings(max_plant_dt=1.25e-4))
        eq = []
        for f in factors:
            r = run_trials(CoupledPlant(SUBJECT, base.with_cuffs_scaled(f)), law, REF, offsets).result
            e = [np.sqrt(np.mean((r.q_exo - rigid.q) ** 2)), np.sqrt(np.mean((r.q_human - rigid.q) ** 2)),
                 np.sqrt(np.mean((r.tau - rigid.tau) ** 2))]
            eq.append(e[0])
            lines.append(f"| {name.upper()} | {f:g} | {r.info['substeps']} | {e[0]:.2e} | {e[1]:.2e} | {e[2]:.2e} |")
        slopes.append(f"{name.upper()} {np.polyfit(np.log10(factors), np.log10(eq), 1)[0]:.2f}")
    return "\n".join(lines) + "\n\nLog-log slope of the encoder error against stiffness: " + ", ".join(slopes) + "."


def pd_rates() -> str:
    law = make_law("pd", MODEL)
    offsets = initial_offsets_deg(seed=7, condition_index=0, trials=1)
    lines = ["| PD on the default coupled plant, loop rate | diverged | at (s) | exoskeleton RMSE (deg) |",
             "| --- | --- | --- | --- |"]
    for rate in (1000.0, 2000.0, 4000.0):
        r = run_trials(CoupledPlant(SUBJECT, HumanParams.load()), law, REF, offsets,
                       settings=CoupledSettings(control_rate_hz=rate))
        d = bool(r.result.diverged[0])
        lines.append(f"| {rate:g} Hz | {'yes' if d else 'no'} | {r.result.diverged_at_s[0]:.3f} | "
                     f"{r.metrics.exo_rmse_mean_deg[0]:.3f} |" if d else
                     f"| {rate:g} Hz | no | - | {r.metrics.exo_rmse_mean_deg[0]:.3f} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="shorter runs (a smoke test of the script)")
    ap.add_argument("--rows", type=int, default=20)
    ap.add_argument("--only", nargs="*", default=None, help="sections to run (THROUGHPUT ACCURACY PD_RATES "
                    "CONVERGENCE); the others keep their text in the document")
    args = ap.parse_args()
    sections = {}
    for key, fn in (("THROUGHPUT", lambda: throughput(args.rows)), ("ACCURACY", lambda: accuracy_table(args.quick)),
                    ("PD_RATES", pd_rates), ("CONVERGENCE", lambda: convergence(args.quick))):
        if args.only is not None and key not in args.only:
            continue
        t0 = time.perf_counter()
        sections[key] = fn()
        print(f"--- {key} ({time.perf_counter() - t0:.0f} s)\n{sections[key]}\n", flush=True)
    stamp = (f"Measured by `bench/bench_human.py` on {platform.node()} ({platform.processor() or platform.machine()}, "
             f"{__import__('os').cpu_count()} cores, shared with other jobs), {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}.")
    text = DOC.read_text()
    for key, body in sections.items():
        text = re.sub(rf"<!-- BENCH {key} -->.*?<!-- /BENCH {key} -->",
                      f"<!-- BENCH {key} -->\n{stamp}\n\n{body}\n<!-- /BENCH {key} -->", text, flags=re.S)
    DOC.write_text(text)
    print(f"wrote {DOC}")


if __name__ == "__main__":
    main()
