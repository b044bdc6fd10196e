"""Stability over the reachable pose space: the worst pose of each (law, rate, delay) (issue #20).

The gait-only map (:mod:`exo_study.stability`) closes the loop along the normal gait, whose ankle
plantarflexion stays near 15-20 deg. Holding a pose, a joint's velocity loop sees the
pose-dependent effective inertia, smallest with the foot aligned with the shank (plantarflexion,
straight knee), so the gait says nothing about toe-walking, equinus or crouch postures.

Theory
    :func:`exo_study.stability.closed_loop_radius`: the sampled loop linearised at a held pose,
    the whole leg (coupling through M(q)^-1, position gain, gravity, delay) as one companion
    matrix; its spectral radius < 1 is stable. The worst pose of a (law, rate, delay) is found
    by a coarse grid over the range box then three finer grids around the worst point
    (:func:`worst_pose`); both legs take the same clinical pose (their own constants).
Measurement
    :func:`measure_poses` holds each pose with the compiled engine (:mod:`exo_sim.fast`) from
    seeded offsets of a few degrees and classifies it: **unstable** if the runner's divergence
    test fires, or if the velocity error over the last tenth of the run is larger than
    ``GROWTH_RATIO`` times that of the tenth before the middle (a growing or sustained
    oscillation: a linearly unstable loop often settles into a bounded chatter at about a sixth
    of the control rate, tens of rad/s but a few degrees, which the runner's thresholds of pi rad
    and 200 rad/s never see), else **stable** (decaying).
Pose space
    :data:`AAOS_RANGES`: the clinical ranges of motion of the American Academy of Orthopaedic
    Surgeons (hip 30 deg extension to 120 flexion, knee 0-135 flexion, ankle 50 deg plantarflexion
    to 20 dorsiflexion; Greene & Heckman, The Clinical Measurement of Joint Motion, AAOS 1994).
    It contains toe-walking and equinus (plantarflexion to 50 deg) and crouch (knee flexion to
    135, hip flexion to 120).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Sequence

import numpy as np

from exo_control.gains import Gains
from exo_control.laws import DISPLAY_NAMES, LAW_NAMES, make_law
from exo_dynamics import ExoModel
from exo_dynamics.boundary import error_boundary
from exo_dynamics.ranges import OneLineParser, shared
from exo_dynamics.errors import ExoError, ParameterError
from exo_dynamics.joints import clinical_rate_to_model

from exo_sim.disturbances import Disturbances
from exo_sim.fast import Engine, run_simulation
from exo_sim.simulate import SimSettings
from exo_sim.loop_stability import (PoseRanges, AAOS_RANGES, both_legs, worst_pose, _worst_cached, safe_command_age_periods, closed_loop_radius, critical_gain, velocity_loop_gains)  # noqa: F401

SUBJECTS: tuple[str, ...] = ("M01", "M02", "P01", "P02", "P03")
RATES_HZ: tuple[float, ...] = (250.0, 500.0, 1000.0, 2000.0)
DELAYS: tuple[int, ...] = (0, 1, 2, 3, 4)
#: A held pose counts as unstable when its velocity error over the last tenth of the run exceeds
#: this share of the one over the tenth before the middle (stable loops decay by orders of magnitude).
GROWTH_RATIO = 0.5










@dataclass(frozen=True)
class Held:
    """What holding poses did in simulation (one entry per pose)."""

    unstable: np.ndarray          # (P,) bool: diverged or a growing / sustained oscillation
    diverged: np.ndarray          # (P,) bool: the runner's divergence test
    growth: np.ndarray            # (P,) velocity error, last tenth / tenth before the middle


def measure_poses(dyn, gains: Gains, law: str, poses_deg, rate_hz: float, delay: int, *,
                  offset_deg: float = 2.0, duration: float = 1.0, seed: int = 0,
                  engine: Engine = Engine.COMPILED) -> Held:
    """Hold each clinical pose (P, 3; both legs) with ``law`` at ``rate_hz`` and ``delay`` periods.

    Initial angles: the pose plus offsets uniform in +/- ``offset_deg`` per joint
    (``default_rng(seed)``), at rest; the constant reference has zero rate and acceleration.
    Classification: see the module docstring.
    """
    qd = both_legs(poses_deg)
    n = len(qd)
    zeros = np.zeros((n, 6))

    def reference(t):
        return qd, zeros, zeros

    rng = np.random.default_rng(seed)
    q0 = qd + clinical_rate_to_model(rng.uniform(-offset_deg, offset_deg, (n, 6)))
    per = max(1, round(1e-3 * rate_hz))             # output about every ms (the chatter shows)
    settings = SimSettings("sampled", float(rate_hz), output_dt=per / rate_hz)
    res = run_simulation(engine, dyn, make_law(law, dyn, gains), reference, q0, zeros, duration,
                         settings, disturbances=Disturbances(delay_periods=int(delay)))
    v = np.abs(res.qd - res.qd_d).max(axis=-1)    # (P, K), rad/s
    k = v.shape[1]
    w = max(2, k // 10)
    v = np.where(np.isfinite(v), v, np.inf)      # a diverged row stops as NaN
    with np.errstate(invalid="ignore", divide="ignore"):
        mid = v[:, k // 2 - w:k // 2].max(axis=1)
        last = v[:, k - w:].max(axis=1)
        growth = last / mid
    diverged = np.asarray(res.diverged, dtype=bool)
    unstable = diverged | ~(growth <= GROWTH_RATIO)
    return Held(unstable, diverged, np.where(diverged, np.inf, growth))


def gait_radius(dyn, gains: Gains, law: str, rate_hz: float, delay: int, speed_m_s: float = 1.2,
                samples: int = 100) -> tuple[float, float]:
    """The largest frozen-pose radius along one normative gait cycle, and its cycle phase (0-1)."""
    t, q, period = _gait_poses(float(speed_m_s), int(samples))
    rho = closed_loop_radius(dyn, gains, law, q, rate_hz, delay)
    i = int(np.argmax(rho))
    return float(rho[i]), float(t[i] / period)


@lru_cache(maxsize=8)
def _gait_poses(speed_m_s: float, samples: int):
    from exo_gait_player.default import default_reference

    ref = default_reference(speed_m_s)
    t = np.linspace(0.0, ref.period, samples, endpoint=False)
    return t, np.stack([ref.evaluate(float(x))[0] for x in t]), float(ref.period)






# --------------------------------------------------------------------------- the map
@dataclass
class MapRow:
    """One (subject, law, rate, delay) of the workspace map."""

    subject: str
    law: str
    rate_hz: float
    delay: int
    worst_hip_deg: float
    worst_knee_deg: float
    worst_ankle_deg: float
    theory_worst_radius: float
    theory_gait_radius: float
    theory_neutral_radius: float
    measured_worst_unstable: bool | None = None
    measured_worst_diverged: bool | None = None
    grid_poses: int = 0
    grid_theory_unstable: int = 0
    grid_measured_unstable: int = 0
    grid_disagree: int = 0

    @property
    def theory_stable(self) -> bool:
        return self.theory_worst_radius < 1.0


def workspace_map(subjects: Sequence[str] = SUBJECTS, laws: Sequence[str] = LAW_NAMES,
                  rates_hz: Sequence[float] = RATES_HZ, delays: Sequence[int] = DELAYS, *,
                  ranges: PoseRanges = AAOS_RANGES, gains: Gains | None = None,
                  simulate_subjects: Sequence[str] | None = None, check_grid: Sequence[int] = (3, 3, 4),
                  duration: float = 1.0, offset_deg: float = 2.0, seed: int = 0) -> list[MapRow]:
    """Theory's worst pose for every (subject, law, rate, delay); for ``simulate_subjects``
    (default: the worst subject, the one of the largest PD radius, and M01, the paper's) the
    simulation at the worst pose, its 26 neighbours (+/- 5 deg, clipped) and a ``check_grid`` over
    the box, with the theory's verdict on the same poses beside it."""
    g = gains or Gains.default()
    rows, models = [], {}
    for subject in subjects:
        dyn = models[subject] = ExoModel.from_subject(subject).leg_dynamics()
        neutral = both_legs(np.zeros(3))
        for law in laws:
            for rate in rates_hz:
                for d in delays:
                    pose, rho = worst_pose(dyn, g, law, rate, d, ranges)
                    rows.append(MapRow(subject, law, float(rate), int(d), *pose, rho,
                                       gait_radius(dyn, g, law, rate, d)[0],
                                       float(closed_loop_radius(dyn, g, law, neutral, rate, d)[0])))
    if simulate_subjects is None:
        pd_rows = [r for r in rows if r.law == "pd"] or rows
        worst = max(pd_rows, key=lambda r: r.theory_worst_radius).subject
        simulate_subjects = [worst] + (["M01"] if "M01" in subjects and worst != "M01" else [])
    box = ranges.box
    for row in rows:
        if row.subject not in simulate_subjects:
            continue
        dyn, pose = models[row.subject], np.array([row.worst_hip_deg, row.worst_knee_deg, row.worst_ankle_deg])
        near = np.stack(np.meshgrid(*[np.clip(pose[j] + np.array([-5.0, 0.0, 5.0]), *box[j]) for j in range(3)],
                                    indexing="ij"), -1).reshape(-1, 3)
        poses = np.concatenate([pose[None], near, ranges.grid(check_grid)])
        held = measure_poses(dyn, g, row.law, poses, row.rate_hz, row.delay, offset_deg=offset_deg,
                             duration=duration, seed=seed)
        th = closed_loop_radius(dyn, g, row.law, both_legs(poses), row.rate_hz, row.delay) >= 1.0
        row.measured_worst_unstable = bool(held.unstable[0])
        row.measured_worst_diverged = bool(held.diverged[0])
        row.grid_poses = len(poses)
        row.grid_theory_unstable = int(th.sum())
        row.grid_measured_unstable = int(held.unstable.sum())
        row.grid_disagree = int((th != held.unstable).sum())
    return rows


CSV_FIELDS = ("subject", "law", "rate_hz", "delay", "theory_worst_radius", "theory_stable",
              "worst_hip_deg", "worst_knee_deg", "worst_ankle_deg", "theory_gait_radius",
              "theory_neutral_radius", "measured_worst_unstable", "measured_worst_diverged",
              "grid_poses", "grid_theory_unstable", "grid_measured_unstable", "grid_disagree")


def write_csv(rows: Sequence[MapRow], path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(CSV_FIELDS)
        for r in rows:
            vals = []
            for name in CSV_FIELDS:
                v = getattr(r, name)
                vals.append(f"{v:.6f}" if isinstance(v, float) and name.endswith("radius") else
                            f"{v:g}" if isinstance(v, float) else "" if v is None else v)
            w.writerow(vals)
    return path


def read_csv(path) -> list[dict]:
    with Path(path).open() as f:
        return list(csv.DictReader(f))


def max_stable_delay(rows: Sequence[MapRow], subject: str, law: str, rate: float, measured: bool = False) -> int | None:
    """Largest d with every delay 0..d stable (theory at the worst pose, or measured there);
    None when the map has no such rows (or no measurement)."""
    cells = sorted((r for r in rows if r.subject == subject and r.law == law and r.rate_hz == rate),
                   key=lambda r: r.delay)
    if not cells or (measured and cells[0].measured_worst_unstable is None):
        return None
    d = -1
    for r in cells:
        ok = (not r.measured_worst_unstable) if measured else r.theory_stable
        if not ok or r.delay != d + 1:
            break
        d = r.delay
    return d


def format_rows(rows: Sequence[MapRow]) -> str:
    """Markdown: per law and rate, the largest delay stable everywhere (theory, worst subject;
    measured at each subject's worst pose), where it first fails, and the gait's verdict."""
    subjects = sorted({r.subject for r in rows})
    laws = [law for law in LAW_NAMES if any(r.law == law for r in rows)]
    rates = sorted({r.rate_hz for r in rows})
    delays = sorted({r.delay for r in rows})
    lines = ["| Law | Rate | " + " | ".join(f"d={d}" for d in delays) +
             " | max delay stable everywhere: theory / measured (worst subject) | along the gait (theory) |",
             "| --- " * (len(delays) + 4) + "|"]
    for law in laws:
        for rate in rates:
            cells = []
            for d in delays:
                sel = [r for r in rows if r.law == law and r.rate_hz == rate and r.delay == d]
                worst = max(sel, key=lambda r: r.theory_worst_radius)
                meas = [r.measured_worst_unstable for r in sel if r.measured_worst_unstable is not None]
                tag = "S" if worst.theory_stable else "U"
                mtag = "" if not meas else (f", meas. U {sum(meas)}/{len(meas)}" if any(meas) else ", meas. S")
                where = "" if worst.theory_stable else (
                    f" at ({worst.worst_hip_deg:.0f}, {worst.worst_knee_deg:.0f}, {worst.worst_ankle_deg:.0f}) "
                    f"{worst.subject}")
                cells.append(f"{tag} {worst.theory_worst_radius:.3f}{where}{mtag}")
            th = [max_stable_delay(rows, s, law, rate) for s in subjects]
            me = [x for x in (max_stable_delay(rows, s, law, rate, True) for s in subjects) if x is not None]
            gait = [r for r in rows if r.law == law and r.rate_hz == rate]
            gait_ok = [d for d in delays if all(r.theory_gait_radius < 1 for r in gait if r.delay == d)]
            lines.append(f"| {DISPLAY_NAMES[law]} | {rate:g} Hz | " + " | ".join(cells) +
                         f" | {min(th)} / {min(me) if me else '-'} | stable up to d={max(gait_ok) if gait_ok else -1} |")
    return "\n".join(lines)


# --------------------------------------------------------------------------- the boundary slice
@dataclass
class Slice:
    """Theory and simulation over (ankle, knee) at a fixed hip, for one (law, rate, delay)."""

    subject: str
    law: str
    rate_hz: float
    delay: int
    hip_deg: float
    ankle_deg: np.ndarray          # (A,)
    knee_deg: np.ndarray           # (K,)
    radius: np.ndarray             # (K, A) the linearised loop
    diag_a: np.ndarray             # (K, A) one-joint gain with the diagonal effective inertia, Kd (M^-1)_jj T
    eig_a: np.ndarray              # (K, A) one-joint gain with the largest eigenvalue of M^-1 Kd, times T
    measured_unstable: np.ndarray  # (K, A) bool
    measured_diverged: np.ndarray  # (K, A) bool


def boundary_slice(subject: str = "M01", law: str = "pd", rate_hz: float = 1000.0, delay: int = 1, *,
                   hip_deg: float = 0.0, ankle_deg=None, knee_deg=None, gains: Gains | None = None,
                   duration: float = 1.0, offset_deg: float = 2.0, seed: int = 0) -> Slice:
    """Measure and predict a (knee, ankle) plane at ``hip_deg`` (the figure's left panel)."""
    g = gains or Gains.default()
    dyn = ExoModel.from_subject(subject).leg_dynamics()
    a = np.arange(-50.0, 20.01, 2.5) if ankle_deg is None else np.asarray(ankle_deg, dtype=float)
    k = np.arange(0.0, 135.01, 15.0) if knee_deg is None else np.asarray(knee_deg, dtype=float)
    kk, aa = np.meshgrid(k, a, indexing="ij")
    poses = np.stack([np.full(kk.size, hip_deg), kk.ravel(), aa.ravel()], -1)
    q = both_legs(poses)
    rho = closed_loop_radius(dyn, g, law, q, rate_hz, delay).reshape(kk.shape)
    diag, eig = velocity_loop_gains(dyn, g, law, q)
    held = measure_poses(dyn, g, law, poses, rate_hz, delay, offset_deg=offset_deg, duration=duration, seed=seed)
    shape = kk.shape
    return Slice(subject, law, float(rate_hz), int(delay), float(hip_deg), a, k, rho,
                 (diag / rate_hz).reshape(shape), (eig / rate_hz).reshape(shape),
                 held.unstable.reshape(shape), held.diverged.reshape(shape))


def slice_agreement(s: Slice) -> dict:
    """How often each theory's verdict equals the simulation's on the slice's poses."""
    ac = critical_gain(s.delay)
    meas = s.measured_unstable
    return {"poses": int(meas.size),
            "linearised": int(((s.radius >= 1.0) == meas).sum()),
            "diagonal": int(((s.diag_a >= ac) == meas).sum()),
            "eigen": int(((s.eig_a >= ac) == meas).sum())}


def figure(s: Slice, rows: Sequence[MapRow], path, subject: str | None = None) -> Path:
    """Left: the slice (theory's radius, its boundary and the one-joint boundaries, measured
    markers). Right: the largest delay stable everywhere against rate, per law: theory over the
    workspace, measured at the worst pose, and the theory along the gait."""
    from .report import COLOURS, _plt, _save

    plt = _plt()
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 4.8))
    ac = critical_gain(s.delay)
    im = ax.pcolormesh(-s.ankle_deg, s.knee_deg, s.radius, shading="nearest", cmap="RdYlGn_r",
                       vmin=0.95, vmax=1.05)
    fig.colorbar(im, ax=ax, label="spectral radius (linearised sampled loop)")
    ax.contour(-s.ankle_deg, s.knee_deg, s.radius, levels=[1.0], colors="k", linewidths=2)
    ax.contour(-s.ankle_deg, s.knee_deg, s.diag_a, levels=[ac], colors="b", linestyles="--")
    ax.contour(-s.ankle_deg, s.knee_deg, s.eig_a, levels=[ac], colors="m", linestyles=":")
    kk, aa = np.meshgrid(s.knee_deg, s.ankle_deg, indexing="ij")
    st = ~s.measured_unstable
    ax.scatter(-aa[st], kk[st], marker="o", facecolors="none", edgecolors="k", s=18, label="measured stable")
    osc = s.measured_unstable & ~s.measured_diverged
    ax.scatter(-aa[osc], kk[osc], marker="+", c="k", s=30, label="measured: sustained oscillation")
    ax.scatter(-aa[s.measured_diverged], kk[s.measured_diverged], marker="x", c="k", s=30,
               label="measured: diverged (runner's test)")
    ax.plot([], [], "k-", lw=2, label="theory: radius = 1")
    ax.plot([], [], "b--", label="one joint, diagonal 1/(M^-1)_jj")
    ax.plot([], [], "m:", label="one joint, eig(M^-1 Kd)")
    ax.set_xlabel("ankle plantarflexion (deg)")
    ax.set_ylabel("knee flexion (deg)")
    ax.set_title(f"{DISPLAY_NAMES[s.law]}, {s.rate_hz:g} Hz, delay {s.delay}, {s.subject}, hip {s.hip_deg:g} deg",
                 fontsize=9)
    ax.legend(fontsize=7, loc="upper right")
    subj = sorted({r.subject for r in rows})
    rates = sorted({r.rate_hz for r in rows})
    for law in [x for x in LAW_NAMES if any(r.law == x for r in rows)]:
        c = COLOURS.get(law, "k")
        th = [min(max_stable_delay(rows, sb, law, rt) for sb in subj) for rt in rates]
        me = [[x for x in (max_stable_delay(rows, sb, law, rt, True) for sb in subj) if x is not None]
              for rt in rates]
        top = max(r.delay for r in rows)
        gait = [max([-1] + [d for d in range(top + 1)
                            if all(r.theory_gait_radius < 1 for r in rows
                                   if r.law == law and r.rate_hz == rt and r.delay == d)]) for rt in rates]
        ax2.plot(rates, th, "-o", color=c, ms=8 if law == "pd" else 5,
                 label=f"{DISPLAY_NAMES[law]}: theory, workspace" + (" (PD+G: the same)" if law == "pd" else ""))
        ax2.plot(rates, [min(m) if m else np.nan for m in me], "x", color=c, ms=10,
                 label=f"{DISPLAY_NAMES[law]}: measured at the worst pose")
        ax2.plot(rates, gait, ":", color=c, label=f"{DISPLAY_NAMES[law]}: theory, along the gait")
    ax2.set_xscale("log")
    ax2.minorticks_off()
    ax2.set_xticks(rates)
    ax2.set_xticklabels([f"{r:g}" for r in rates])
    ax2.set_xlabel("control rate (Hz)")
    ax2.set_ylabel(f"largest delay stable at every pose (periods; {top} = >= {top})")
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=7)
    return _save(fig, Path(path), f"Stability over the pose space (AAOS ranges), worst of {', '.join(subj)}")


