"""One subject's legs advanced one control period at a time: the plant node's numerical core.

The same integration as the offline sampled mode (:func:`exo_sim.simulate.simulate`): the
torque received for the state at t_k is held over [t_k, t_k + 1/rate) while RK4 sub-steps of at
most ``max_plant_dt`` advance the legs; the passive coordinates are held or prescribed; the
initial state is q_a(0) = q_d(0) + offsets, qd_a(0) = qd_d(0); divergence is detected with the
same thresholds. Time is kept in integer nanoseconds (t_k = k * period exactly), so stamps of a
lock-step run are exact and align with the 100 Hz desired samples.

The actuator (``actuator``, an :class:`exo_sim.disturbances.Disturbances` holding only its
plant-side fields) is the offline runner's too: the motor armature on the legs' mass matrix, and a
first-order torque lag advanced per RK4 sub-step with the same exact discretisation
(:func:`exo_sim.disturbances.filter_weights`). Delay and sensor noise are the controller's.
"""

from __future__ import annotations

import numpy as np

from exo_control.desired import SampleNotAvailable
from exo_dynamics import ExoModel
from exo_dynamics.errors import ParameterError, ShapeError
from exo_dynamics.joints import COORDINATE_NAMES, TRUNK_UPRIGHT, clinical_rate_to_model

from . import conventions
from .conventions import EffortConvention
from .disturbances import Disturbances, filter_weights, lag_advance, lag_mean
from .simulate import SimSettings, out_of_bounds, rk4_step

#: How the plant's JointState effort relates to its stamp (stored in bags by its value; exo-analyze
#: reads it): the torque held over the control period that ended at the stamp.
EFFORT_CONVENTION = EffortConvention.HELD_ENDING_AT_STAMP


def initial_offsets_deg(seed: int, explicit=None) -> np.ndarray:
    """Offsets of one trial, clinical deg (6,): ``explicit`` if given, else trial 0 of condition 0
    of the offline runner with the same seed (:func:`exo_sim.conventions.initial_offsets_deg`), so
    node-graph runs and offline runs start from the same state."""
    return conventions.initial_offsets_deg(int(seed), 0, 1, explicit)[0]


class StreamedDesired:
    """The desired trajectory as the plant node has it: the samples received on the stream
    (:class:`exo_control.desired.StreamBuffer`), interpolated (Hermite) where the sample after t
    is there and the newest sample held where it is not yet; the pelvis motion from an analytic
    reference. Only the divergence check reads it (an error beyond pi rad), so which of the two
    a sub-step sees never changes a run that does not diverge.

    Parameters
    ----------
    buffer : StreamBuffer
    pelvis_reference : GaitReference, optional
        Needed with ``pelvis="prescribed"``.
    """

    def __init__(self, buffer, pelvis_reference=None):
        self.buffer = buffer
        self.pelvis_reference = pelvis_reference

    def evaluate(self, t: float):
        ns = self.buffer.base_ns + int(round(t * 1e9))
        try:
            return self.buffer.evaluate(ns)
        except SampleNotAvailable:
            return self.buffer.hold()

    def pelvis_acceleration(self, t: float):
        return self.pelvis_reference.pelvis_acceleration(t)

    def pelvis_y(self, t: float):
        return self.pelvis_reference.pelvis_y(t)


def held_torque(tau) -> np.ndarray:
    """``tau`` as the (6,) float array a stepped plant holds for one control period (the rigid
    :class:`SteppedPlant` and :class:`exo_sim.coupled_plant.CoupledSteppedPlant` check it alike).

    Raises
    ------
    ShapeError
        If ``tau`` is not 6 torques.
    """
    tau = np.ascontiguousarray(tau, dtype=float)
    if tau.shape != (6,):
        raise ShapeError(f"tau: expected 6 torques, got shape {tau.shape}")
    return tau


