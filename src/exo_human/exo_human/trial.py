"""Closed-loop trials on the coupled plant, offline, and their interaction metrics.

The loop is the rigid plant's sampled loop (:mod:`exo_sim.simulate`, ``sampled`` mode): the law
sees the **exoskeleton's encoders** at the start of each control period (1 kHz by default), its
state (if any) advances once per period, and its torque is held over the period; the plant
advances with fixed-step classical RK4 sub-steps. The stiff cuffs set the step: h =
``step_ratio`` / ``CoupledPlant.max_rate()`` (the largest |eigenvalue| of the linearised free
dynamics), rounded down to a whole number of sub-steps per control period; the default ratio
was chosen from the measured accuracy/cost table in ``docs/human_in_the_loop.md``
(``bench/bench_human.py``). The human's own effort and its passive moments act continuously
(evaluated at every RK4 stage).

Recorded every ``output_dt`` (0.01 s, the paper's sampling): exoskeleton and human joint states,
the applied torque, the reference and the cuff forces. The cuff metrics (RMS, peak) are taken
over every control period (1 kHz), so a short force peak is not missed by the 100 Hz record.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from exo_control.laws.base import ControlLaw
from exo_dynamics.errors import ParameterError, ShapeError
from exo_dynamics.joints import JOINT_NAMES, clinical_rate_to_model, model_rate_to_clinical_deg
from exo_dynamics.legs import joint_rows

from .coupled import CUFF_NAMES, CoupledPlant, ReferenceFn

#: Default h x max_rate of the RK4 sub-steps (docs/human_in_the_loop.md: the accuracy/cost table).
DEFAULT_STEP_RATIO = 1.0
#: The integration paths (:attr:`CoupledSettings.engine`).
ENGINES = ("numpy", "compiled")


@dataclass(frozen=True)
class CoupledSettings:
    """How the loop on the coupled plant is closed and integrated.

    Attributes
    ----------
    control_rate_hz : float
        Rate of the sampled law, Hz.
    output_dt : float
        Sampling of the recorded trajectories, s (a whole number of control periods).
    step_ratio : float
        h x max_rate of the RK4 sub-steps (RK4 is stable up to about 2.8 on the real axis).
    substeps : int or None
        RK4 steps per control period, overriding ``step_ratio``.
    divergence_error_rad, divergence_rate_rad_s : float
        A row whose exoskeleton or human error exceeds the first, or whose rates the second, or
        whose state is not finite, is frozen and marked diverged.
    engine : {"numpy", "compiled"}
        ``numpy`` (the reference path: :meth:`CoupledPlant.accelerations`) or ``compiled``
        (:mod:`exo_human.compiled`: the same arithmetic in numba; tested against numpy). With a
        registered law (:class:`exo_control.laws.ControlLaw`) the whole loop runs in one compiled
        kernel (:func:`exo_human.compiled.run_rows`, the law inside it); a plain callable law is
        called from Python each period and only the period's RK4 steps are compiled.
    """

    control_rate_hz: float = 1000.0
    output_dt: float = 0.01
    step_ratio: float = DEFAULT_STEP_RATIO
    substeps: int | None = None
    divergence_error_rad: float = math.pi
    divergence_rate_rad_s: float = 200.0
    engine: str = "numpy"

    def __post_init__(self) -> None:
        if self.engine not in ENGINES:
            raise ParameterError(f"engine: expected one of {ENGINES}, got {self.engine!r}")
        for name in ("control_rate_hz", "output_dt", "step_ratio", "divergence_error_rad",
                     "divergence_rate_rad_s"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ParameterError(f"{name}: expected a finite number > 0, got {v!r}")
        if self.step_ratio > 2.5:
            raise ParameterError(f"step_ratio: expected at most 2.5 (RK4's stability limit is about 2.8), "
                                 f"got {self.step_ratio!r}")
        ratio = self.output_dt * self.control_rate_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ParameterError(f"output_dt: expected a whole number of control periods "
                                 f"(1/{self.control_rate_hz:g} s), got {self.output_dt!r} s")
        if self.substeps is not None and (isinstance(self.substeps, bool) or not isinstance(self.substeps, int)
                                          or self.substeps < 1):
            raise ParameterError(f"substeps: expected an integer >= 1 or None, got {self.substeps!r}")


@dataclass
class CoupledResult:
    """Trajectories of N rows sampled at ``t`` (K samples), model units (rad, rad/s, N m, N).

    Attributes
    ----------
    t : ndarray (K,)
    q_exo, qd_exo, q_human, qd_human, tau, q_d, qd_d : ndarray (N, K, 6)
        Exoskeleton encoders, human joints, the applied (held) exoskeleton torque computed at
        each sample, and the exact reference.
    cuff_force : ndarray (N, K, 6, 2)
        Force of each cuff on the human [tangential, normal] (:data:`CUFF_NAMES`), N.
    cuff_rms, cuff_peak : ndarray (N, 6, 2)
        RMS and max |force| over every control period of the trial, N.
    diverged : ndarray (N,) bool; diverged_at_s : ndarray (N,)
    info : dict
        ``rk4_step_s``, ``substeps``, ``max_rate_per_s``, ``rk4_steps``, ``settings``.
    """

    t: np.ndarray
    q_exo: np.ndarray
    qd_exo: np.ndarray
    q_human: np.ndarray
    qd_human: np.ndarray
    tau: np.ndarray
    q_d: np.ndarray
    qd_d: np.ndarray
    cuff_force: np.ndarray
    cuff_rms: np.ndarray
    cuff_peak: np.ndarray
    diverged: np.ndarray
    diverged_at_s: np.ndarray
    info: dict = field(default_factory=dict)


@dataclass(frozen=True)
class InteractionMetrics:
    """Per-trial interaction metrics of N trials (numpydoc shapes; NaN rows for diverged trials).

    Attributes
    ----------
    cuff_names : tuple of str
        The 6 cuffs, :data:`exo_human.coupled.CUFF_NAMES` (l_thigh, l_shank, l_foot, r_...).
    normal_rms_n, normal_peak_n, tangential_rms_n, tangential_peak_n : ndarray (N, 6)
        RMS and peak |force| of each cuff on the wearer, across and along the segment, N, over
        every control period of the trial.
    human_rmse_deg, exo_rmse_deg : ndarray (N, 6)
        RMS tracking error of the human's joints and of the exoskeleton's encoders against the
        gait reference, clinical degrees, per joint (:data:`exo_dynamics.JOINT_NAMES`).
    human_rmse_mean_deg, exo_rmse_mean_deg : ndarray (N,)
        Mean of the six per-joint RMSEs (the paper's overall RMSE).
    torque_rms_nm : ndarray (N, 6); torque_rms_mean_nm : ndarray (N,)
        RMS exoskeleton torque per joint over the samples, N m, and its mean over the joints.
    diverged : ndarray (N,) bool
    """

    cuff_names: tuple
    normal_rms_n: np.ndarray
    normal_peak_n: np.ndarray
    tangential_rms_n: np.ndarray
    tangential_peak_n: np.ndarray
    human_rmse_deg: np.ndarray
    exo_rmse_deg: np.ndarray
    human_rmse_mean_deg: np.ndarray
    exo_rmse_mean_deg: np.ndarray
    torque_rms_nm: np.ndarray
    torque_rms_mean_nm: np.ndarray
    diverged: np.ndarray

    def row(self, i: int) -> dict:
        """Trial i as a flat mapping of named numbers (for a runner's table)."""
        out = {"diverged": bool(self.diverged[i]),
               "human_rmse_mean_deg": float(self.human_rmse_mean_deg[i]),
               "exo_rmse_mean_deg": float(self.exo_rmse_mean_deg[i]),
               "torque_rms_mean_nm": float(self.torque_rms_mean_nm[i])}
        for k, cuff in enumerate(self.cuff_names):
            for name in ("normal_rms_n", "normal_peak_n", "tangential_rms_n", "tangential_peak_n"):
                out[f"{cuff}_{name}"] = float(getattr(self, name)[i, k])
        for k, joint in enumerate(JOINT_NAMES):
            out[f"{joint}_human_rmse_deg"] = float(self.human_rmse_deg[i, k])
            out[f"{joint}_exo_rmse_deg"] = float(self.exo_rmse_deg[i, k])
            out[f"{joint}_torque_rms_nm"] = float(self.torque_rms_nm[i, k])
        return out


def substeps_for(plant: CoupledPlant, settings: CoupledSettings) -> tuple[int, float]:
    """(RK4 steps per control period, max_rate 1/s) for ``plant`` under ``settings``."""
    rate = plant.max_rate()
    period = 1.0 / settings.control_rate_hz
    if settings.substeps is not None:
        return settings.substeps, rate
    return max(1, math.ceil(period * rate / settings.step_ratio - 1e-9)), rate


def simulate_coupled(plant: CoupledPlant, law, reference: ReferenceFn, qa0, qda0, duration: float,
                     settings: CoupledSettings = CoupledSettings(), q_human0=None,
                     qd_human0=None) -> CoupledResult:
    """Integrate N rows of the closed loop on the coupled plant from t = 0.

    Parameters
    ----------
    plant : CoupledPlant
    law : ControlLaw or callable
        A registered :class:`exo_control.laws.ControlLaw` (its own model: the paper's rigid
        model), whose state advances once per control update (sampled mode, dt = the control
        period, :mod:`exo_control.laws.base`), or any ``law(q, qd, q_d, qd_d, qdd_d) -> tau`` on
        (N, 6) arrays, called as given. It sees the exoskeleton's encoders.
    reference : callable
        t -> (q_d, qd_d, qdd_d), each (6,) or (N, 6).
    qa0, qda0 : array_like, (N, 6)
        Initial encoder angles and rates.
    duration : float
        Samples at t_k = k output_dt for 0 <= t_k < duration (one gait cycle: its period).
    settings : CoupledSettings
    q_human0, qd_human0 : array_like (N, 6), optional
        Initial human joint state; default: :meth:`CoupledPlant.settle_human` of ``qa0`` and the
        encoder rates.

    Returns
    -------
    CoupledResult
    """
    if not isinstance(plant, CoupledPlant):
        raise ParameterError(f"plant: expected a CoupledPlant, got {type(plant).__name__}")
    if not isinstance(settings, CoupledSettings):
        raise ParameterError(f"settings: expected a CoupledSettings, got {type(settings).__name__}")
    qa = np.array(qa0, dtype=float)
    if qa.ndim != 2 or qa.shape[1] != 6 or not np.isfinite(qa).all():
        raise ShapeError(f"qa0: expected finite values of shape (N, 6), got shape {qa.shape}")
    n = qa.shape[0]
    qda = np.array(joint_rows(qda0, n, "qda0"))
    if isinstance(duration, bool) or not isinstance(duration, (int, float)) or not (math.isfinite(duration) and duration > 0):
        raise ParameterError(f"duration: expected a finite number of seconds > 0, got {duration!r}")
    qh = plant.settle_human(qa) if q_human0 is None else np.array(joint_rows(q_human0, n, "q_human0"))
    qdh = qda.copy() if qd_human0 is None else np.array(joint_rows(qd_human0, n, "qd_human0"))
    x = plant.pack_state(qh, qa, qdh, qda)
    sub, rate = substeps_for(plant, settings)
    period = 1.0 / settings.control_rate_hz
    h = period / sub
    per_out = int(round(settings.output_dt * settings.control_rate_hz))
    k_samples = max(1, math.ceil(duration / settings.output_dt - 1e-9))
    t_out = np.arange(k_samples) * settings.output_dt
    keys = ("q_exo", "qd_exo", "q_human", "qd_human", "tau", "q_d", "qd_d")
    out = {k: np.full((n, k_samples, 6), np.nan) for k in keys}
    cuff = np.full((n, k_samples, 6, 2), np.nan)
    sq = np.zeros((n, 6, 2))
    peak = np.zeros((n, 6, 2))
    periods = 0
    alive = np.ones(n, dtype=bool)
    diverged_at = np.full(n, np.nan)

    def ref(t):
        q_d, qd_d, qdd_d = reference(t)
        return joint_rows(q_d, n, "q_d"), joint_rows(qd_d, n, "qd_d"), joint_rows(qdd_d, n, "qdd_d")

    registered = isinstance(law, ControlLaw)
    if settings.engine == "compiled" and registered:  # the whole loop in one compiled kernel
        return _simulate_kernel(plant, law, reference, x, n, sub, h, rate, per_out, k_samples, t_out, settings)

    def f(t, x, tau):
        acc = plant.accelerations(x, tau, t)
        return np.concatenate([x[:, 12:], acc], axis=1)

    law_state = law.initial_state(n) if registered else None

    def command(t, q, qd, q_d, qd_d, qdd_d):
        """The law at the update t; a registered law's state advances once per update."""
        nonlocal law_state
        if not registered:
            return law(q, qd, q_d, qd_d, qdd_d)
        res = law.torque(law_state, t, q, qd, q_d, qd_d, qdd_d, dt=period, parts=False)
        law_state = res.state
        return res.tau

    fast = None
    if settings.engine == "compiled":  # a plain callable: the law from Python, each period compiled
        from .compiled import CompiledCoupled

        fast = CompiledCoupled(plant)
    forces_of = plant.cuff_forces if fast is None else fast.cuff_forces
    step = 0
    t = 0.0
    with np.errstate(over="ignore", invalid="ignore"):
        for k in range(k_samples):
            if not alive.any():  # every row diverged: the rest of the record stays NaN
                break
            for c in range(per_out):
                q_d, qd_d, qdd_d = ref(t)
                tau = np.where(alive[:, None], command(t, x[:, 6:12], x[:, 18:24], q_d, qd_d, qdd_d), 0.0)
                forces = forces_of(x)
                live = alive[:, None, None]
                sq += np.where(live, forces ** 2, 0.0)
                peak = np.where(live, np.maximum(peak, np.abs(forces)), peak)
                periods += 1
                if c == 0:
                    for key, val in (("q_exo", x[:, 6:12]), ("qd_exo", x[:, 18:24]), ("q_human", x[:, 0:6]),
                                     ("qd_human", x[:, 12:18]), ("tau", tau), ("q_d", q_d), ("qd_d", qd_d)):
                        out[key][alive, k] = val[alive]
                    cuff[alive, k] = forces[alive]
                    if k == k_samples - 1:
                        break
                x_start = x
                if fast is not None:  # the same sub steps, compiled
                    x = fast.period(x, tau, step, h, sub, alive)
                    step += sub
                    t = step * h
                for _ in range(sub if fast is None else 0):
                    k1 = f(t, x, tau)
                    k2 = f(t + 0.5 * h, x + 0.5 * h * k1, tau)
                    k3 = f(t + 0.5 * h, x + 0.5 * h * k2, tau)
                    k4 = f(t + h, x + h * k3, tau)
                    x_new = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
                    step += 1
                    t = step * h
                    x_new[~alive] = x[~alive]
                    x = x_new
                q_d_now = ref(t)[0]
                bad = alive & ~(np.isfinite(x).all(axis=1)
                                & (np.abs(q_d_now - x[:, 6:12]).max(axis=1) <= settings.divergence_error_rad)
                                & (np.abs(q_d_now - x[:, 0:6]).max(axis=1) <= settings.divergence_error_rad)
                                & (np.abs(x[:, 12:]).max(axis=1) <= settings.divergence_rate_rad_s))
                if bad.any():  # frozen at the last good state (the law never sees a non-finite one)
                    alive[bad] = False
                    diverged_at[bad] = t
                    x = x.copy()
                    x[bad] = x_start[bad]
    rms = np.sqrt(sq / max(periods, 1))
    rms[~alive] = np.nan
    peak[~alive] = np.nan
    return CoupledResult(t=t_out, cuff_force=cuff, cuff_rms=rms, cuff_peak=peak, diverged=~alive,
                         diverged_at_s=diverged_at,
                         info={"rk4_step_s": h, "substeps": sub, "max_rate_per_s": rate, "rk4_steps": step,
                               "control_periods": periods, "settings": settings}, **out)


def _control_table(reference, times: np.ndarray, n: int):
    """The controller's reference at ``times`` (the control updates): table (T, R, 18) [q_d,
    qd_d, qdd_d] and each row's column (N,) int64; R = 1 when the reference gives one (6,) gait
    for every row, else N (the idea of :func:`exo_sim.fast._reference_table`, for the callable
    :func:`simulate_coupled` takes)."""
    names = ("q_d", "qd_d", "qdd_d")
    shared = all(np.shape(v) == (6,) for v in reference(float(times[0])))
    tab = np.empty((len(times), 1 if shared else n, 18))
    for i, t in enumerate(times):
        for j, v in enumerate(reference(float(t))):
            if shared:
                a = np.asarray(v, dtype=float)
                if a.shape != (6,):
                    raise ShapeError(f"{names[j]}: expected shape (6,) at every time (as at t = 0), got "
                                     f"{a.shape} at t = {float(t):g} s")
                tab[i, 0, 6 * j:6 * j + 6] = a
            else:
                tab[i, :, 6 * j:6 * j + 6] = joint_rows(v, n, names[j])
    index = np.zeros(n, dtype=np.int64) if shared else np.arange(n, dtype=np.int64)
    return tab, index


def _simulate_kernel(plant, law, reference, x, n, sub, h, rate, per_out, k_samples, t_out, settings) -> CoupledResult:
    """:func:`simulate_coupled` with the whole loop compiled (:func:`exo_human.compiled.run_rows`):
    the tables of everything that depends on time only (the controller's reference at each
    control update, the human's own torque at each RK4 stage), then one kernel call over the rows."""
    from .compiled import CompiledCoupled, Law, Outputs, Plan, Tables, run_rows

    fast = CompiledCoupled(plant)
    periods = (k_samples - 1) * per_out
    steps = periods * sub
    ctrl, ctrl_row = _control_table(reference, (np.arange(periods + 1) * sub) * h, n)
    need = fast.need_table(steps, h)
    x0 = np.array(np.broadcast_to(law.initial_state(n), (n, law.state_size)), dtype=float)  # writable
    keys = ("q_exo", "qd_exo", "q_human", "qd_human", "tau", "q_d", "qd_d")
    out = {k: np.full((n, k_samples, 6), np.nan) for k in keys}
    cuff = np.full((n, k_samples, 6, 2), np.nan)
    rms = np.full((n, 6, 2), np.nan)
    peak = np.full((n, 6, 2), np.nan)
    diverged_at = np.full(n, np.nan)
    run_rows(Plan(float(h), int(sub), int(per_out), int(k_samples), 1.0 / settings.control_rate_hz,
                  float(settings.divergence_error_rad), float(settings.divergence_rate_rad_s)),
             fast.P, np.ascontiguousarray(x, dtype=float),
             Law(int(law.code), np.ascontiguousarray(law.params(n)), x0),
             Tables(np.ascontiguousarray(ctrl), ctrl_row, need),
             Outputs(*(out[k] for k in keys), cuff, rms, peak, diverged_at))
    diverged = np.isfinite(diverged_at)
    done = periods + 1
    if diverged.all():  # the numpy loop stops after the sample period in which the last row diverged
        last = int(round(np.max(diverged_at) / h)) // sub      # periods run up to it
        done = min(((last - 1) // per_out + 1) * per_out, periods + 1)
        steps = done * sub
    return CoupledResult(t=t_out, cuff_force=cuff, cuff_rms=rms, cuff_peak=peak, diverged=diverged,
                         diverged_at_s=diverged_at,
                         info={"rk4_step_s": h, "substeps": sub, "max_rate_per_s": rate, "rk4_steps": steps,
                               "control_periods": done, "settings": settings}, **out)


def interaction_metrics(result: CoupledResult) -> InteractionMetrics:
    """The interaction metrics (:class:`InteractionMetrics`) of every row of ``result``."""
    def rmse(q):
        e = model_rate_to_clinical_deg(result.q_d - q)
        return np.sqrt(np.mean(e ** 2, axis=1))

    human, exo = rmse(result.q_human), rmse(result.q_exo)
    torque = np.sqrt(np.mean(result.tau ** 2, axis=1))
    bad = result.diverged
    for a in (human, exo, torque):
        a[bad] = np.nan
    return InteractionMetrics(
        cuff_names=CUFF_NAMES,
        normal_rms_n=result.cuff_rms[..., 1], normal_peak_n=result.cuff_peak[..., 1],
        tangential_rms_n=result.cuff_rms[..., 0], tangential_peak_n=result.cuff_peak[..., 0],
        human_rmse_deg=human, exo_rmse_deg=exo, human_rmse_mean_deg=human.mean(axis=1),
        exo_rmse_mean_deg=exo.mean(axis=1), torque_rms_nm=torque, torque_rms_mean_nm=torque.mean(axis=1),
        diverged=bad.copy())


@dataclass(frozen=True)
class TrialOutcome:
    """One closed-loop run of N trials: the trajectories and their metrics."""

    result: CoupledResult
    metrics: InteractionMetrics


def run_trials(plant: CoupledPlant, law, reference, offsets_deg, *, duration: float | None = None,
               settings: CoupledSettings = CoupledSettings()) -> TrialOutcome:
    """Run N closed-loop trials (one gait cycle each) on the coupled plant.

    The protocol of the paper (spec section 6): the exoskeleton starts at the reference plus an
    offset per joint, at the reference's rates; the human starts where the cuffs are least
    loaded (:meth:`CoupledPlant.settle_human`) at the same rates.

    Parameters
    ----------
    plant : CoupledPlant
    law : callable
        The controller (:func:`exo_control.laws.make_law` on the paper's rigid model).
    reference : GaitReference or callable
        An object with ``evaluate(t) -> (q, qd, qdd)`` and ``period`` (s), or a callable
        t -> (q, qd, qdd) (then ``duration`` is required).
    offsets_deg : array_like, (N, 6)
        Initial offsets q_e(0) - q_d(0), clinical degrees (e.g.
        :func:`exo_study.protocol.initial_offsets_deg`).
    duration : float, optional
        s; default the reference's period (one cycle).
    settings : CoupledSettings

    Returns
    -------
    TrialOutcome
        ``result`` (:class:`CoupledResult`) and ``metrics`` (:class:`InteractionMetrics`).
    """
    fn = reference.evaluate if hasattr(reference, "evaluate") else reference
    if not callable(fn):
        raise ParameterError(f"reference: expected a GaitReference or a callable t -> (q, qd, qdd), got "
                             f"{type(reference).__name__}")
    if duration is None:
        if not hasattr(reference, "period"):
            raise ParameterError("duration: expected seconds (the reference has no period), got None")
        duration = float(reference.period)
    off = np.asarray(offsets_deg, dtype=float)
    if off.ndim == 1:
        off = off[None]
    if off.ndim != 2 or off.shape[1] != 6 or not np.isfinite(off).all():
        raise ShapeError(f"offsets_deg: expected finite values of shape (N, 6), got shape {off.shape}")
    q0, qd0, _ = fn(0.0)
    qa0 = np.asarray(q0, float) + clinical_rate_to_model(off)
    qda0 = np.broadcast_to(np.asarray(qd0, float), qa0.shape)
    result = simulate_coupled(plant, law, fn, qa0, qda0, duration, settings)
    return TrialOutcome(result, interaction_metrics(result))