@error_boundary("python -m exo_study.workspace_stability")
def main(argv: list[str] | None = None) -> int:
    """``python -m exo_study.workspace_stability`` (``exo-experiment --stability-map --workspace``):
    the map over the pose space, its CSV, the boundary slice and the figure."""
    import sys

    p = OneLineParser(prog="python -m exo_study.workspace_stability", description=__doc__.splitlines()[0])
    p.add_argument("--subjects", nargs="+", default=None, metavar="NAME",
                   help="subjects (default: the five presets)")
    p.add_argument("--simulate-subjects", nargs="+", default=None, metavar="NAME",
                   help="subjects whose worst poses are also simulated (default: the worst subject by the "
                   "theory, and M01)")
    p.add_argument("--rates", nargs="+", type=shared("control-rate"), default=None, metavar="HZ",
                   help="control rates (default 250 500 1000 2000)")
    p.add_argument("--delays", nargs="+", type=shared("delay-periods"), default=None, metavar="N",
                   help="delays in periods (default 0 1 2 3 4)")
    p.add_argument("--seed", type=shared("seed"), default=0, help="seed of the initial offsets")
    p.add_argument("--csv", metavar="CSV", help="write the map's rows here")
    p.add_argument("--figure", metavar="PNG", help="draw the boundary slice and the map into this file")
    a = p.parse_args(argv)
    try:
        return _run_main(a)
    except ExoError as exc:  # a bad subject, rate or delay: one line, before any long work
        print(f"{p.prog}: error: {exc}", file=sys.stderr)
        return 2


