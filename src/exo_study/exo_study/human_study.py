"""The human-in-the-loop study (issue #23 item 5): the laws on the coupled plant.

``python -m exo_study.human_study --out docs/figures`` (``make human-study``) runs every law of
:data:`LAWS` (the paper's PD, PD+G, CT and the adaptive and sliding-mode laws of issue #22) in
the offline coupled trial (:func:`exo_human.run_trials`: the sampled law on the exoskeleton's
encoders, the controller's model the paper's rigid one, M01 at 1.2 m/s, one gait cycle) at the
paper's 1 kHz and at 2 kHz (:data:`RATES_HZ`: at 1 kHz only CT is stable on the cuffs, PD, PD+G,
the adaptive and the sliding-mode law diverge within tens of ms; at 2 kHz every law is stable, and
the laws are compared there) over

- cuff stiffness: every cuff's normal and tangential stiffness x :data:`STIFFNESS_FACTORS` of the
  defaults (4.5 / 2.1 kN/m, ``config/human.yaml``), damping x sqrt(factor) (the same damping
  ratio), 0.25 (1.1 / 0.5 kN/m, the documented range's soft end) to 10 (45 / 21 kN/m, near its
  stiff end; three points, sized to the 2-core machine);
- misalignment :data:`MISALIGNMENT_MM`: the knee and the ankle axes that far anterior of the
  human's joint centres (``misalignment_mm`` knee and ankle [0, m]; the hip aligned);
- ``human_effort`` :data:`EFFORTS`;

at 1 kHz the full factorial, at 2 kHz one factor at a time around the baseline (default cuffs,
aligned, passive wearer; the 2-core machine's budget), with the compiled engine
(:mod:`exo_human.compiled`), each point a Monte Carlo batch of ``--trials`` trials (the paper's protocol: the
exoskeleton starts at the reference plus uniform +/-5 deg per joint, the same draws for every
point and law: :func:`exo_study.protocol.initial_offsets_deg`). Two more parts answer the
issue's questions:

- **equal tracking**: at 2 kHz at the baseline point (default cuffs, aligned, passive wearer) each law's
  gains are scaled (bandwidth x s: Kp x s^2, Kd x s, s in :data:`GAIN_SCALES`); the curve of
  interaction force against the human's tracking error per law, interpolated at common errors,
  says which law loads the wearer least at equal tracking;
- **CT's advantage**: PD at 1 kHz diverges on compliant cuffs (docs/human_in_the_loop.md), so
  the improvement of CT over PD is taken at 2 kHz (where PD is stable) over the stiffness sweep,
  for the default wearer and for the rigid limit's wearer (no passive moments, no joint damping:
  the cuffs' effect alone),
  beside the same improvement on the rigid plant at 1 and 2 kHz (exo_study.experiment, the same
  offsets).

Per trial: the interaction force (mean over the six cuffs of the RMS resultant
sqrt(normal RMS^2 + tangential RMS^2), N), the largest normal peak over the cuffs (N), the human's
and the exoskeleton's RMSE (mean of six joints, deg) and the torque RMS (N m). A diverged trial
has no numbers (``diverged`` true); a point's band is over its non-diverged trials (mean, 5th and
95th percentiles), and a point whose trials all diverged is reported as diverged.

Outputs (``--out``): ``human_study_trials.csv`` (every trial), ``human_study_summary.csv`` (per
law and point), ``human_study_equal_tracking.csv``, ``human_study_ct_advantage.csv``,
``human_study.md`` (the tables the README quotes) and the figures ``human_study_force_vs_error.png``,
``human_study_sweeps.png``, ``human_study_equal_tracking.png``, ``human_study_ct_advantage.png``.
"""

from __future__ import annotations

import csv
import os
import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

