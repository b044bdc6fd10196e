"""The offline experiment: the paper's simulation study (section 3.2), vectorised across trials.

A grid of conditions (subject x trajectory) x control laws x Monte Carlo trials x control modes.
Protocol (spec section 6; :mod:`exo_study.protocol`): one gait cycle per trial, samples every
0.01 s over [0, T); initial joint angles q_a(0) = q_d(0) + delta with delta uniform in
[-5, 5] deg per joint (seeded, :func:`exo_study.protocol.initial_offsets_deg`; or given
explicitly per joint), in clinical degrees (positive = more flexion / dorsiflexion);
qd_a(0) = qd_d(0); the pelvis held (default) or prescribed from the reference's pelvis motion.

The same offsets are used for every law and mode of a condition, so comparisons (the improvement
over PD) are paired trial by trial. All trials of all conditions of one law and mode are
integrated in one batch (per-row subject parameters and references).

Readings of the protocol (all recorded in every result, :class:`Reading`): the reference the
controller sees (``exact``, or a stream at ``reference_rate_hz`` held, finite-differenced or
Hermite-interpolated: :mod:`exo_control.desired`; the metrics' error is always against the exact
reference), the metric window (:class:`exo_study.protocol.MetricWindow`) and the sign of PD+G's
gravity term (an audit switch). Results are typed rows (:class:`TrialRow`, :class:`Summary`)
with ``to_dict()`` for the files.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Mapping, NamedTuple, Sequence

import numpy as np

from exo_control.desired import ReferenceMode, StreamedReference, sample_reference
from exo_control.gains import Gains
from exo_control.laws import LAW_NAMES, LAW_SETTINGS, PAPER_LAWS, check_law_settings, make_law
from exo_dynamics import ExoModel
from exo_dynamics.errors import ParameterError
from exo_dynamics.joints import JOINT_NAMES, clinical_rate_to_model, model_to_clinical_deg
from exo_dynamics.legs import LegDynamics

from . import protocol
from .metrics import ColumnAccess, MetricValues, improvement_percent, mean_std, trial_metrics
from .protocol import OFFSET_RANGE_DEG, MetricSpec, MetricWindow
from exo_sim.disturbances import Disturbances
from exo_sim.mismatch import SCALED_QUANTITIES, SCALED_SEGMENTS, ModelMismatch
from exo_sim.fast import Engine, run_simulation
from exo_sim.simulate import RowPelvis, RowReferences, SimSettings

__all__ = ["OFFSET_RANGE_DEG", "Condition", "ExperimentSpec", "ExperimentResult", "Reading",
           "TrialRow", "Summary", "run_experiment", "paired_improvements", "summarize"]


@dataclass(frozen=True)
class Condition:
    """One subject tracking one reference.

    Attributes
    ----------
    label : str
        How tables name it, e.g. ``"M01 (0.4 m/s)"``.
    plant : ExoModel
        The simulated subject.
    reference : object with ``evaluate(t)``, ``period`` (and ``pelvis_y(t)`` if prescribed)
    controller_model : ExoModel, optional
        The controller's model; default the plant's (exact model).
    speed_m_s : float or None
    trajectory : str
        Where the reference comes from (a file, ``normative@1.2``...).
    """

    label: str
    plant: ExoModel
    reference: object
    controller_model: ExoModel | None = None
    speed_m_s: float | None = None
    trajectory: str = ""

    @property
    def period(self) -> float:
        return float(self.reference.period)

    @property
    def subject(self) -> str:
        return self.plant.subject.name


@dataclass(frozen=True)
class Reading:
    """How the protocol was read for a result (recorded in every row and summary).

    Attributes
    ----------
    reference_mode : ReferenceMode
        What the controller saw: the exact reference, or the stream held / finite-differenced /
        Hermite-interpolated (the metrics' error is always against the exact reference).
    reference_rate_hz : float or None
        The stream's rate (None for ``exact``).
    metrics_from : MetricWindow
        Where the metrics start in each cycle.
    pd_g_gravity_sign : float
        +1 (the law as written) or -1 (the audit of the paper's PD+G result).
    disturbances : Disturbances
        Actuator delay and sensor noise of the sampled loop (:mod:`exo_sim.disturbances`).
    torque_limit_nm : tuple of 6 float or None
        The per-joint saturation the laws applied, N m (0 = none on that joint); None: no
        saturation on any joint (or not known: bags).
    model_mismatch : ModelMismatch
        How the controller's model was made wrong (:mod:`exo_sim.mismatch`; exact by default):
        a global mass error, the exoskeleton unknown, per-segment scale factors, random factors
        per trial (each trial's own controller model, seeded by (seed, condition, trial)).
    cycle : int or None
        The gait cycle of a multi-cycle trial (:attr:`ExperimentSpec.cycles` > 1) the metrics are
        of, 0 = the first (exo-analyze's ``cycle`` of a bag); None: the protocol's one-cycle trial.
    """

    reference_mode: ReferenceMode = ReferenceMode.EXACT
    reference_rate_hz: float | None = None
    metrics_from: MetricWindow = MetricWindow()
    pd_g_gravity_sign: float = 1.0
    disturbances: Disturbances = Disturbances()
    torque_limit_nm: tuple[float, ...] | None = None
    model_mismatch: ModelMismatch = ModelMismatch()
    cycle: int | None = None

    @property
    def is_default(self) -> bool:
        return self == Reading()

    @property
    def reference_label(self) -> str:
        """``exact`` or ``hold@100Hz``."""
        m = self.reference_mode
        return m.value if not m.sampled else f"{m.value}@{self.reference_rate_hz:g}Hz"

    @property
    def label(self) -> str:
        """One line naming the reading, e.g. ``reference hold@100Hz, metrics from 0.3 s, PD+G gravity -1``."""
        extra = "" if self.disturbances.is_zero else f", disturbances {self.disturbances.label}"
        if self.torque_limit_nm is not None:
            extra += f", torque limit {list(self.torque_limit_nm)} N m"
        if not self.model_mismatch.is_exact:
            extra += f", controller model {self.model_mismatch.label}"
        if self.cycle is not None:
            extra += f", cycle {self.cycle}"
        return (f"reference {self.reference_label}, metrics from {self.metrics_from.label}, "
                f"PD+G gravity {self.pd_g_gravity_sign:+g}{extra}")

    def to_dict(self) -> dict:
        out = {"reference_mode": self.reference_mode.value, "reference_rate_hz": self.reference_rate_hz,
               "metrics_from": self.metrics_from.label,
               "pd_g_gravity_sign": self.pd_g_gravity_sign}
        out.update(self.disturbances.to_dict())
        lim = self.torque_limit_nm or (0.0,) * 6
        out.update({f"torque_limit_{j}_nm": v for j, v in zip(JOINT_NAMES, lim)})
        out.update(self.model_mismatch.to_dict())
        if self.cycle is not None:
            out["cycle"] = self.cycle
        return out


@dataclass(frozen=True)
class ExperimentSpec:
    """Everything that defines a run (recorded with its results).

    ``metric_windows`` may hold several windows: every one is computed from the same
    simulations (one row per trial and window). ``reference_rate_hz`` is the stream's rate of
    the sampled reference modes (ignored for ``exact``).
    """

    conditions: tuple[Condition, ...]
    controllers: tuple[str, ...] = PAPER_LAWS
    trials: int = 100
    seed: int = 0
    initial_offset_deg: tuple[float, ...] | None = None  # explicit per-joint offsets (6,)
    modes: tuple[SimSettings, ...] = (SimSettings("sampled", 1000.0),)
    gains: Gains = field(default_factory=Gains.default)
    pelvis: str = "held"  # held | prescribed
    reference_mode: ReferenceMode = ReferenceMode.EXACT
    reference_rate_hz: float = 100.0
    metric_windows: tuple[MetricWindow, ...] = (MetricWindow(),)
    pd_g_gravity_sign: float = 1.0
    disturbances: Disturbances = Disturbances()
    model_mismatch: ModelMismatch = ModelMismatch()
    engine: Engine = Engine.COMPILED
    #: the laws' own settings by parameter name (:data:`exo_control.laws.LAW_SETTINGS`; missing:
    #: the default), e.g. ``{"adaptive_time_constant_cycles": 2.0}``
    law_settings: Mapping[str, Any] = field(default_factory=dict)
    #: gait cycles per trial (1: the paper's protocol); with more, every row is one cycle of a
    #: trial (its reading's ``cycle``), the metrics of each cycle as exo-analyze computes a bag's
    cycles: int = 1

    def __post_init__(self) -> None:
        object.__setattr__(self, "engine", Engine.parse(self.engine))
        object.__setattr__(self, "law_settings", check_law_settings(self.law_settings, "law_settings"))
        own = {law for law, _, _ in LAW_SETTINGS.values()}
        for c in self.controllers:   # the settings' values checked now, before any simulation
            if c in own and self.conditions:
                make_law(c, self.conditions[0].plant, self.gains, settings=self.law_settings)
        if not self.conditions:
            raise ParameterError("conditions: expected at least one subject x trajectory, got none")
        for c in self.controllers:
            if c not in LAW_NAMES:
                raise ParameterError(f"controller: expected names from {LAW_NAMES}, got {c!r}")
        if not isinstance(self.trials, int) or self.trials < 1:
            raise ParameterError(f"trials: expected an integer >= 1, got {self.trials!r}")
        if isinstance(self.cycles, bool) or not isinstance(self.cycles, int) or self.cycles < 1:
            raise ParameterError(f"cycles: expected an integer >= 1 (gait cycles per trial), got {self.cycles!r}")
        if self.initial_offset_deg is not None and len(self.initial_offset_deg) != 6:
            raise ParameterError(f"initial_offset_deg: expected 6 values in joint order "
                                 f"{JOINT_NAMES}, got {len(self.initial_offset_deg)}")
        if self.pelvis not in ("held", "prescribed"):
            raise ParameterError(f"pelvis: expected 'held' or 'prescribed', got {self.pelvis!r}")
        object.__setattr__(self, "reference_mode", ReferenceMode.parse(self.reference_mode, "reference_mode"))
        r = self.reference_rate_hz
        if not isinstance(r, (int, float)) or isinstance(r, bool) or not math.isfinite(r) or r <= 0:
            raise ParameterError(f"reference_rate_hz: expected a finite rate > 0 Hz, got {r!r}")
        if self.reference_mode.sampled and abs(1e9 / r - round(1e9 / r)) > 1e-6:
            raise ParameterError(f"reference_rate_hz: expected a rate whose period is a whole number "
                                 f"of nanoseconds, got {r!r}")
        if self.pd_g_gravity_sign not in (1, -1) or isinstance(self.pd_g_gravity_sign, bool):
            raise ParameterError(f"pd_g_gravity_sign: expected +1 or -1, got {self.pd_g_gravity_sign!r}")
        if not self.metric_windows or not all(isinstance(w, MetricWindow) for w in self.metric_windows):
            raise ParameterError(f"metric_windows: expected one or more MetricWindow, got {self.metric_windows!r}")
        if not isinstance(self.disturbances, Disturbances):
            raise ParameterError(f"disturbances: expected a Disturbances, got {self.disturbances!r}")
        if not isinstance(self.model_mismatch, ModelMismatch):
            raise ParameterError(f"model_mismatch: expected a ModelMismatch, got {self.model_mismatch!r}")
        if not self.disturbances.loop_is_zero and any(m.mode != "sampled" for m in self.modes):
            raise ParameterError(f"disturbances: expected only sampled modes with a delay, sensor "
                                 f"noise, velocity estimate or torque bandwidth, got {[m.label for m in self.modes]}")
        for c in self.conditions:
            protocol.check_period(c.period, f"condition {c.label}: period")
            for w in self.metric_windows:
                w.check(c.period, f"metrics_from (condition {c.label})")

    def offsets_deg(self, condition_index: int) -> np.ndarray:
        """Initial offsets of every trial of a condition, clinical deg, shape (trials, 6)."""
        return protocol.initial_offsets_deg(self.seed, condition_index, self.trials,
                                            self.initial_offset_deg)

    def reading(self, window: MetricWindow, cycle: int | None = None) -> Reading:
        """The :class:`Reading` of results computed over ``window`` (of gait cycle ``cycle`` of a
        multi-cycle trial)."""
        sampled = self.reference_mode.sampled
        return Reading(self.reference_mode, float(self.reference_rate_hz) if sampled else None,
                       window, float(self.pd_g_gravity_sign), self.disturbances,
                       tuple(float(x) for x in self.gains.torque_limit) if self.gains.saturated else None,
                       self.model_mismatch, cycle)

    def describe(self) -> dict:
        """The settings as plain data (JSON-serialisable)."""
        return {
            "conditions": [{"label": c.label, "subject": c.subject, "trajectory": c.trajectory,
                            "speed_m_s": c.speed_m_s, "period_s": c.period,
                            "controller_subject": (c.controller_model or c.plant).subject.name}
                           for c in self.conditions],
            "controllers": list(self.controllers), "trials": self.trials, "cycles": self.cycles, "seed": self.seed,
            "initial_offset_deg": None if self.initial_offset_deg is None else list(self.initial_offset_deg),
            "initial_offset_range_deg": OFFSET_RANGE_DEG,
            "modes": [{"label": m.label, "mode": m.mode, "control_rate_hz": m.control_rate_hz,
                       "max_plant_dt_s": m.max_plant_dt, "output_dt_s": m.output_dt} for m in self.modes],
            "gains": self.gains.to_dict(), "pelvis": self.pelvis,
            "reference_mode": self.reference_mode.value,
            "reference_rate_hz": self.reference_rate_hz if self.reference_mode.sampled else None,
            "metrics_from": [w.label for w in self.metric_windows],
            "pd_g_gravity_sign": self.pd_g_gravity_sign,
            "disturbances": self.disturbances.to_dict(),
            "model_mismatch": self.model_mismatch.to_dict(),
            "engine": self.engine.value,
            "law_settings": {k: self.law_settings.get(k, default) for k, (law, _, default) in LAW_SETTINGS.items()
                             if law in self.controllers},
            "metrics_error_against": "the exact reference (whatever the controller saw)",
        }


@dataclass(frozen=True)
class TrialRow(ColumnAccess):
    """One trial (offline) or one gait cycle (a bag) of one law: what it was and its metrics.

    ``metrics`` is None for a diverged trial (never numbers). ``to_dict()`` gives the results
    files' flat columns (``offset_<joint>_deg``, ``rmse_<joint>_deg``, ... as before).
    ``controller_factors`` (9 floats, dimensionless, or None) are the controller model's scale
    factors this trial used when the mismatch is random (:meth:`exo_sim.mismatch.ModelMismatch.
    factors`, rows mass, length, inertia x columns thigh, shank, foot, row-major), written as
    ``trial_controller_<quantity>_factor_<segment>``.
    """

    condition: str
    subject: str
    trajectory: str | None
    speed_m_s: float | None
    period_s: float
    controller: str
    mode: str
    hold: str
    control_rate_hz: float | None
    trial: int
    seed: int | None
    diverged: bool
    diverged_at_s: float | None
    metrics: MetricValues | None
    offsets_deg: tuple[float, ...] | None = None
    reading: Reading | None = None
    improvement_vs_pd_percent: float | None = None
    controller_factors: tuple[float, ...] | None = None

    @property
    def rmse_deg(self) -> float | None:
        return None if self.metrics is None else self.metrics.rmse_deg

    @property
    def torque_rms_nm(self) -> float | None:
        return None if self.metrics is None else self.metrics.torque_rms_nm

    @property
    def group(self) -> tuple:
        """(condition, mode, reading): the rows a PD trial pairs with (by trial index)."""
        return (self.condition, self.mode, self.reading)

    def _head(self) -> dict:
        return {"condition": self.condition, "subject": self.subject, "trajectory": self.trajectory,
                "speed_m_s": self.speed_m_s, "period_s": self.period_s, "controller": self.controller,
                "mode": self.mode, "hold": self.hold, "control_rate_hz": self.control_rate_hz,
                "trial": self.trial, "seed": self.seed}

    def _tail(self) -> dict:
        out = {"diverged": self.diverged, "diverged_at_s": self.diverged_at_s}
        out.update(self.metrics.to_dict() if self.metrics is not None
                   else dict.fromkeys(MetricValues.KEYS))
        out["improvement_vs_pd_percent"] = self.improvement_vs_pd_percent
        if self.reading is not None:
            out.update(self.reading.to_dict())
        return out

    def to_dict(self) -> dict:
        out = self._head()
        if self.offsets_deg is not None:
            out.update({f"offset_{j}_deg": v for j, v in zip(JOINT_NAMES, self.offsets_deg)})
        if self.controller_factors is not None:
            names = [f"trial_controller_{q}_factor_{seg}" for q in SCALED_QUANTITIES for seg in SCALED_SEGMENTS]
            out.update(zip(names, self.controller_factors))
        out.update(self._tail())
        return out


class TraceKey(NamedTuple):
    """Which cell a :class:`Trace` is of (equal to the plain tuple (condition, controller, mode))."""

    condition: str
    controller: str
    mode: str


@dataclass(frozen=True, eq=False)
class Trace:
    """The trajectories of one cell's first trial (offline) or first gait cycle (a bag), for the
    figures. K samples; joint order l_hip .. r_ankle.

    Attributes
    ----------
    t : ndarray (K,)
        Time from the trial's (cycle's) start, s.
    q_deg, q_d_deg : ndarray (K, 6)
        Measured and desired joint angles, clinical degrees.
    tau : ndarray (K, 6)
        Applied joint torque, N m.
    diverged : bool
        The trial (cycle) diverged (the arrays end there or hold what was measured).
    error_deg : ndarray (K, 6) or None
        Tracking error q_d - q, clinical degrees, where it is not ``q_d_deg - q_deg`` of the
        arrays above (a bag: the error on the desired grid); None: that difference.
    tau_ff, tau_fb : ndarray (K, 6) or None
        Feed-forward and feedback parts of the torque, N m (offline only).
    """

    t: np.ndarray
    q_deg: np.ndarray
    q_d_deg: np.ndarray
    tau: np.ndarray
    diverged: bool
    error_deg: np.ndarray | None = None
    tau_ff: np.ndarray | None = None
    tau_fb: np.ndarray | None = None

    @property
    def error(self) -> np.ndarray:
        """q_d - q, clinical degrees (K, 6)."""
        return self.error_deg if self.error_deg is not None else self.q_d_deg - self.q_deg


@dataclass
class ExperimentResult:
    """One row per trial and metric window, plus the trajectories of trial 0 of every cell."""

    spec: ExperimentSpec
    rows: list[TrialRow]
    #: TraceKey(condition label, law, mode label) -> the Trace of trial 0
    traces: dict[TraceKey, Trace] = field(default_factory=dict)
    wall_time_s: float = 0.0
    simulated_s: float = 0.0


def controller_reference(spec: ExperimentSpec, duration: float, trials: int | None = None):
    """What the law sees: None (the exact reference) or a :class:`StreamedReference` over every
    row (``trials`` rows per condition, default ``spec.trials``), sampled from each condition's
    reference at ``spec.reference_rate_hz``."""
    if not spec.reference_mode.sampled:
        return None
    per = [sample_reference(c.reference, spec.reference_rate_hz, duration) for c in spec.conditions]
    from exo_control.desired import Samples

    samples = Samples(per[0].t, np.stack([s.q for s in per], 1), np.stack([s.qd for s in per], 1),
                      np.stack([s.qdd for s in per], 1))
    index = np.repeat(np.arange(len(spec.conditions)), spec.trials if trials is None else trials)
    return StreamedReference(samples, spec.reference_mode, index)


def run_experiment(spec: ExperimentSpec, progress: Callable[[float], None] | None = None,
                   trials: range | None = None) -> ExperimentResult:
    """Run every law and mode of ``spec``; each (law, mode) is one batch over all trials.

    Parameters
    ----------
    spec : ExperimentSpec
    progress : callable(fraction), optional
    trials : range, optional
        Only these trials (indices in ``0..spec.trials - 1``, step 1) of every condition, e.g. a
        chunk of a sweep's point. Each trial's offsets and sensor noise are drawn from its own
        (condition, trial index), so its row is the one the whole run gives (the row's ``trial``
        is the index in the whole run); default every trial.
    """
    import time

    t_start = time.perf_counter()
    conds = spec.conditions
    trials = spec_trials(spec, trials)
    n = len(trials)
    counts = [n] * len(conds)
    plant = LegDynamics.stack([c.plant for c in conds], counts)
    row_seeds = np.array([(ci, i) for ci in range(len(conds)) for i in trials])
    controller = spec.model_mismatch.controller_dynamics([c.controller_model or c.plant for c in conds],
                                                         counts, row_seeds)
    factors = ([tuple(float(x) for x in spec.model_mismatch.factors(s).ravel()) for s in row_seeds]
               if spec.model_mismatch.random_percent else [None] * len(row_seeds))
    refs = RowReferences([c.reference for c in conds], counts)
    pelvis = RowPelvis([c.reference for c in conds], counts) if spec.pelvis == "prescribed" else None
    offsets = np.concatenate([spec.offsets_deg(i)[trials.start:trials.stop] for i in range(len(conds))])
    q0, qd0, _ = refs(0.0)
    qa0 = q0 + clinical_rate_to_model(offsets)
    duration = spec.cycles * max(c.period for c in conds)
    ctrl_ref = controller_reference(spec, duration, n)
    jobs = [(law, mode) for mode in spec.modes for law in spec.controllers]
    rows: list[TrialRow] = []
    traces = {}
    simulated = 0.0
    for j, (law_name, mode) in enumerate(jobs):
        law = make_law(law_name, controller, spec.gains, gravity_sign=spec.pd_g_gravity_sign,
                       settings=spec.law_settings)

        def tick(f, j=j):
            if progress:
                progress((j + f) / len(jobs))

        res = run_simulation(spec.engine, plant, law, refs, qa0, qd0, duration, mode, pelvis_acc=pelvis,
                             progress=tick, controller_reference=ctrl_ref,
                             disturbances=None if spec.disturbances.is_zero else spec.disturbances,
                             row_seeds=row_seeds)
        simulated += duration * len(qa0)
        err = res.error_deg
        for ci, cond in enumerate(conds):
            sl = slice(ci * n, (ci + 1) * n)
            k = max(1, math.ceil(cond.period / mode.output_dt - 1e-9))
            for c, window, sel, t_c in _cycle_windows(spec, cond.period, res.t, k):
                died = res.diverged[sl] & (res.diverged_at_s[sl] < (c + 1) * cond.period)
                met = trial_metrics(err[sl, sel], res.tau[sl, sel], t_c, cond.period,
                                    spec=MetricSpec(window), tau_feedback=res.tau_fb[sl, sel],
                                    tau_feedforward=res.tau_ff[sl, sel])
                reading = spec.reading(window, None if spec.cycles == 1 else c)
                for i, trial in enumerate(trials):
                    rows.append(TrialRow(
                        condition=cond.label, subject=cond.subject, trajectory=cond.trajectory,
                        speed_m_s=cond.speed_m_s, period_s=cond.period, controller=law_name,
                        mode=mode.label, hold=mode.mode,
                        control_rate_hz=mode.control_rate_hz if mode.mode == "sampled" else None,
                        trial=trial, seed=spec.seed,
                        offsets_deg=tuple(float(x) for x in offsets[ci * n + i]),
                        diverged=bool(died[i]),
                        diverged_at_s=float(res.diverged_at_s[ci * n + i]) if died[i] else None,
                        metrics=None if died[i] else met.row(i), reading=reading,
                        controller_factors=factors[ci * n + i]))
            died = res.diverged[sl] & (res.diverged_at_s[sl] < cond.period)
            traces[TraceKey(cond.label, law_name, mode.label)] = Trace(
                t=res.t[:k], q_deg=model_to_clinical_deg(res.q[ci * n, :k]),
                q_d_deg=model_to_clinical_deg(res.q_d[ci * n, :k]), tau=res.tau[ci * n, :k],
                tau_ff=res.tau_ff[ci * n, :k], tau_fb=res.tau_fb[ci * n, :k], diverged=bool(died[0]))
    rows = paired_improvements(rows)
    return ExperimentResult(spec=spec, rows=rows, traces=traces,
                            wall_time_s=time.perf_counter() - t_start, simulated_s=simulated)


def _cycle_windows(spec: ExperimentSpec, period: float, t: np.ndarray, k: int):
    """(cycle, metric window, sample selection, time within the cycle) of every row set a
    condition's result gives: the protocol's one cycle (the first ``k`` samples, t < T), or with
    ``spec.cycles`` > 1 each cycle c of the samples with floor(t / T) = c (exo-analyze's split of a
    bag, :func:`exo_analysis.analysis._cycles`), its times t - c T."""
    if spec.cycles == 1:
        for window in spec.metric_windows:
            yield 0, window, slice(0, k), t[:k]
        return
    cycle_of = np.floor(t / period + 1e-9).astype(int)
    for c in range(spec.cycles):
        sel = np.flatnonzero(cycle_of == c)
        for window in spec.metric_windows:
            yield c, window, sel, t[sel] - c * period


def memory_estimate_bytes(spec: ExperimentSpec, trials: int | None = None) -> float:
    """Peak memory of :func:`run_experiment`'s largest simulation, bytes (an estimate, used to
    refuse a run that cannot fit before it allocates anything: :func:`exo_dynamics.ranges.require_memory`).

    Counted: the per-step tables of the compiled engine (step and half-step times, the exact
    and the controller's reference, the pelvis table: each distinct reference once), the
    sensor noise of every row and update, and the seven (rows, samples, 6) output arrays, with
    the results kept of every (law, mode). Each is a float64 array; Python objects and the
    interpreter are not counted.
    """
    n = spec.trials if trials is None else trials
    refs = max(1, len(spec.conditions))
    rows = n * refs
    duration = spec.cycles * max(c.period for c in spec.conditions) if spec.conditions else 0.0
    peak = 0.0
    kept = 0.0
    for mode in spec.modes:
        h, sub, per_out = mode.steps()
        k = max(1, math.ceil(duration / mode.output_dt - 1e-9))
        steps = (k - 1) * per_out * sub + 1
        updates = (k - 1) * per_out + 1
        per_step = 3 + 18 * refs + (4 * refs if spec.pelvis == "prescribed" else 0)
        tables = steps * per_step + updates * 18 * refs
        noise = rows * updates * 12 if not spec.disturbances.is_zero else 0
        outputs = rows * k * 6 * 7
        peak = max(peak, 8.0 * (tables + noise + outputs))
        kept += 8.0 * outputs * len(spec.controllers)
    return peak + kept


def spec_trials(spec: ExperimentSpec, trials: range | None = None) -> range:
    """``trials`` checked against ``spec`` (a non-empty step-1 range within 0..spec.trials - 1),
    or every trial of ``spec``."""
    if trials is None:
        return range(spec.trials)
    if (not isinstance(trials, range) or trials.step != 1 or not 0 <= trials.start < trials.stop
            or trials.stop > spec.trials):
        raise ParameterError(f"trials: expected a range of step 1 within 0..{spec.trials - 1}, got {trials!r}")
    return trials


def paired_improvements(rows: Sequence[TrialRow]) -> list[TrialRow]:
    """The rows with ``improvement_vs_pd_percent`` set: each trial against the PD trial of the
    same condition, mode, reading and trial index (None for PD, a missing PD or a diverged side).

    This is the per-trial statistic; the paper's Table-6 improvement is the ratio of the mean
    RMSEs (:attr:`Summary.improvement_vs_pd_percent`).
    """
    pd = {(*r.group, r.trial): r.rmse_deg for r in rows if r.controller == "pd"}
    out = []
    for r in rows:
        base = pd.get((*r.group, r.trial))
        value = None
        if r.controller != "pd" and base is not None and r.rmse_deg is not None:
            value = float(improvement_percent(base, r.rmse_deg))
        out.append(replace(r, improvement_vs_pd_percent=value))
    return out


@dataclass(frozen=True)
class Summary(ColumnAccess):
    """One (condition, mode, reading, law): statistics over its trials.

    Means are over the ``completed`` trials (``trials - diverged``); diverged trials are counted,
    never averaged. ``rmse_std_deg`` is the sample standard deviation (ddof = 1) across the
    Monte Carlo trials of the initial perturbation; max error, SSE and the torques are means of
    the per-trial values.

    ``improvement_vs_pd_percent`` is the paper's Table-6 definition, the ratio of the mean RMSEs
    (RMSE_PD - RMSE_X) / RMSE_PD of the means (each over its own completed trials);
    ``improvement_per_trial_mean_percent`` +/- ``improvement_per_trial_std_percent`` is the mean
    (and ddof = 1 spread) of the paired per-trial ratios over ``improvement_pairs`` trials where
    both PD and this law completed.
    """

    condition: str
    mode: str
    controller: str
    subject: str
    speed_m_s: float | None
    trials: int
    diverged: int
    rmse_deg: float
    rmse_std_deg: float
    max_error_deg: float
    sse_deg: float
    torque_rms_nm: float
    torque_rms_feedback_nm: float
    torque_rms_feedforward_nm: float
    rmse_joint_deg: tuple[float, ...]
    torque_rms_joint_nm: tuple[float, ...]
    reading: Reading | None = None
    improvement_vs_pd_percent: float | None = None
    improvement_per_trial_mean_percent: float | None = None
    improvement_per_trial_std_percent: float | None = None
    improvement_pairs: int = 0
    pd_completed: int | None = None

    @property
    def completed(self) -> int:
        """Trials that did not diverge: the ones every mean is over."""
        return self.trials - self.diverged

    def to_dict(self) -> dict:
        out = {"condition": self.condition, "mode": self.mode, "controller": self.controller,
               "trials": self.trials, "diverged": self.diverged, "completed": self.completed,
               "subject": self.subject, "speed_m_s": self.speed_m_s,
               "rmse_deg": self.rmse_deg, "rmse_std_deg": self.rmse_std_deg,
               "max_error_deg": self.max_error_deg, "sse_deg": self.sse_deg,
               "torque_rms_nm": self.torque_rms_nm, "torque_rms_feedback_nm": self.torque_rms_feedback_nm,
               "torque_rms_feedforward_nm": self.torque_rms_feedforward_nm,
               "improvement_vs_pd_percent": self.improvement_vs_pd_percent,
               "improvement_definition": "ratio of the mean RMSEs (the paper's Table 6)",
               "improvement_per_trial_mean_percent": self.improvement_per_trial_mean_percent,
               "improvement_per_trial_std_percent": self.improvement_per_trial_std_percent,
               "improvement_pairs": self.improvement_pairs, "pd_completed": self.pd_completed}
        out.update({f"rmse_{j}_deg": v for j, v in zip(JOINT_NAMES, self.rmse_joint_deg)})
        out.update({f"torque_rms_{j}_nm": v for j, v in zip(JOINT_NAMES, self.torque_rms_joint_nm)})
        if self.reading is not None:
            out.update(self.reading.to_dict())
        return out


def summarize(rows: Sequence[TrialRow]) -> list[Summary]:
    """One :class:`Summary` per (condition, mode, reading, controller), in first-seen order."""
    groups: dict[tuple, list[TrialRow]] = {}
    for r in rows:
        groups.setdefault((*r.group, r.controller), []).append(r)
    base = {}
    for key, rs in groups.items():
        ok = [r.metrics for r in rs if not r.diverged and r.metrics is not None]

        def col(attr, ok=ok):
            return np.array([getattr(m, attr) for m in ok if getattr(m, attr) is not None], dtype=float)

        def joint(attr, j, ok=ok):
            return np.array([getattr(m, attr)[j] for m in ok], dtype=float)

        nan = float("nan")
        rmse_mean, rmse_std = mean_std(col("rmse_deg"))
        base[key] = dict(
            condition=rs[0].condition, mode=rs[0].mode, controller=rs[0].controller,
            subject=rs[0].subject, speed_m_s=rs[0].speed_m_s, trials=len(rs),
            diverged=sum(1 for r in rs if r.diverged), rmse_deg=rmse_mean, rmse_std_deg=rmse_std,
            **{a: (mean_std(col(a))[0] if ok else nan) for a in (
                "max_error_deg", "sse_deg", "torque_rms_nm", "torque_rms_feedback_nm",
                "torque_rms_feedforward_nm")},
            rmse_joint_deg=tuple(mean_std(joint("rmse_joint_deg", j))[0] if ok else nan for j in range(6)),
            torque_rms_joint_nm=tuple(mean_std(joint("torque_rms_joint_nm", j))[0] if ok else nan
                                      for j in range(6)),
            reading=rs[0].reading)
    out = []
    for key, b in base.items():
        pd = base.get((*key[:-1], "pd"))
        if b["controller"] != "pd" and pd is not None:
            per = [r.improvement_vs_pd_percent for r in groups[key] if r.improvement_vs_pd_percent is not None]
            m, sd = mean_std(per)
            ratio = float(improvement_percent(pd["rmse_deg"], b["rmse_deg"])) \
                if math.isfinite(pd["rmse_deg"]) and math.isfinite(b["rmse_deg"]) else None
            b.update(improvement_vs_pd_percent=ratio,
                     improvement_per_trial_mean_percent=m if per else None,
                     improvement_per_trial_std_percent=sd if per else None,
                     improvement_pairs=len(per), pd_completed=pd["trials"] - pd["diverged"])
        out.append(Summary(**b))
    return out