def _run_main(a) -> int:
    import platform
    import sys
    import time

    ws = sys.modules[__name__]
    t0 = time.perf_counter()

    subjects = tuple(a.subjects or ws.SUBJECTS)
    for s in subjects + tuple(a.simulate_subjects or ()):
        ExoModel.from_subject(s)  # a bad name fails here, before the long work
    rates = tuple(a.rates or ws.RATES_HZ)
    delays = tuple(a.delays or ws.DELAYS)
    for r in rates:
        if not (math.isfinite(r) and 1.0 <= r <= 20000.0):
            raise ParameterError(f"--rates: expected rates in [1, 20000] Hz, got {r!r}")
    for d in delays:
        if isinstance(d, bool) or d < 0:
            raise ParameterError(f"--delays: expected whole numbers of periods >= 0, got {d!r}")
    rows = ws.workspace_map(subjects, rates_hz=rates, delays=delays, simulate_subjects=a.simulate_subjects,
                            duration=1.0, seed=a.seed)
    t_map = time.perf_counter() - t0
    worst_subject = max(rows, key=lambda r: (r.law == "pd", r.theory_worst_radius)).subject
    r = ws.AAOS_RANGES
    print(f"Stability over the pose space: subjects {', '.join(subjects)}, Table-2 gains, poses in "
          f"{r.source} (hip {r.hip_deg}, knee {r.knee_deg}, ankle {r.ankle_deg} deg, both legs alike); "
          f"theory: the linearised sampled loop's spectral radius at the worst pose (S < 1, U >= 1); "
          f"measured: the held worst pose, 1 s from offsets +/-2 deg (seed {a.seed}), unstable if it "
          f"diverges or its oscillation does not decay (U k/n: k of n subjects)")
    print()
    print(ws.format_rows(rows))
    print()
    agree = sum(x.grid_poses - x.grid_disagree for x in rows)
    total = sum(x.grid_poses for x in rows)
    print(f"Theory against simulation on every simulated pose (worst pose, its 26 neighbours, a "
          f"3 x 3 x 4 grid; every cell): {agree} of {total} verdicts agree")
    if a.csv:
        print(f"wrote {ws.write_csv(rows, a.csv)}")
    rate = 1000.0 if 1000.0 in rates else rates[0]
    d = 1 if 1 in delays else delays[0]
    slice_subject = "M01" if "M01" in subjects else worst_subject  # the subject
    sl = ws.boundary_slice(slice_subject, "pd", rate, d, seed=a.seed)
    ag = ws.slice_agreement(sl)
    print(f"Worst subject (largest PD radius): {worst_subject}. Boundary slice (PD, {rate:g} Hz, delay {d}, "
          f"{slice_subject}, hip 0, knee 0-135 x ankle -50-20 deg grid): of "
          f"{ag['poses']} poses the linearised theory agrees with the simulation on {ag['linearised']}, "
          f"the one-joint diagonal effective inertia on {ag['diagonal']}, the one-joint eig(M^-1 Kd) on "
          f"{ag['eigen']}")
    for knee in (0.0, 60.0):
        if knee in sl.knee_deg:
            i = int(np.flatnonzero(sl.knee_deg == knee)[0])
            parts = []
            for name, bad in (("measured", sl.measured_unstable[i]), ("theory", sl.radius[i] >= 1.0)):
                if not bad.any():
                    parts.append(f"stable at every ankle angle ({name})")
                    continue
                edge = sl.ankle_deg[bad].max()
                monotone = bool(bad[sl.ankle_deg <= edge].all())
                parts.append(f"unstable at ankle angles <= {edge:g} deg ({name}"
                             f"{'' if monotone else ', not at every angle below'})")
            print(f"  knee {knee:g} deg (ankle dorsiflexion +): " + "; ".join(parts))
    if a.figure:
        print(f"wrote {ws.figure(sl, rows, a.figure)}")
    print(f"({t_map:.0f} s for the map, {time.perf_counter() - t0:.0f} s in all, on {platform.node()}, "
          f"{platform.processor() or platform.machine()})")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