#: The laws compared.
LAWS = ("pd", "pd_g", "ct", "adaptive", "sliding_mode")
#: Cuff stiffness and damping x these (damping x sqrt): soft end of the range to near its stiff end.
STIFFNESS_FACTORS = (0.25, 1.0, 10.0)
#: Knee and ankle axes this far anterior of the joint centres, mm.
MISALIGNMENT_MM = (0.0, 10.0, 20.0)
EFFORTS = (0.0, 0.5, 1.0)
#: Bandwidth scales of the gains at the baseline point (Kp x s^2, Kd x s).
GAIN_SCALES = (0.5, 0.7, 1.0, 1.4, 2.0)
SUBJECT, SPEED_M_S = "M01", 1.2
#: The loop rates of the factorial: the paper's 1 kHz (only CT is stable on the cuffs there) and
#: 2 kHz (every law stable: where the laws are compared).
RATES_HZ = (1000.0, 2000.0)
COMPARE_HZ = 2000.0
DEFAULT_NORMAL_KN_M = 4.5


@dataclass(frozen=True)
class Point:
    """One batch: a law on one plant configuration."""

    part: str               # factorial | gains | ct_advantage
    law: str
    stiffness_factor: float = 1.0
    misalignment_mm: float = 0.0
    effort: float = 0.0
    gain_scale: float = 1.0
    rate_hz: float = 1000.0
    passive: bool = True    # the wearer's passive joint moments and joint damping on (off: the rigid limit's human)

    @property
    def normal_stiffness_kn_m(self) -> float:
        return DEFAULT_NORMAL_KN_M * self.stiffness_factor


class SampledLaw:
    """A law as a plain callable (``law(q, qd, q_d, qd_d, qdd_d)``, once per control period),
    carrying its state between the calls (the adaptive law's estimate): sampled mode, dt = the
    control period, t = calls x dt (:mod:`exo_control.laws.base`). The coupled trial carries a
    registered law's state itself (and the compiled engine runs it inside its kernel), so
    :func:`run_point` passes the law directly; this wrapper is the Python-side check of that
    stepping (``test/test_human_compiled.py``)."""

    def __init__(self, law, n: int, period_s: float):
        self.law, self.dt = law, float(period_s)
        self.state = law.initial_state(n)
        self.calls = 0

    def __call__(self, q, qd, q_d, qd_d, qdd_d):
        out = self.law.torque(self.state, self.calls * self.dt, q, qd, q_d, qd_d, qdd_d, dt=self.dt, parts=False)
        self.state = out.state
        self.calls += 1
        return out.tau


def _gains(scale: float):
    from exo_control.gains import Gains

    g = Gains.default()
    return Gains(np.asarray(g.kp) * scale ** 2, np.asarray(g.kd) * scale)


def run_point(point: Point, trials: int, seed: int, engine: str = "compiled") -> list[dict]:
    """The trials of one point: one row each (module docstring)."""
    from exo_control.laws import make_law
    from exo_dynamics import ExoModel
    from exo_gait_player.default import default_reference
    from exo_human import CoupledPlant, CoupledSettings, HumanParams, run_trials

    from .protocol import initial_offsets_deg

    model = ExoModel.from_subject(SUBJECT)
    ref = default_reference(SPEED_M_S)
    m = point.misalignment_mm
    params = replace(HumanParams.load().with_cuffs_scaled(point.stiffness_factor)
                     .with_misalignment_mm(knee=(0.0, m), ankle=(0.0, m)), human_effort=point.effort)
    if not point.passive:  # the human of the rigid limit: no passive moments, no joint damping
        params = replace(params, passive_scale=0.0, joint_damping=np.zeros(3))
    plant = CoupledPlant(model.subject, params, reference=ref.evaluate)
    offsets = initial_offsets_deg(seed, 0, trials)
    law = make_law(point.law, model, _gains(point.gain_scale))   # its state: carried by the trial
    t0 = time.perf_counter()
    out = run_trials(plant, law, ref, offsets, settings=CoupledSettings(control_rate_hz=point.rate_hz, engine=engine))
    wall = time.perf_counter() - t0
    met, res = out.metrics, out.result
    resultant = np.sqrt(met.normal_rms_n ** 2 + met.tangential_rms_n ** 2)     # (N, 6)
    rows = []
    for i in range(trials):
        bad = bool(met.diverged[i])
        rows.append({**asdict(point), "normal_stiffness_kn_m": point.normal_stiffness_kn_m, "trial": i,
                     "seed": seed, "diverged": bad,
                     "diverged_at_s": float(res.diverged_at_s[i]) if bad else None,
                     "force_rms_n": None if bad else float(resultant[i].mean()),
                     "normal_peak_max_n": None if bad else float(met.normal_peak_n[i].max()),
                     "human_rmse_deg": None if bad else float(met.human_rmse_mean_deg[i]),
                     "exo_rmse_deg": None if bad else float(met.exo_rmse_mean_deg[i]),
                     "torque_rms_nm": None if bad else float(met.torque_rms_mean_nm[i]),
                     "substeps": res.info["substeps"], "batch_wall_s": wall})
    return rows


