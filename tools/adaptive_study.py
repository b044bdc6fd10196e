"""The study of issue #22 item 6: the paper's laws and the two beyond it, over ten gait cycles,
where computed torque breaks (README "Which law when"; docs/adaptive.md).

One command (``make adaptive-study``, or ``python tools/adaptive_study.py``) writes, into
``docs/figures/``:

- ``law_study_cycles.csv``: one row per sweep, level, law and cycle (0 = the first): trials,
  diverged trials, mean and SD over the trials of the per-trial RMSE (clinical deg, the mean of the
  six joints' RMSE: the paper's metric), the mean torque RMS (N m) and the mean chattering (the
  torque's total variation per second summed over the joints at the 1 kHz samples,
  :func:`exo_study.metrics.torque_variation_per_s`, N m/s);
- ``law_study_<sweep>.png``: RMSE from the fifth cycle on (cycles 4-9), torque RMS and chattering
  against the sweep's level, one line per law; ``law_study_cycles.png``: RMSE per cycle at each
  sweep's hardest level;
- ``adaptive_estimate.csv`` / ``adaptive_estimate.png``: the adaptive estimate's trajectory from a
  +/- 30 % wrong model on the plant with an unknown 100:1 armature (the Gamma^-1-weighted
  parameter error per cycle and the gravity moments' relative error), the law stepped by its one
  definition, the plant by RK4 at the control period.

Every run is :func:`exo_study.experiment.run_experiment` with ``cycles`` (exo-experiment
``--cycles``'s path): M01 at 1.2 m/s (the embedded normative gait), ``--trials`` seeded trials per
point (the protocol's +/- 5 deg initial offsets, seed 0), the compiled engine sampled at 1 kHz,
samples kept at 1 kHz. The sweeps (the controller's model is M01's unless the sweep changes it):

- ``mismatch``: random segment mismatch of the controller's model, +/- 0, 10, 20, 30 % (each trial
  its own draw, seed 0);
- ``armature``: the plant's drive armature unknown to the controller: none, 7:1, 24:1, 100:1
  (``config/actuators.yaml``'s quasi_direct_7, geared_24, harmonic_100);
- ``payload``: a mass at each shank the controller's model lacks, 0, 1, 2, 3 kg (added to the
  shank rods, as the exoskeleton's components are);
- ``noise``: angle noise 0, 0.5, 1, 2 mrad SD with the rate estimated from the angles (finite
  difference, 50 Hz low-pass);
- ``delay``: an actuator delay of 0, 1, 2 control periods;
- ``bandwidth``: a first-order torque bandwidth of none, 50, 20 Hz.

Usage: ``python tools/adaptive_study.py [--trials N] [--cycles N] [--out DIR] [--sweeps NAME ...]``.
"""

from __future__ import annotations

import argparse
import csv
import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from exo_control.laws import DISPLAY_NAMES, make_law
from exo_control.laws.adaptive import P_GAMMA
from exo_control.mismatch import ModelMismatch
from exo_dynamics import ExoModel
from exo_dynamics.joints import clinical_rate_to_model
from exo_dynamics.regressor import leg_theta
from exo_gait_player.default import default_reference
from exo_study import protocol
from exo_study.experiment import Condition, ExperimentSpec, run_experiment
from exo_sim.disturbances import Disturbances, drive_armature
from exo_sim.simulate import SimSettings

LAWS = ("pd", "pd_g", "ct", "adaptive", "sliding_mode")
SPEED = 1.2
ARMATURE = 0.1   # kg m^2: harmonic_100 of config/actuators.yaml (100^2 x 1e-5)
#: the cycles (0-based) the "from the fifth cycle on" numbers average
LATE_FROM = 4


def _payload_condition(kg: float) -> Condition:
    base = ExoModel.from_subject("M01")
    subj = base.subject
    exo = dict(subj.exoskeleton_kg)
    for seg in ("l_shank", "r_shank"):
        exo[seg] += kg
    plant = ExoModel(replace(subj, exoskeleton_kg=exo))
    return Condition("M01 (1.2 m/s)", plant, default_reference(SPEED), controller_model=base, speed_m_s=SPEED)


