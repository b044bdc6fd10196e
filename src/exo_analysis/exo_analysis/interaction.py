"""Interaction metrics from bags of the coupled plant (``plant_model: coupled``, issue #23).

The coupled plant records, with every state (:mod:`exo_sim.human_topics`), the human's joint
states (``/exo_sim/human_joint_states``) and one geometry_msgs/WrenchStamped per cuff
(``/exo_sim/cuffs/<cuff>``: the cuff's load on the human, force.x tangential and force.y normal
to the human segment, N). Per gait cycle of a bag (the cycles of :mod:`exo_analysis.analysis`:
[c T, (c + 1) T) from the stream's phase 0) this module reports:

- per cuff: normal and tangential force RMS and peak |force|, N, over every recorded state of the
  cycle (control rate: the offline trial takes them over every control period,
  :class:`exo_human.InteractionMetrics`, the same states);
- the human's joint tracking error against the gait (RMSE per joint and their mean, clinical
  degrees) beside the exoskeleton encoders' (the paper's metric), both at the desired stream's
  100 Hz sample times, as :mod:`exo_analysis.analysis` evaluates the exoskeleton's.

A cycle in which the run diverged has no metrics (``diverged`` true), as offline. A bag of the
rigid plant has none of these topics: it gives no rows (and no problem).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from exo_dynamics.joints import JOINT_NAMES, model_rate_to_clinical_deg
from exo_ros_common.topics import CUFFS, HUMAN_STATE, cuff_topic

#: The force metrics per cuff (column stems).
FORCE_METRICS = ("normal_rms_n", "normal_peak_n", "tangential_rms_n", "tangential_peak_n")


@dataclass
class InteractionRow:
    """One gait cycle of a coupled bag (SI, degrees at the edge; None where not computable)."""

    bag: str
    controller: str
    cycle: int
    diverged: bool
    samples: int
    states: int
    human_rmse_deg: float | None = None
    exo_rmse_deg: float | None = None
    per_joint: dict = field(default_factory=dict)   # "<joint>_human_rmse_deg" / "_exo_rmse_deg"
    cuffs: dict = field(default_factory=dict)       # "<cuff>_<metric>" (FORCE_METRICS)

    def to_dict(self) -> dict:
        out = {"bag": self.bag, "controller": self.controller, "cycle": self.cycle, "diverged": self.diverged,
               "samples": self.samples, "states": self.states, "human_rmse_deg": self.human_rmse_deg,
               "exo_rmse_deg": self.exo_rmse_deg}
        out.update(self.per_joint)
        out.update(self.cuffs)
        return out


@dataclass
class InteractionTrace:
    """The first cycle's traces for the figures: t (K,) s from the cycle start; normal and
    tangential force (K, 6) N at every state; human and exo error (G, 6) deg at the 100 Hz grid."""

    t: np.ndarray
    normal: np.ndarray
    tangential: np.ndarray
    t_grid: np.ndarray
    human_error_deg: np.ndarray
    exo_error_deg: np.ndarray


def _wrenches(raw: list, problems: list, topic: str):
    from exo_bag.cdr import decode_wrench_stamped
    from exo_bag.errors import BagFormatError

    stamps, forces = [], []
    bad = 0
    for _, data in raw:
        try:
            w = decode_wrench_stamped(data)
        except BagFormatError:
            bad += 1
            continue
        stamps.append(w.stamp_ns)
        forces.append(w.force[:2])
    if bad:
        problems.append(f"{topic}: {bad} message(s) not a WrenchStamped; left out")
    st = np.asarray(stamps, dtype=np.int64)
    f = np.asarray(forces, dtype=float).reshape(-1, 2)
    order = np.argsort(st, kind="stable")
    st, f = st[order], f[order]
    keep = np.r_[True, np.diff(st) != 0] if len(st) else np.zeros(0, bool)
    return st[keep], f[keep]


def analyze_interaction(path, problems: list | None = None):
    """Per-cycle interaction rows of one bag and the first cycle's traces.

    Returns
    -------
    rows : list of InteractionRow
        Empty for a bag without the coupled plant's topics.
    trace : InteractionTrace or None
    """
    from exo_bag.reader import read_bag

    from .analysis import _at, _joint_arrays, _run_settings, cycle_index, load_bag

    problems = [] if problems is None else problems
    path = Path(path)
    topics = [cuff_topic(c) for c in CUFFS]
    bag = read_bag(path, [HUMAN_STATE], raw_topics=topics)
    if HUMAN_STATE not in bag.topics and not any(bag.raw.get(t) for t in topics):
        return [], None
    run = load_bag(path)
    if run.state is None or run.desired is None or run.period_s is None:
        problems.append("interaction: no measured state, desired stream or cycle length: nothing to analyse")
        return [], None
    settings = _run_settings(run)
    controller = str(settings.get("controller") or "unknown")
    human = bag.topics.get(HUMAN_STATE)
    if human is None:
        problems.append(f"interaction: missing stream {HUMAN_STATE}")
        return [], None
    qh, _, _ = _joint_arrays(human, HUMAN_STATE, problems)
    h_st = human.stamp_ns.astype(np.int64)
    o = np.argsort(h_st, kind="stable")
    h_st, qh = h_st[o], qh[o]
    qe, _, _ = _joint_arrays(run.state, run.state.topic, problems)
    e_st = run.state.stamp_ns.astype(np.int64)
    o = np.argsort(e_st, kind="stable")
    e_st, qe = e_st[o], qe[o]
    q_d, _, _ = _joint_arrays(run.desired, run.desired.topic, problems)
    d_st = run.desired.stamp_ns.astype(np.int64)
    o = np.argsort(d_st, kind="stable")
    d_st, q_d = d_st[o], q_d[o]
    keep = np.r_[True, np.diff(d_st) != 0]
    if run.stream is not None:
        keep &= d_st < run.stream.end_ns
    d_st, q_d = d_st[keep], q_d[keep]
    rate = float(settings.get("control_rate_hz") or 1000.0)
    gap = int(round(2.5e9 / rate))
    qh_at, ok_h = _at(h_st, qh, d_st, gap)
    qe_at, ok_e = _at(e_st, qe, d_st, gap)
    cuffs = [_wrenches(bag.raw.get(t, []), problems, t) for t in topics]
    for c, (st, _) in zip(CUFFS, cuffs):
        if len(st) == 0:
            problems.append(f"interaction: no messages on {cuff_topic(c)}")
    T = float(run.period_s)
    T_ns = T * 1e9
    diverged_at = next((e.get("t_s") for e in run.events if e.get("event") == "diverged"), None)
    n_cycles = int(run.cycles) if run.cycles else int(math.floor((d_st[-1] - run.epoch_ns) / T_ns + 1e-9)) + 1
    err_h = model_rate_to_clinical_deg(q_d - qh_at)
    err_e = model_rate_to_clinical_deg(q_d - qe_at)
    d_cycle = cycle_index(d_st, run.epoch_ns, T)
    cuff_cycle = [cycle_index(st, run.epoch_ns, T) for st, _ in cuffs]
    rows, trace = [], None
    for c in range(n_cycles):
        lo = run.epoch_ns + c * T_ns
        sel = (d_cycle == c) & ok_h & ok_e & np.isfinite(q_d).all(1)
        diverged = diverged_at is not None and float(diverged_at) < (c + 1) * T
        in_cycle = [cc == c for cc in cuff_cycle]
        states = int(max((m.sum() for m in in_cycle), default=0))
        row = InteractionRow(str(path), controller, c, bool(diverged), int(sel.sum()), states)
        if not diverged and sel.any():
            hr = np.sqrt(np.mean(err_h[sel] ** 2, axis=0))
            er = np.sqrt(np.mean(err_e[sel] ** 2, axis=0))
            row.human_rmse_deg, row.exo_rmse_deg = float(hr.mean()), float(er.mean())
            for j, name in enumerate(JOINT_NAMES):
                row.per_joint[f"{name}_human_rmse_deg"] = float(hr[j])
                row.per_joint[f"{name}_exo_rmse_deg"] = float(er[j])
            for cuff, (st, f), m in zip(CUFFS, cuffs, in_cycle):
                if not m.any():
                    continue
                fc = f[m]
                row.cuffs[f"{cuff}_normal_rms_n"] = float(np.sqrt(np.mean(fc[:, 1] ** 2)))
                row.cuffs[f"{cuff}_normal_peak_n"] = float(np.abs(fc[:, 1]).max())
                row.cuffs[f"{cuff}_tangential_rms_n"] = float(np.sqrt(np.mean(fc[:, 0] ** 2)))
                row.cuffs[f"{cuff}_tangential_peak_n"] = float(np.abs(fc[:, 0]).max())
        rows.append(row)
        if c == 0 and sel.any() and all(m.any() for m in in_cycle):
            ref_st = cuffs[0][0][in_cycle[0]]
            normal = np.full((len(ref_st), 6), np.nan)
            tangential = np.full((len(ref_st), 6), np.nan)
            for k, ((st, f), m) in enumerate(zip(cuffs, in_cycle)):
                vals, _ = _at(st, f, ref_st, gap)
                tangential[:, k], normal[:, k] = vals[:, 0], vals[:, 1]
            trace = InteractionTrace((ref_st - lo) * 1e-9, normal, tangential, (d_st[sel] - lo) * 1e-9,
                                     err_h[sel], err_e[sel])
    return rows, trace


def interaction_markdown(rows) -> str:
    """One line per bag and cycle: the human's and the exoskeleton's RMSE, and per side the
    largest normal / tangential RMS and peak over the cuffs (N)."""
    head = ("| bag | law | cycle | human RMSE (deg) | exo RMSE (deg) | max normal RMS (N) | max normal peak (N) "
            "| max tangential RMS (N) | max tangential peak (N) |\n|---|---|---|---|---|---|---|---|---|\n")
    lines = []
    for r in rows:
        if r.diverged or r.human_rmse_deg is None:
            lines.append(f"| {Path(r.bag).name} | {r.controller} | {r.cycle} | diverged | diverged | - | - | - | - |")
            continue

        def mx(metric):
            vals = [v for k, v in r.cuffs.items() if k.endswith(metric)]
            return f"{max(vals):.2f}" if vals else "-"

        lines.append(f"| {Path(r.bag).name} | {r.controller} | {r.cycle} | {r.human_rmse_deg:.3f} | "
                     f"{r.exo_rmse_deg:.3f} | {mx('normal_rms_n')} | {mx('normal_peak_n')} | "
                     f"{mx('tangential_rms_n')} | {mx('tangential_peak_n')} |")
    return head + "\n".join(lines) + "\n"


def figure_interaction(rows, trace: InteractionTrace | None, path: Path) -> Path:
    """Per cycle of one bag: (a) each cuff's normal and tangential RMS, (b) the human's and the
    exoskeleton's RMSE; (c) the first cycle's normal forces over time."""
    from exo_study.report import _plt

    plt = _plt()
    fig, (a1, a2, a3) = plt.subplots(1, 3, figsize=(15, 4.2))
    good = [r for r in rows if not r.diverged and r.human_rmse_deg is not None]
    x = np.arange(len(CUFFS))
    w = 0.8 / max(1, 2 * len(good))
    for i, r in enumerate(good):
        n = [r.cuffs.get(f"{c}_normal_rms_n", np.nan) for c in CUFFS]
        t = [r.cuffs.get(f"{c}_tangential_rms_n", np.nan) for c in CUFFS]
        a1.bar(x - 0.4 + (2 * i + 0.5) * w, n, w, color="C0", alpha=1 - 0.5 * i / max(1, len(good)),
               label="normal" if i == 0 else None)
        a1.bar(x - 0.4 + (2 * i + 1.5) * w, t, w, color="C1", alpha=1 - 0.5 * i / max(1, len(good)),
               label="tangential" if i == 0 else None)
    a1.set_xticks(x, CUFFS, fontsize=8)
    a1.set_ylabel("cuff force RMS on the wearer (N)")
    a1.set_title("per cuff, one bar pair per cycle", fontsize=9)
    if good:
        a1.legend(fontsize=8)
    else:
        a1.text(0.5, 0.5, "every cycle diverged", transform=a1.transAxes, ha="center", color="r")
    cyc = [r.cycle for r in rows]
    a2.plot(cyc, [r.human_rmse_deg if r.human_rmse_deg is not None else np.nan for r in rows], "o-",
            label="human joints")
    a2.plot(cyc, [r.exo_rmse_deg if r.exo_rmse_deg is not None else np.nan for r in rows], "s--",
            label="exoskeleton encoders")
    for r in rows:
        if r.diverged:
            a2.axvline(r.cycle, color="r", lw=0.8)
            a2.text(r.cycle, 0, " diverged", color="r", fontsize=8, rotation=90, va="bottom")
    a2.set_xlabel("gait cycle")
    a2.set_ylabel("tracking RMSE (deg)")
    a2.legend(fontsize=8)
    if trace is not None:
        for k, c in enumerate(CUFFS):
            a3.plot(trace.t, trace.normal[:, k], lw=0.8, label=c)
        a3.set_xlabel("time in cycle 0 (s)")
        a3.set_ylabel("normal force on the wearer (N)")
        a3.legend(fontsize=7, ncol=2)
    for a in (a1, a2, a3):
        a.grid(alpha=0.3)
    fig.suptitle(f"{Path(rows[0].bag).name if rows else ''}: interaction (coupled plant)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