def rigid_reference(trials: int, seed: int) -> list[dict]:
    """PD and CT on the paper's rigid plant at 1 and 2 kHz, the same offsets (exo_study.experiment)."""
    from exo_dynamics import ExoModel
    from exo_gait_player.default import default_reference
    from exo_sim.simulate import SimSettings

    from .experiment import Condition, ExperimentSpec, run_experiment

    spec = ExperimentSpec(conditions=(Condition(SUBJECT, ExoModel.from_subject(SUBJECT),
                                                default_reference(SPEED_M_S)),),
                          controllers=("pd", "ct"), trials=trials, seed=seed,
                          modes=(SimSettings("sampled", 1000.0), SimSettings("sampled", 2000.0)))
    return [{"law": r.controller, "rate_hz": float(r.control_rate_hz), "trial": int(r.trial),
             "diverged": bool(r.diverged), "exo_rmse_deg": r.rmse_deg} for r in run_experiment(spec).rows]


# ---------------------------------------------------------------------------- the points
def points(quick: bool = False) -> list[Point]:
    """Every batch of the study (``quick``: a small subset, for a test of the pipeline)."""
    sf, mis, eff, gs = ((0.5, 3.0), (0.0, 20.0), (0.0, 1.0), (0.7, 1.0)) if quick else (
        STIFFNESS_FACTORS, MISALIGNMENT_MM, EFFORTS, GAIN_SCALES)
    laws = ("pd", "ct") if quick else LAWS
    # 1 kHz: the full factorial; 2 kHz: one factor at a time around the baseline (the machine's budget)
    out = [Point("factorial", law, f, m, e, rate_hz=RATES_HZ[0]) for law in laws for f in sf for m in mis for e in eff]
    one_at_a_time = sorted({(f, 0.0, 0.0) for f in sf} | {(1.0, m, 0.0) for m in mis} | {(1.0, 0.0, e) for e in eff})
    out += [Point("factorial", law, f, m, e, rate_hz=COMPARE_HZ) for law in laws for f, m, e in one_at_a_time]
    out += [Point("gains", law, gain_scale=s, rate_hz=COMPARE_HZ) for law in laws for s in gs if s != 1.0]
    out += [Point("ct_advantage", law, f, rate_hz=COMPARE_HZ, passive=False) for law in ("pd", "ct") for f in sf]
    return out


# ---------------------------------------------------------------------------- summaries
KEYS = ("force_rms_n", "normal_peak_max_n", "human_rmse_deg", "exo_rmse_deg", "torque_rms_nm")
GROUP = ("part", "law", "stiffness_factor", "normal_stiffness_kn_m", "misalignment_mm", "effort", "gain_scale",
         "rate_hz", "passive")