def sweeps() -> dict[str, list[tuple[str, float, dict]]]:
    """sweep -> [(level label, level value, ExperimentSpec overrides)]."""
    est = dict(velocity_estimate=True, velocity_estimate_cutoff_hz=50.0, noise_seed=0)
    return {
        "mismatch": [(f"+/-{p:g} %", p, dict(model_mismatch=ModelMismatch(random_percent=float(p), seed=0)))
                     for p in (0, 10, 20, 30)],
        "armature": [("none", 0.0, {})] + [
            (f"{name.split('_')[-1]}:1", float(drive_armature(name)[0]),
             dict(disturbances=Disturbances(armature_kg_m2=drive_armature(name))))
            for name in ("quasi_direct_7", "geared_24", "harmonic_100")],
        "payload": [(f"{kg:g} kg", kg, dict(conditions=(_payload_condition(kg),))) for kg in (0.0, 1.0, 2.0, 3.0)],
        "noise": [(f"{sd * 1e3:g} mrad", sd, dict(disturbances=Disturbances(position_noise_sd_rad=sd, **est)))
                  for sd in (0.0, 0.5e-3, 1e-3, 2e-3)],
        "delay": [(f"{d} periods", d, dict(disturbances=Disturbances(delay_periods=d))) for d in (0, 1, 2)],
        "bandwidth": [("none" if math.isinf(f) else f"{f:g} Hz", f,
                       dict(disturbances=Disturbances(torque_bandwidth_hz=f))) for f in (math.inf, 50.0, 20.0)],
    }


def run_sweeps(args) -> list[dict]:
    model = ExoModel.from_subject("M01")
    base = dict(conditions=(Condition("M01 (1.2 m/s)", model, default_reference(SPEED), speed_m_s=SPEED),),
                controllers=LAWS, trials=args.trials, seed=0, cycles=args.cycles,
                modes=(SimSettings("sampled", 1000.0, output_dt=1e-3),))
    out = []
    for sweep, levels in sweeps().items():
        if args.sweeps and sweep not in args.sweeps:
            continue
        for label, value, over in levels:
            t0 = time.perf_counter()
            res = run_experiment(ExperimentSpec(**{**base, **over}))
            for law in LAWS:
                for c in range(args.cycles):
                    rs = [r for r in res.rows if r.controller == law and r.reading.cycle == c]
                    ok = [r for r in rs if r.metrics is not None]
                    rm = np.array([r.metrics.rmse_deg for r in ok])
                    out.append({
                        "sweep": sweep, "level": label, "level_value": value, "law": law, "cycle": c,
                        "trials": len(rs), "diverged": len(rs) - len(ok),
                        "rmse_deg": float(rm.mean()) if ok else None,
                        "rmse_sd_deg": float(rm.std(ddof=1)) if len(ok) > 1 else None,
                        "torque_rms_nm": float(np.mean([r.metrics.torque_rms_nm for r in ok])) if ok else None,
                        "torque_tv_nm_per_s": float(np.mean([r.metrics.torque_tv_nm_per_s for r in ok])) if ok else None})
            late = {law: np.mean([r["rmse_deg"] for r in out[-len(LAWS) * args.cycles:]
                                  if r["law"] == law and r["cycle"] >= LATE_FROM and r["rmse_deg"] is not None] or [np.nan])
                    for law in LAWS}
            print(f"{sweep:9s} {label:12s} " + "  ".join(f"{DISPLAY_NAMES[l]} {late[l]:.3f}" for l in LAWS)
                  + f"   ({time.perf_counter() - t0:.0f} s)", flush=True)
    return out


