"""The sampled-data stability map of the three laws against control rate and actuator delay.

Theory (the fastest joint mode's velocity loop)
-----------------------------------------------
With a zero-order-held torque computed from the state d control periods earlier, the damping
term of a law on a joint of inertia I gives the velocity recursion (period dt)

    v[k+1] = v[k] - a v[k-d],   a = Kd dt / I   (PD, PD+G),   a = Kd dt   (CT),

CT's feedback being M_aa (Kp e + Kd ed): the inertia cancels. Its characteristic polynomial
z^(d+1) - z^d + a has all roots inside the unit circle iff

    0 < a < a_crit(d) = 2 sin(pi / (2 (2 d + 1)))      (a_crit(0) = 2, a_crit(1) = 1),

(:func:`critical_gain`; verified against the roots, :func:`spectral_radius`, by the tests). The
position term (Kp dt^2, ~2e-4 at 1 kHz) and the coupling of the joints are neglected. The
joint mode is the fastest one: ``Kd_j / I_j`` largest over the joints with I_j the diagonal
of M_aa at the neutral configuration (the ankle, I ~ 0.028 kg m^2 for M01: Kd/I ~ 709 1/s);
:func:`fastest_mode` also gives the largest eigenvalue of M_aa^-1 Kd (the coupled leg, ~857 1/s)
as a second estimate.

Over the pose space (issue #20), :func:`closed_loop_radius` is the exact linearised sampled loop
at a held pose (the leg's coupling through M(q)^-1, the position gain, gravity, the delay), and
:mod:`exo_study.workspace_stability` searches its worst pose; the one-joint criterion above is right
with the coupled modes (:func:`velocity_loop_gains`), not the diagonal of M (docs/robustness.md).

Measurement
-----------
:func:`measure` closes the loop (the compiled engine, :mod:`exo_sim.fast`, sampled mode, the
runner's divergence detection) from seeded offsets within +/- 5 deg of the reference and reports, per
(law, rate, delay), whether any trial diverged within ``duration``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from exo_control.gains import Gains
from exo_control.laws import DISPLAY_NAMES, PAPER_LAWS, make_law
from exo_dynamics import ExoModel
from exo_dynamics.boundary import error_boundary
from exo_dynamics.ranges import OneLineParser, shared
from exo_dynamics.joints import clinical_rate_to_model

from . import protocol
from exo_sim.disturbances import Disturbances
from exo_sim.fast import Engine, run_simulation
from exo_sim.simulate import SimSettings
from exo_sim.loop_stability import (critical_gain, spectral_radius, critical_gain_numeric, Mode, fastest_mode, LEG_JOINTS, gravity_jacobian, pd_equilibrium, expm_batch, closed_loop_radius, velocity_loop_gains)  # noqa: F401

#: Default grids of the map.
RATES_HZ: tuple[float, ...] = (100.0, 200.0, 300.0, 400.0, 500.0, 700.0, 1000.0, 1500.0, 2000.0)
DELAYS: tuple[int, ...] = (0, 1, 2, 3, 4, 5)
DELAY_RATE_HZ = 1000.0
























@dataclass(frozen=True)
class Cell:
    """One measurement: did any trial of ``law`` diverge at ``rate_hz`` with ``delay`` periods?"""

    law: str
    rate_hz: float
    delay: int
    diverged: int
    trials: int
    first_divergence_s: float | None

    @property
    def stable(self) -> bool:
        return self.diverged == 0


def measure(model: ExoModel, reference, law: str, rate_hz: float, delay: int, *, trials: int = 4,
            seed: int = 0, duration: float = 0.5, gains: Gains | None = None, armature_kg_m2=None,
            engine: Engine = Engine.COMPILED) -> Cell:
    """Close the loop of ``law`` at ``rate_hz`` with ``delay`` periods and report divergence.

    Trials start at q_d(0) + offsets uniform in +/- 5 deg per joint
    (:func:`exo_study.protocol.initial_offsets_deg`, condition 0 of ``seed``), qd(0) = qd_d(0).
    ``armature_kg_m2`` (6,): the plant's motor reflected inertia (:mod:`exo_sim.disturbances`).
    """
    g = gains or Gains.default()
    dyn = model.leg_dynamics()
    ctrl = make_law(law, dyn, g)
    q0, qd0, _ = reference.evaluate(0.0)
    offsets = protocol.initial_offsets_deg(seed, 0, trials, None)
    qa0 = q0 + clinical_rate_to_model(offsets)
    settings = SimSettings("sampled", float(rate_hz), output_dt=max(1.0, round(0.01 * rate_hz)) / rate_hz)
    dist = Disturbances(delay_periods=delay, armature_kg_m2=(0.0,) * 6 if armature_kg_m2 is None
                        else tuple(armature_kg_m2))
    res = run_simulation(engine, dyn, ctrl, reference.evaluate, qa0, np.broadcast_to(qd0, qa0.shape),
                         duration, settings, disturbances=dist)
    n_div = int(res.diverged.sum())
    first = float(np.nanmin(res.diverged_at_s)) if n_div else None
    return Cell(law, float(rate_hz), int(delay), n_div, trials, first)


def min_stable(cells: Sequence[Cell], key) -> float | int | None:
    """The lowest grid value from which every larger one is stable (None if the largest is not)."""
    cells = sorted(cells, key=key)
    best = None
    for c in reversed(cells):
        if not c.stable:
            break
        best = key(c)
    return best


def max_stable_delay(cells: Sequence[Cell]) -> int:
    """The largest delay up to which every delay of the grid is stable (-1 if none is)."""
    d = -1
    for c in sorted(cells, key=lambda c: c.delay):
        if not c.stable:
            break
        d = c.delay
    return d


def stability_map(model: ExoModel, reference, laws: Sequence[str] = PAPER_LAWS,
                  rates_hz: Sequence[float] = RATES_HZ, delays: Sequence[int] = DELAYS,
                  delay_rate_hz: float = DELAY_RATE_HZ, *, trials: int = 4, seed: int = 0,
                  duration: float = 0.5, gains: Gains | None = None, armature_kg_m2=None) -> dict:
    """Measure every law on the rate grid (no delay) and the delay grid (at ``delay_rate_hz``),
    with the plant's motor armature ``armature_kg_m2`` (6,) if given (theory: I + I_a).

    Returns
    -------
    dict
        law -> {"mode": Mode, "rate": [Cell], "delay": [Cell]}.
    """
    g = gains or Gains.default()
    out = {}
    for law in laws:
        out[law] = {
            "mode": fastest_mode(model, g, law, armature_kg_m2),
            "rate": [measure(model, reference, law, r, 0, trials=trials, seed=seed, duration=duration,
                             gains=g, armature_kg_m2=armature_kg_m2) for r in rates_hz],
            "delay": [measure(model, reference, law, delay_rate_hz, d, trials=trials, seed=seed,
                              duration=duration, gains=g, armature_kg_m2=armature_kg_m2) for d in delays],
        }
    return out


def format_map(result: dict, delay_rate_hz: float = DELAY_RATE_HZ) -> str:
    """The map as Markdown tables: measured verdicts beside the theory of the fastest mode."""
    lines = []
    laws = list(result)
    rates = [c.rate_hz for c in result[laws[0]]["rate"]]
    delays = [c.delay for c in result[laws[0]]["delay"]]
    lines.append("Fastest velocity-loop mode (a = K dt):")
    lines.append("")
    lines.append("| Law | Joint | I (kg m^2) | K = Kd/I or Kd (1/s) | coupled eig M^-1 Kd (1/s) |")
    lines.append("| --- | --- | --- | --- | --- |")
    for law in laws:
        m = result[law]["mode"]
        inertia = f"{m.inertia_kg_m2:.4f}" if m.inertia_kg_m2 is not None else "(cancels)"
        lines.append(f"| {DISPLAY_NAMES[law]} | {m.joint} | {inertia} | {m.rate_per_s:.1f} | "
                     f"{m.coupled_rate_per_s:.1f} |")
    lines += ["", "Against control rate (no delay): S stable, D diverged (diverged trials / trials):", ""]
    lines.append("| Law | " + " | ".join(f"{r:g} Hz" for r in rates) +
                 " | measured min stable | theory min rate (diag / coupled) |")
    lines.append("| --- " * (len(rates) + 3) + "|")
    for law in laws:
        cells = result[law]["rate"]
        m = result[law]["mode"]
        meas = min_stable(cells, key=lambda c: c.rate_hz)
        verdict = " | ".join("S" if c.stable else f"D {c.diverged}/{c.trials}" for c in cells)
        lines.append(f"| {DISPLAY_NAMES[law]} | {verdict} | {meas if meas is None else f'{meas:g} Hz'} | "
                     f"{m.min_rate_hz(0):.0f} / {m.min_rate_hz(0, True):.0f} Hz |")
    lines += ["", f"Against actuator delay at {delay_rate_hz:g} Hz:", ""]
    lines.append("| Law | a = K dt | " + " | ".join(f"d={d}" for d in delays) +
                 " | measured max stable | theory max delay (diag / coupled) |")
    lines.append("| --- " * (len(delays) + 4) + "|")
    for law in laws:
        cells = result[law]["delay"]
        m = result[law]["mode"]
        verdict = " | ".join("S" if c.stable else f"D {c.diverged}/{c.trials}" for c in cells)
        meas = max_stable_delay(cells)
        top = max(delays)
        shown = f">= {top}" if meas == top else str(meas)
        lines.append(f"| {DISPLAY_NAMES[law]} | {m.rate_per_s / delay_rate_hz:.3f} | {verdict} | {shown} | "
                     f"{m.max_delay(delay_rate_hz)} / {m.max_delay(delay_rate_hz, True)} |")
    lines += ["", "Theory: a_crit(d) = 2 sin(pi / (2 (2d + 1))) = " +
              ", ".join(f"{critical_gain(d):.4f}" for d in delays) + f" for d = {delays}."]
    return "\n".join(lines)


def figure_map(result: dict, path, delay_rate_hz: float = DELAY_RATE_HZ, title: str | None = None):
    """The map as a figure: the diverged fraction of the trials against control rate (no delay)
    and against actuator delay (at ``delay_rate_hz``), one line per law, with the theory's limit
    of each law's fastest mode as a dashed vertical line of its colour (minimum stable rate;
    largest stable delay + 1/2, between the last stable and the first unstable delay).

    Parameters
    ----------
    result : dict
        :func:`stability_map`'s result.
    path : str or Path
        The PNG to write.

    Returns
    -------
    Path
    """
    from pathlib import Path

    from .report import COLOURS, _plt, _save

    plt = _plt()
    fig, (ax_r, ax_d) = plt.subplots(1, 2, figsize=(11, 4))
    styles = {"pd": dict(marker="o", ms=8), "pd_g": dict(marker="s", ms=4, ls="--"), "ct": dict(marker="^", ms=6)}
    for law, res in result.items():
        colour, name, m = COLOURS.get(law, "k"), DISPLAY_NAMES.get(law, law), res["mode"]
        style = {"ls": "-", **styles.get(law, {"marker": "o"})}  # PD and PD+G often coincide: both visible
        rates = [c.rate_hz for c in res["rate"]]
        ax_r.plot(rates, [c.diverged / c.trials for c in res["rate"]], color=colour, label=name, **style)
        ax_r.axvline(m.min_rate_hz(0), color=colour, ls="--", lw=1)
        delays = [c.delay for c in res["delay"]]
        ax_d.plot(delays, [c.diverged / c.trials for c in res["delay"]], color=colour, label=name, **style)
        top = m.max_delay(delay_rate_hz)
        if top <= max(delays):
            ax_d.axvline(top + 0.5, color=colour, ls="--", lw=1)
    ax_r.set_xscale("log")
    ax_r.set_xlabel("control rate (Hz), no delay")
    ax_d.set_xlabel(f"actuator delay (control periods at {delay_rate_hz:g} Hz)")
    for ax in (ax_r, ax_d):
        ax.set_ylabel("diverged fraction of the trials")
        ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
    ax_r.legend(title="measured; dashed: theory", fontsize=8)
    return _save(fig, Path(path), title or "Sampled-data stability of the three laws (Table-2 gains)")


@error_boundary("python -m exo_study.stability")
def main(argv: list[str] | None = None) -> int:
    """``python -m exo_study.stability``: print the map for M01 on the 1.2 m/s normative gait."""
    import platform
    import time

    from exo_gait_player.default import default_reference

    p = OneLineParser(prog="python -m exo_study.stability", description=__doc__.splitlines()[0])
    p.add_argument("--subject", default="M01")
    p.add_argument("--speed", type=shared("speed"), default=1.2, help="normative gait speed, m/s")
    p.add_argument("--trials", type=shared("trials"), default=4)
    p.add_argument("--seed", type=shared("seed"), default=0)
    p.add_argument("--duration", type=shared("duration"), default=0.5, help="s")
    p.add_argument("--rates", nargs="+", type=shared("control-rate"), default=list(RATES_HZ), metavar="HZ")
    p.add_argument("--delays", nargs="+", type=shared("delay-periods"), default=list(DELAYS))
    p.add_argument("--delay-rate", type=shared("control-rate"), default=DELAY_RATE_HZ, metavar="HZ")
    p.add_argument("--armature", nargs=6, type=shared("armature-kg-m2"), metavar="KG_M2",
                   help="the plant's motor reflected inertia per joint, kg m^2 (default none)")
    p.add_argument("--figure", metavar="PNG", help="also draw the map (diverged fraction against rate and "
                   "delay, with the theory's limits) into this file")
    a = p.parse_args(argv)
    t0 = time.perf_counter()
    res = stability_map(ExoModel.from_subject(a.subject), default_reference(a.speed), rates_hz=a.rates,
                        delays=a.delays, delay_rate_hz=a.delay_rate, trials=a.trials, seed=a.seed,
                        duration=a.duration, armature_kg_m2=a.armature)
    arm = f", armature {a.armature} kg m^2" if a.armature else ""
    print(f"Stability map: subject {a.subject}, normative gait {a.speed:g} m/s, Table-2 gains, "
          f"{a.trials} trials (offsets +/-5 deg, seed {a.seed}), {a.duration:g} s, divergence as the runner{arm}")
    print()
    print(format_map(res, a.delay_rate))
    print()
    if a.figure:
        arm_title = " with armature" if a.armature else ""
        print(f"wrote {figure_map(res, a.figure, a.delay_rate, f'Sampled-data stability, {a.subject}, Table-2 gains{arm_title}')}")
    print(f"({time.perf_counter() - t0:.0f} s on {platform.node()}, {platform.processor() or platform.machine()})")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