def summarize(rows: list[dict]) -> list[dict]:
    """Per point: trials, diverged count, and per metric the mean and 5th / 95th percentiles over
    the non-diverged trials (empty when all diverged)."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in GROUP), []).append(r)
    out = []
    for key, rs in groups.items():
        s = dict(zip(GROUP, key))
        ok = [r for r in rs if not r["diverged"]]
        s.update(trials=len(rs), diverged=len(rs) - len(ok))
        for k in KEYS:
            v = np.array([r[k] for r in ok], dtype=float)
            s[f"{k}_mean"] = float(v.mean()) if v.size else None
            s[f"{k}_p5"] = float(np.percentile(v, 5)) if v.size else None
            s[f"{k}_p95"] = float(np.percentile(v, 95)) if v.size else None
        out.append(s)
    return out


def _at(summary, part, law, **kw):
    for s in summary:
        if s["part"] == part and s["law"] == law and all(s[k] == v for k, v in kw.items()):
            return s
    return None


def equal_tracking(summary: list[dict], laws=LAWS, n_targets: int = 5) -> list[dict]:
    """Interaction force of each law at common human tracking errors (baseline point, gains
    scaled): piecewise-linear in the law's (human RMSE, force) points sorted by RMSE; targets
    spread over the errors every non-diverged curve with two points or more covers (if any)."""
    curves = {}
    for law in laws:
        pts = [s for s in summary if s["law"] == law and s["diverged"] == 0 and s["rate_hz"] == COMPARE_HZ and (
            s["part"] == "gains" or (s["part"] == "factorial" and s["stiffness_factor"] == 1.0
                                     and s["misalignment_mm"] == 0.0 and s["effort"] == 0.0))]
        pts = sorted(((s["human_rmse_deg_mean"], s["force_rms_n_mean"], s["gain_scale"]) for s in pts))
        if len(pts) >= 2:
            curves[law] = np.array(pts)
    if not curves:
        return []
    lo = max(c[:, 0].min() for c in curves.values())
    hi = min(c[:, 0].max() for c in curves.values())
    out = []
    if lo < hi:
        targets = np.linspace(lo, hi, n_targets)
    else:  # no common range: each law's own range, compared where two overlap
        targets = np.unique(np.concatenate([c[:, 0] for c in curves.values()]))
    for t in targets:
        row = {"human_rmse_deg": float(t)}
        for law in laws:
            c = curves.get(law)
            row[f"{law}_force_rms_n"] = (float(np.interp(t, c[:, 0], c[:, 1]))
                                         if c is not None and c[0, 0] <= t <= c[-1, 0] else None)
        vals = {law: row[f"{law}_force_rms_n"] for law in laws if row[f"{law}_force_rms_n"] is not None}
        row["least_load"] = min(vals, key=vals.get) if len(vals) >= 2 else None
        out.append(row)
    return out


def ct_advantage(rows: list[dict], rigid: list[dict]) -> list[dict]:
    """CT's RMSE improvement over PD (paired trial by trial, mean of the per-trial percentages)
    on the rigid plant (1, 2 kHz) and on the coupled plant at 2 kHz per cuff stiffness, and at
    1 kHz (PD diverges there: reported as such)."""
    def paired(pd, ct):
        both = [(pd[i], ct[i]) for i in pd if i in ct and pd[i] is not None and ct[i] is not None]
        if not both:
            return None, None, None
        imp = np.array([(a - b) / a * 100 for a, b in both])
        return float(np.mean([a for a, _ in both])), float(np.mean([b for _, b in both])), float(imp.mean())

    out = []
    for rate in (1000.0, 2000.0):
        pd = {r["trial"]: (None if r["diverged"] else r["exo_rmse_deg"]) for r in rigid
              if r["law"] == "pd" and r["rate_hz"] == rate}
        ct = {r["trial"]: (None if r["diverged"] else r["exo_rmse_deg"]) for r in rigid
              if r["law"] == "ct" and r["rate_hz"] == rate}
        a, b, imp = paired(pd, ct)
        out.append({"plant": "rigid", "rate_hz": rate, "passive": None, "normal_stiffness_kn_m": None,
                    "pd_exo_rmse_deg": a,
                    "ct_exo_rmse_deg": b, "ct_improvement_percent": imp,
                    "pd_diverged": sum(v is None for v in pd.values())})
    for part, rate, passive in (("factorial", 1000.0, True), ("factorial", COMPARE_HZ, True),
                                ("ct_advantage", COMPARE_HZ, False)):
        for f in STIFFNESS_FACTORS:
            sel = [r for r in rows if r["part"] == part and r["rate_hz"] == rate and r["stiffness_factor"] == f
                   and r["misalignment_mm"] == 0.0 and r["effort"] == 0.0 and r["gain_scale"] == 1.0
                   and r.get("passive", True) == passive]
            if not sel:
                continue
            pd = {r["trial"]: r["exo_rmse_deg"] for r in sel if r["law"] == "pd"}
            ct = {r["trial"]: r["exo_rmse_deg"] for r in sel if r["law"] == "ct"}
            a, b, imp = paired(pd, ct)
            out.append({"plant": "coupled", "rate_hz": rate, "passive": passive,
                        "normal_stiffness_kn_m": DEFAULT_NORMAL_KN_M * f,
                        "pd_exo_rmse_deg": a,
                        "ct_exo_rmse_deg": float(np.mean([v for v in ct.values() if v is not None]))
                        if any(v is not None for v in ct.values()) else None,
                        "ct_improvement_percent": imp, "pd_diverged": sum(v is None for v in pd.values())})
    return out


# ---------------------------------------------------------------------------- output
def write_csv(rows: list[dict], path: Path) -> Path:
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else (f"{r[k]:.6g}" if isinstance(r[k], float) else r[k]))
                        for k in keys})
    return path


NAMES = {"pd": "PD", "pd_g": "PD+G", "ct": "CT", "adaptive": "adaptive CT", "sliding_mode": "sliding mode"}
COLOURS = {"pd": "C0", "pd_g": "C1", "ct": "C2", "adaptive": "C3", "sliding_mode": "C4"}


def _fmt(v, spec=".2f"):
    return "diverged" if v is None else format(v, spec)


def figures(summary: list[dict], eq: list[dict], adv: list[dict], out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    fact = [s for s in summary if s["part"] == "factorial" and s["rate_hz"] == COMPARE_HZ]
    # 1. interaction force against tracking error, every factorial point, band = 5-95 %
    fig, axes = plt.subplots(1, 2, figsize=(13, 5))
    for ax, err in zip(axes, ("human_rmse_deg", "exo_rmse_deg")):
        for law in LAWS:
            pts = [s for s in fact if s["law"] == law and s["force_rms_n_mean"] is not None]
            if not pts:
                ax.plot([], [], "o", color=COLOURS[law], label=f"{NAMES[law]}: diverged at every point")
                continue
            x = np.array([s[f"{err}_mean"] for s in pts])
            y = np.array([s["force_rms_n_mean"] for s in pts])
            xe = np.array([[s[f"{err}_mean"] - s[f"{err}_p5"], s[f"{err}_p95"] - s[f"{err}_mean"]] for s in pts]).T
            ye = np.array([[s["force_rms_n_mean"] - s["force_rms_n_p5"], s["force_rms_n_p95"] - s["force_rms_n_mean"]]
                           for s in pts]).T
            ax.errorbar(x, y, xerr=xe, yerr=ye, fmt="o", ms=3, lw=0.6, alpha=0.7, color=COLOURS[law],
                        label=f"{NAMES[law]} ({sum(s['diverged'] == s['trials'] for s in fact if s['law'] == law)} "
                              f"of {sum(1 for s in fact if s['law'] == law)} points diverged)")
        ax.set_xlabel(("human joint" if err.startswith("human") else "exoskeleton encoder") + " RMSE (deg)")
        ax.set_ylabel("interaction force: mean cuff RMS resultant (N)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("Coupled plant, 2 kHz (every law stable): every (stiffness, misalignment, effort) point; "
                 "bars: Monte Carlo 5-95 %",
                 fontsize=10)
    fig.tight_layout()
    files.append(out / "human_study_force_vs_error.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)
    # 2. one-at-a-time views of the factorial: stiffness, misalignment, effort
    fig, axes = plt.subplots(2, 3, figsize=(15, 8))
    sweeps = (("normal_stiffness_kn_m", dict(misalignment_mm=0.0, effort=0.0), "cuff normal stiffness (kN/m)"),
              ("misalignment_mm", dict(stiffness_factor=1.0, effort=0.0), "knee and ankle misalignment (mm)"),
              ("effort", dict(stiffness_factor=1.0, misalignment_mm=0.0), "human_effort"))
    for col, (xkey, fixed, label) in enumerate(sweeps):
        for row, ykey, ylabel in ((0, "force_rms_n", "interaction force (N)"), (1, "human_rmse_deg",
                                                                              "human RMSE (deg)")):
            ax = axes[row, col]
            for law in LAWS:
                pts = sorted((s for s in fact if s["law"] == law and all(s[k] == v for k, v in fixed.items())),
                             key=lambda s: s[xkey])
                x = [s[xkey] for s in pts if s[f"{ykey}_mean"] is not None]
                if not x:
                    continue
                m = [s[f"{ykey}_mean"] for s in pts if s[f"{ykey}_mean"] is not None]
                lo = [s[f"{ykey}_p5"] for s in pts if s[f"{ykey}_mean"] is not None]
                hi = [s[f"{ykey}_p95"] for s in pts if s[f"{ykey}_mean"] is not None]
                ax.plot(x, m, "o-", color=COLOURS[law], label=NAMES[law], ms=3)
                ax.fill_between(x, lo, hi, color=COLOURS[law], alpha=0.2)
            if xkey == "normal_stiffness_kn_m":
                ax.set_xscale("log")
            ax.set_xlabel(label)
            ax.set_ylabel(ylabel)
            ax.grid(alpha=0.3)
    ct1k = [s for s in summary if s["part"] == "factorial" and s["rate_hz"] == 1000.0 and s["law"] == "ct"]
    for col, (xkey, fixed, label) in enumerate(sweeps):
        for row, ykey in ((0, "force_rms_n"), (1, "human_rmse_deg")):
            pts = sorted((s for s in ct1k if all(s[k] == v for k, v in fixed.items())), key=lambda s: s[xkey])
            pts = [s for s in pts if s[f"{ykey}_mean"] is not None]
            if pts:
                axes[row, col].plot([s[xkey] for s in pts], [s[f"{ykey}_mean"] for s in pts], "x:", color="C2",
                                    label="CT at 1 kHz (the others diverge there)")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("One factor at a time at 2 kHz (others at default cuffs, aligned, passive wearer); band: Monte "
                 "Carlo 5-95 %",
                 fontsize=10)
    fig.tight_layout()
    files.append(out / "human_study_sweeps.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)
    # 3. equal tracking: force vs human RMSE over the gain scales, baseline point
    fig, ax = plt.subplots(figsize=(7, 5))
    for law in LAWS:
        pts = sorted((s for s in summary if s["law"] == law and s["diverged"] == 0 and s["rate_hz"] == COMPARE_HZ and (
            s["part"] == "gains" or (s["part"] == "factorial" and s["stiffness_factor"] == 1.0
                                     and s["misalignment_mm"] == 0.0 and s["effort"] == 0.0))),
                     key=lambda s: s["gain_scale"])
        if pts:
            ax.plot([s["human_rmse_deg_mean"] for s in pts], [s["force_rms_n_mean"] for s in pts], "o-",
                    color=COLOURS[law], label=NAMES[law])
            for s in pts:
                ax.annotate(f"x{s['gain_scale']:g}", (s["human_rmse_deg_mean"], s["force_rms_n_mean"]), fontsize=6)
        else:
            ax.plot([], [], "o", color=COLOURS[law], label=f"{NAMES[law]}: diverged at every gain scale")
    ax.set_xlabel("human joint RMSE (deg)")
    ax.set_ylabel("interaction force (N)")
    ax.set_title("Equal tracking at 2 kHz: gains scaled (bandwidth x s), default cuffs, aligned, passive", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    files.append(out / "human_study_equal_tracking.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)
    # 4. CT's advantage over PD
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for passive, style in ((True, "o-"), (False, "s--")):
        cp = [a for a in adv if a["plant"] == "coupled" and a["rate_hz"] == COMPARE_HZ and a["passive"] == passive
              and a["ct_improvement_percent"] is not None]
        if cp:
            ax.plot([a["normal_stiffness_kn_m"] for a in cp], [a["ct_improvement_percent"] for a in cp], style,
                    color="C2", label=f"coupled plant, 2 kHz, {'the default wearer' if passive else 'no passive moments, no joint damping'}")
    for a in adv:
        if a["plant"] == "rigid" and a["ct_improvement_percent"] is not None:
            ax.axhline(a["ct_improvement_percent"], ls="--" if a["rate_hz"] == 1000.0 else ":", color="k",
                       label=f"rigid plant, {a['rate_hz'] / 1000:g} kHz")
    ax.set_xscale("log")
    ax.set_xlabel("cuff normal stiffness (kN/m)")
    ax.set_ylabel("CT's encoder RMSE improvement over PD (%)")
    ax.set_title("How much of CT's advantage survives compliant cuffs (PD diverges at 1 kHz)", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    files.append(out / "human_study_ct_advantage.png")
    fig.savefig(files[-1], dpi=110)
    plt.close(fig)
    return files


def markdown(summary: list[dict], eq: list[dict], adv: list[dict], trials: int, wall_s: float) -> str:
    """The tables the README section quotes (every number from the CSVs)."""
    lines = [f"# Human-in-the-loop study (generated by `make human-study`; {trials} trials per point, "
             f"{wall_s / 60:.1f} min)", ""]
    lines += ["## Baseline and extremes: interaction force (N) / human RMSE (deg) / encoder RMSE (deg), "
              "mean [5-95 %]", "",
              "| rate (Hz) | law | stiffness (kN/m) | misalignment (mm) | effort | diverged | force (N) | human RMSE (deg) | "
              "encoder RMSE (deg) |", "|---|---|---|---|---|---|---|---|---|"]
    for rate, law, f, m, e in [(r, l, *p) for r in RATES_HZ for l in LAWS for p in (
            (1.0, 0.0, 0.0), (0.25, 0.0, 0.0), (10.0, 0.0, 0.0), (1.0, 20.0, 0.0), (1.0, 0.0, 1.0), (0.25, 20.0, 0.0),
            (10.0, 20.0, 1.0))]:
        if True:
            s = _at(summary, "factorial", law, stiffness_factor=f, misalignment_mm=m, effort=e, rate_hz=rate)
            if s is None:
                continue
            if s["force_rms_n_mean"] is None:
                vals = "diverged | diverged | diverged"
            else:
                vals = " | ".join(f"{s[k + '_mean']:.2f} [{s[k + '_p5']:.2f}-{s[k + '_p95']:.2f}]"
                                  for k in ("force_rms_n", "human_rmse_deg", "exo_rmse_deg"))
            lines.append(f"| {rate:g} | {NAMES[law]} | {s['normal_stiffness_kn_m']:g} | {m:g} | {e:g} | "
                         f"{s['diverged']}/{s['trials']} | {vals} |")
    lines += ["", "## Equal tracking (2 kHz, baseline point, gains scaled): interaction force (N) at a human RMSE", "",
              "| human RMSE (deg) | " + " | ".join(NAMES[l] for l in LAWS) + " | least load |",
              "|---|" + "---|" * (len(LAWS) + 1)]
    for r in eq:
        lines.append(f"| {r['human_rmse_deg']:.3f} | " + " | ".join(
            "-" if r[f"{l}_force_rms_n"] is None else f"{r[f'{l}_force_rms_n']:.2f}" for l in LAWS)
            + f" | {NAMES.get(r['least_load'], '-')} |")
    lines += ["", "## CT's advantage over PD (encoder RMSE, paired per trial)", "",
              "| plant | rate (Hz) | passive moments | cuff normal stiffness (kN/m) | PD RMSE (deg) | CT RMSE (deg) "
              "| CT improvement (%) | PD diverged |", "|---|---|---|---|---|---|---|---|"]
    for a in adv:
        k = "-" if a["normal_stiffness_kn_m"] is None else f"{a['normal_stiffness_kn_m']:g}"
        pm = "-" if a["passive"] is None else ("on" if a["passive"] else "off (and no joint damping)")
        lines.append(f"| {a['plant']} | {a['rate_hz']:g} | {pm} | {k} | {_fmt(a['pd_exo_rmse_deg'])} | "
                     f"{_fmt(a['ct_exo_rmse_deg'])} | {_fmt(a['ct_improvement_percent'], '.1f')} | "
                     f"{a['pd_diverged']} |")
    return "\n".join(lines) + "\n"


def _run(args) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    pts = points(args.quick)
    t0 = time.perf_counter()
    rows: list[dict] = []
    if args.workers > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(args.workers) as pool:
            futures = [pool.submit(run_point, p, args.trials, args.seed, args.engine) for p in pts]
            rigid_f = pool.submit(rigid_reference, args.trials, args.seed)
            for i, f in enumerate(futures):
                rows += f.result()
                print(f"human-study: {i + 1}/{len(pts)} points, {time.perf_counter() - t0:.0f} s", flush=True)
            rigid = rigid_f.result()
    else:
        for i, p in enumerate(pts):
            rows += run_point(p, args.trials, args.seed, args.engine)
            print(f"human-study: {i + 1}/{len(pts)} points, {time.perf_counter() - t0:.0f} s", flush=True)
        rigid = rigid_reference(args.trials, args.seed)
    wall = time.perf_counter() - t0
    summary = summarize(rows)
    eq = equal_tracking(summary, ("pd", "ct") if args.quick else LAWS)
    adv = ct_advantage(rows, rigid)
    files = [write_csv(rows, out / "human_study_trials.csv"), write_csv(summary, out / "human_study_summary.csv"),
             write_csv(eq or [{"human_rmse_deg": None}], out / "human_study_equal_tracking.csv"),
             write_csv(adv, out / "human_study_ct_advantage.csv")]
    if not args.no_figures:
        files += figures(summary, eq, adv, out)
    (out / "human_study.md").write_text(markdown(summary, eq, adv, args.trials, wall))
    print(f"human-study: {len(rows)} trials of {len(pts)} points in {wall:.0f} s; wrote {len(files) + 1} files to {out}/")
    return 0


def main(argv: list[str] | None = None) -> int:
    from exo_dynamics.boundary import error_boundary
    from exo_dynamics.ranges import OneLineParser

    p = OneLineParser(prog="human-study", description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="docs/figures", help="folder of the CSVs, the tables and the figures")
    p.add_argument("--trials", type=int, default=12, help="Monte Carlo trials per point")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), help="processes")
    p.add_argument("--engine", choices=("compiled", "numpy"), default="compiled",
                   help="the coupled trial's integration (exo_human.compiled, tested against numpy)")
    p.add_argument("--quick", action="store_true", help="a small subset (the pipeline's test)")
    p.add_argument("--no-figures", action="store_true")
    args = p.parse_args(argv)
    for name in ("trials", "workers"):
        if getattr(args, name) < 1:
            print(f"human-study: --{name}: expected an integer >= 1, got {getattr(args, name)}", file=sys.stderr)
            return 2
    return error_boundary("human-study")(_run)(args)


if __name__ == "__main__":
    sys.exit(main())