def estimate(args) -> list[dict]:
    """The adaptive estimate from a wrong model, stepped by the law's one definition."""
    model = ExoModel.from_subject("M01")
    ref = default_reference(SPEED)
    T, h = ref.period, 1e-3
    n = args.trials
    plant = model.leg_dynamics().with_armature(np.full(6, ARMATURE))
    ctrl = ModelMismatch(random_percent=30.0, seed=0).controller_dynamics([model], [n])
    law = make_law("adaptive", ctrl)
    gamma = law.params(n)[0, P_GAMMA:P_GAMMA + 24]
    truth = leg_theta(plant).reshape(24)
    x = law.initial_state(n)
    q0, qd0, _ = ref.evaluate(0.0)
    q = q0 + clinical_rate_to_model(protocol.initial_offsets_deg(0, 0, n, None))
    v = np.broadcast_to(qd0, q.shape).copy()
    E = [6, 7, 8, 18, 19, 20]

    def acc(qq, vv, tau):
        return plant.forward(qq, vv, tau)

    def weighted(x):
        return float(np.mean(np.sum((x - truth) ** 2 / gamma, axis=1)))

    def relative(x):
        return float(np.mean(np.abs(x[:, E] / truth[E] - 1.0)))

    rows = [{"cycle_end": 0, "weighted_error": weighted(x), "ratio": None, "E_relative_error": relative(x)}]
    steps = int(round(T / h))
    t = 0.0
    for c in range(args.cycles):
        for _ in range(steps):
            qd_, qdd_, qddd_ = (a[0] for a in ref.evaluate(np.array([t])))
            out = law.torque(x, t, q, v, np.broadcast_to(qd_, q.shape), np.broadcast_to(qdd_, q.shape),
                             np.broadcast_to(qddd_, q.shape), dt=h, parts=False)
            tau, x = out.tau, out.state
            k1q, k1v = v, acc(q, v, tau)
            k2q, k2v = v + 0.5 * h * k1v, acc(q + 0.5 * h * k1q, v + 0.5 * h * k1v, tau)
            k3q, k3v = v + 0.5 * h * k2v, acc(q + 0.5 * h * k2q, v + 0.5 * h * k2v, tau)
            k4q, k4v = v + h * k3v, acc(q + h * k3q, v + h * k3v, tau)
            q = q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
            v = v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
            t += h
        w = weighted(x)
        rows.append({"cycle_end": c + 1, "weighted_error": w, "ratio": w / rows[-1]["weighted_error"],
                     "E_relative_error": relative(x)})
        print(f"estimate, end of cycle {c + 1}: weighted error {w:.4g} (x{rows[-1]['ratio']:.3f}), gravity "
              f"moments E off by {100 * rows[-1]['E_relative_error']:.1f} % (mean)", flush=True)
    return rows