class SteppedPlant:
    """The legs of one model under a held torque, stepped by the node.

    Parameters
    ----------
    model : ExoModel
    reference : GaitReference or StreamedDesired
        ``evaluate(t) -> (q_d, qd_d, qdd_d)``: the desired positions the divergence check compares
        with, and (unless ``initial`` is given) the initial state; with ``pelvis="prescribed"``,
        ``pelvis_acceleration(t)`` and ``pelvis_y(t)``, the pelvis motion.
    control_rate_hz, max_plant_dt : float
    offsets_deg : array_like (6,)
        Initial offsets, clinical degrees.
    pelvis : {"held", "prescribed"}
    initial : (q_d0, qd_d0), optional
        The desired state at t = 0 (rad, rad/s, (6,) each; the node: the stream's first sample);
        default ``reference.evaluate(0.0)``.
    actuator : Disturbances, optional
        The drive: ``torque_bandwidth_hz`` (first-order lag of the applied torque behind the
        command, Hz) and ``armature_kg_m2`` (6,); its delay and noise must be zero (they are the
        controller's). Default: the ideal actuator of the paper.

    With a torque bandwidth the applied torque moves towards the held command within the period,
    and a state's effort is the mean applied torque over the period that ended (the offline
    runner records the mean over the period's first RK4 sub-step: the same number when the period
    is one sub-step, as at 1 kHz with the default ``max_plant_dt``).
    engine : {"numpy", "compiled"}
        ``numpy`` (the reference path: :func:`exo_sim.simulate.rk4_step` on
        ``LegDynamics.forward_one``) or ``compiled`` (:func:`exo_sim._kernel.held_rk4_step`, the
        same arithmetic in numba, a tenth of the time per period; tested against numpy to 1e-12).
        The compiled step holds the pelvis: with ``pelvis="prescribed"`` the numpy path runs.
        The first compiled plant in a process loads (or, the first time after an edit of the
        kernel, compiles: seconds) the kernel: :func:`warm_up` does it ahead of time.
    """

    def __init__(self, model: ExoModel, reference, control_rate_hz: float = 1000.0,
                 max_plant_dt: float = 1e-3, offsets_deg=np.zeros(6), pelvis: str = "held", initial=None,
                 actuator: Disturbances | None = None, engine: str = "numpy"):
        if pelvis not in ("held", "prescribed"):
            raise ParameterError(f"pelvis: expected 'held' or 'prescribed', got {pelvis!r}")
        self.actuator = Disturbances() if actuator is None else actuator
        if self.actuator.delay_periods or self.actuator.noisy or self.actuator.velocity_estimate:
            raise ParameterError(f"actuator: expected only a torque bandwidth and an armature (delay, "
                                 f"sensor noise and velocity estimate are the controller's), got {self.actuator.label}")
        self.settings = SimSettings("sampled", control_rate_hz, max_plant_dt=max_plant_dt)
        self.h, self.sub, _ = self.settings.steps()
        period_ns = 1e9 / control_rate_hz
        if abs(period_ns - round(period_ns)) > 1e-6:
            raise ParameterError(f"control_rate_hz: expected a rate whose period is a whole number of "
                                 f"nanoseconds, got {control_rate_hz}")
        self.period_ns = int(round(period_ns))
        self.model = model
        self.dynamics = self.actuator.plant(model.leg_dynamics())
        self.lag = filter_weights(self.actuator, self.h) if self.actuator.filtered else None
        self.y = np.zeros(6)           # the actuator's applied torque (with a bandwidth), N m
        self.reference = reference
        self.pelvis = pelvis
        q0, qd0 = reference.evaluate(0.0)[:2] if initial is None else initial
        self.qa = q0 + clinical_rate_to_model(np.asarray(offsets_deg, dtype=float))
        self.qda = np.array(qd0, dtype=float)
        self.k = 0                     # control periods done; t = k * period
        self.tau = np.zeros(6)         # the torque held over the last period (the state's effort)
        self.diverged = False
        self.diverged_at_s: float | None = None
        if engine not in ("numpy", "compiled"):
            raise ParameterError(f"engine: expected 'numpy' or 'compiled', got {engine!r}")
        self._compiled = _compiled_step(self.dynamics) if engine == "compiled" and pelvis == "held" else None
        self.engine = "compiled" if self._compiled is not None else "numpy"  # what integrates
        self._bounds = np.array([self.settings.divergence_error_rad, self.settings.divergence_rate_rad_s])

    @property
    def t_ns(self) -> int:
        return self.k * self.period_ns

    @property
    def t(self) -> float:
        return self.k * self.period_ns * 1e-9

    def pelvis_acc(self, t: float):
        return None if self.pelvis == "held" else self.reference.pelvis_acceleration(t)

    def pelvis_position(self, t: float) -> tuple[float, float]:
        """(y0, y0d) of the prescribed pelvis (0, 0 when held)."""
        motion = self.reference.pelvis_y(t) if self.pelvis == "prescribed" else None
        return (0.0, 0.0) if motion is None else (float(motion[0]), float(motion[1]))

    def advance(self, tau) -> bool:
        """Hold ``tau`` (6,) for one control period. Returns False once the legs diverged."""
        tau = held_torque(tau)
        if self.diverged:
            return False
        self.tau = tau
        sub_tau = tau
        if self._compiled is None:  # the numpy path's right-hand side (the compiled one has its own)
            def accel(q, v, torque, p):
                return self.dynamics.forward_one(q, v, torque, p)

            def tau_of(ts, q, v):
                return sub_tau, self.pelvis_acc(ts)

        t0 = self.t
        q, v = self.qa, self.qda
        applied = np.zeros(6) if self.lag is not None else None
        for i in range(self.sub):  # checked after every sub-step, as the offline runner does
            if self.lag is not None:  # the sub-step's mean torque, then the lag's state at its end
                f_e, f_m = self.lag
                sub_tau = np.empty(6)
                lag_mean(tau, self.y, f_m, sub_tau)
                lag_advance(tau, self.y, f_e)
                applied += sub_tau
            if self._compiled is not None:
                q, v, out = self._sub_step_compiled(q, v, sub_tau, t0 + (i + 1) * self.h)
            else:
                q, v = rk4_step(accel, t0 + i * self.h, q, v, self.h, tau_of)
                out = out_of_bounds(self.reference.evaluate(t0 + (i + 1) * self.h)[0], q, v, self.settings)
            if out:
                self.diverged = True
                self.diverged_at_s = t0 + (i + 1) * self.h
                return False
            self.qa, self.qda = q, v
        if self.lag is not None:
            self.tau = applied / self.sub
        self.k += 1
        return True

    def _sub_step_compiled(self, q, v, tau: np.ndarray, t_end: float):
        """One RK4 sub-step by the compiled kernel: (q, v, out of bounds at t_end)."""
        step, P, arm = self._compiled
        q_d = np.ascontiguousarray(self.reference.evaluate(t_end)[0], dtype=float)
        qn, vn = np.empty(6), np.empty(6)
        out = step(P, arm, q, v, tau, self.h, q_d, self._bounds, qn, vn)
        return qn, vn, out

    def joint_state(self) -> tuple[tuple[str, ...], list, list, list]:
        """(names, position, velocity, effort) of all nine coordinates at the current time.

        The effort of the leg joints is the torque held over the period that ended now; the
        passive coordinates get none (0).
        """
        y, yd = self.pelvis_position(self.t)
        pos = [TRUNK_UPRIGHT, *self.qa.tolist(), 0.0, y]
        vel = [0.0, *self.qda.tolist(), 0.0, yd]
        eff = [0.0, *self.tau.tolist(), 0.0, 0.0]
        return COORDINATE_NAMES, pos, vel, eff


def _compiled_step(dynamics) -> tuple:
    """(kernel step, parameter row (19,), armature (6,)) of one plant's legs."""
    from exo_dynamics.compiled import param_rows

    from ._kernel import held_rk4_step

    arm = np.array(np.broadcast_to(dynamics.armature_rows(1), (1, 6))[0], dtype=float)
    return held_rk4_step, param_rows(dynamics, 1)[0].copy(), arm


def warm_up() -> None:
    """Load (or compile) the plant's compiled step now, not at the first period: a node calls it
    before it announces itself, so that a compile never looks like a stall."""
    from exo_dynamics import ExoModel as _Model

    step, P, arm = _compiled_step(_Model.from_subject("M01").leg_dynamics())
    z = np.zeros(6)
    step(P, arm, z, z, z, 1e-3, z, np.ones(2), np.empty(6), np.empty(6))