def write(rows, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    return path


def _late(rows, sweep, level, law, key):
    v = [r[key] for r in rows if r["sweep"] == sweep and r["level"] == level and r["law"] == law
         and r["cycle"] >= LATE_FROM and r[key] is not None]
    return float(np.mean(v)) if v else float("nan")


def figures(rows, est, out: Path, cycles: int) -> list[Path]:
    from exo_study.report import COLOURS, _plt

    plt = _plt()
    files = []
    names = list(dict.fromkeys(r["sweep"] for r in rows))
    for sweep in names:
        levels = list(dict.fromkeys(r["level"] for r in rows if r["sweep"] == sweep))
        fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
        for law in LAWS:
            for ax, key in zip(axes, ("rmse_deg", "torque_rms_nm", "torque_tv_nm_per_s")):
                ax.plot(range(len(levels)), [_late(rows, sweep, lv, law, key) for lv in levels], marker="o", ms=4,
                        color=COLOURS.get(law), label=DISPLAY_NAMES[law])
        for ax, yl in zip(axes, ("RMSE, cycles 5-%d (deg)" % cycles, "torque RMS (N m)", "chattering: torque TV (N m/s)")):
            ax.set_xticks(range(len(levels)), levels)
            ax.set_xlabel(sweep)
            ax.set_ylabel(yl)
            ax.grid(alpha=0.3)
        axes[0].set_yscale("log")
        axes[0].legend(fontsize=8)
        fig.suptitle(f"M01 at 1.2 m/s, {rows[0]['trials']} trials per point, {cycles} cycles: against {sweep}",
                     fontsize=10)
        fig.tight_layout()
        files.append(out / f"law_study_{sweep}.png")
        fig.savefig(files[-1], dpi=100)
        plt.close(fig)
    fig, axes = plt.subplots(1, len(names), figsize=(3.2 * len(names), 3.4), sharey=True, squeeze=False)
    for ax, sweep in zip(axes[0], names):
        hardest = list(dict.fromkeys(r["level"] for r in rows if r["sweep"] == sweep))[-1]
        for law in LAWS:
            rs = [r for r in rows if r["sweep"] == sweep and r["level"] == hardest and r["law"] == law]
            ax.plot([r["cycle"] + 1 for r in rs], [r["rmse_deg"] if r["rmse_deg"] is not None else np.nan for r in rs],
                    marker="o", ms=3, color=COLOURS.get(law), label=DISPLAY_NAMES[law])
        ax.set_yscale("log")
        ax.set_title(f"{sweep}: {hardest}", fontsize=9)
        ax.set_xlabel("cycle")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("RMSE (deg)")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    files.append(out / "law_study_cycles.png")
    fig.savefig(files[-1], dpi=100)
    plt.close(fig)
    if est:
        fig, ax = plt.subplots(1, 2, figsize=(9, 3.4))
        c = [r["cycle_end"] for r in est]
        ax[0].semilogy(c, [r["weighted_error"] for r in est], marker="o")
        ax[0].set_ylabel("theta_tilde^T Gamma^-1 theta_tilde")
        ax[1].plot(c, [100 * r["E_relative_error"] for r in est], marker="o")
        ax[1].set_ylabel("gravity moments E: mean |error| (%)")
        for a in ax:
            a.set_xlabel("end of cycle")
            a.grid(alpha=0.3)
        fig.suptitle("adaptive estimate: +/- 30 % wrong model, unknown 100:1 armature", fontsize=10)
        fig.tight_layout()
        files.append(out / "adaptive_estimate.png")
        fig.savefig(files[-1], dpi=100)
        plt.close(fig)
    return files


def markdown(rows, cycles: int) -> str:
    out = ["| sweep | level | " + " | ".join(DISPLAY_NAMES[l] for l in LAWS) + " |",
           "| --- | --- |" + " --- |" * len(LAWS)]
    for sweep in dict.fromkeys(r["sweep"] for r in rows):
        for level in dict.fromkeys(r["level"] for r in rows if r["sweep"] == sweep):
            cells = []
            for law in LAWS:
                rm = _late(rows, sweep, level, law, "rmse_deg")
                tq = _late(rows, sweep, level, law, "torque_rms_nm")
                div = max(r["diverged"] for r in rows if r["sweep"] == sweep and r["level"] == level and r["law"] == law)
                cells.append(f"{rm:.3f} / {tq:.1f}" + (f" ({div} div.)" if div else ""))
            out.append(f"| {sweep} | {level} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=10)
    p.add_argument("--cycles", type=int, default=10)
    p.add_argument("--out", type=Path, default=Path("docs/figures"))
    p.add_argument("--sweeps", nargs="+", choices=list(sweeps()), help="only these sweeps")
    p.add_argument("--no-estimate", action="store_true", help="skip the estimate's trajectory")
    args = p.parse_args(argv)
    if args.trials < 2 or args.cycles <= LATE_FROM:
        p.error(f"--trials: expected >= 2 and --cycles > {LATE_FROM}, got {args.trials} and {args.cycles}")
    t0 = time.perf_counter()
    rows = run_sweeps(args)
    write(rows, args.out / "law_study_cycles.csv")
    est = [] if args.no_estimate else estimate(args)
    if est:
        write(est, args.out / "adaptive_estimate.csv")
    figures(rows, est, args.out, args.cycles)
    print(f"RMSE (deg, mean over cycles {LATE_FROM + 1}-{args.cycles} of the per-trial RMSE) / torque RMS (N m):")
    print(markdown(rows, args.cycles))
    print(f"done in {time.perf_counter() - t0:.0f} s", flush=True)


if __name__ == "__main__":
    main()
