"""The coupled plant (human + exoskeleton joined by cuffs, :mod:`exo_human`) stepped by the node.

:class:`CoupledSteppedPlant` has the interface :class:`exo_sim.stepping.Stepper` drives
(:class:`exo_sim.plant.SteppedPlant`'s: ``k``, ``t``, ``t_ns``, ``period_ns``, ``qda``,
``advance(tau)``, ``joint_state()``, ``diverged_at_s``, ``engine``), so the stepping protocol
does not know which plant it steps; :func:`make_plant` builds the one ``plant_model`` names.

The integration is the offline coupled trial's (:func:`exo_human.trial.simulate_coupled`),
operation for operation: the torque received for the state at t_k is held over the control
period while ``sub`` classical RK4 steps of h = period / sub advance x = [q_h, q_e, qd_h, qd_e]
(sub from ``step_ratio`` and :meth:`exo_human.CoupledPlant.max_rate`,
:func:`exo_human.trial.substeps_for`), time t = (number of RK4 steps) x h as there; the initial
state is the trial's: encoders at q_d(0) + offsets, rates qd_d(0), the human settled where the
cuffs are least loaded (:meth:`~exo_human.CoupledPlant.settle_human`) at the same rates;
divergence is checked after every period with the trial's thresholds (either chain's error
beyond pi rad against the desired position, a rate beyond 200 rad/s, a non-finite state). So a
lock-step graph run and the offline trial give the same states to rounding.

What the controller measures is the exoskeleton's encoders (``joint_state``, the meaning of
``/joint_states`` unchanged); the human's joints and the cuff loads are extra outputs
(:meth:`human_joint_state`, :meth:`cuff_loads`) that the node publishes on their own topics
(:mod:`exo_sim.human_topics`).

``engine``: ``compiled`` (:mod:`exo_human.compiled`, the same arithmetic in numba, whole periods
per call; tested against numpy) or ``numpy`` (the reference path). Limits (refused at start, one
line each): the pelvis is held (the coupled trial holds it) and the actuator is the paper's ideal
one (no torque bandwidth, no armature).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from exo_dynamics.errors import ParameterError
from exo_dynamics.joints import COORDINATE_NAMES, JOINT_NAMES, TRUNK_UPRIGHT, clinical_rate_to_model

from .plant import held_torque


#: The plant models the node can step (``plant_model``).
PLANT_MODELS = ("rigid", "coupled")


class CuffLoads(NamedTuple):
    """The cuffs' loads on the wearer at one state (order :data:`exo_human.CUFF_NAMES`).

    Attributes
    ----------
    force : ndarray (6, 2)
        Force of each cuff on the human [tangential, normal], N, in the human segment's frame
        (tangential along the segment distally, normal = tangential rotated +90 deg in the
        sagittal plane).
    moment : ndarray (6,)
        The cuff model's moment on the human segment about the attachment point, N m
        (-(f_t d_n - f_n d_t), :mod:`exo_human.coupled`; zero when k_t = k_n and the dampers idle).
    """

    force: np.ndarray
    moment: np.ndarray


class CoupledSteppedPlant:
    """The coupled legs of one subject under a held exoskeleton torque, stepped by the node.

    Parameters
    ----------
    plant : exo_human.CoupledPlant
        The plant (its ``reference`` is the gait the human's own effort follows).
    reference : GaitReference or StreamedDesired
        ``evaluate(t) -> (q_d, qd_d, ...)``: the desired positions the divergence check compares
        with, and (unless ``initial`` is given) the initial desired state.
    control_rate_hz : float
    offsets_deg : array_like (6,)
        Initial encoder offsets from q_d(0), clinical degrees.
    initial : (q_d0, qd_d0), optional
        The desired state at t = 0 (rad, rad/s, (6,) each); default ``reference.evaluate(0.0)``.
    step_ratio : float
        h x max_rate of the RK4 steps (:class:`exo_human.CoupledSettings`).
    engine : {"numpy", "compiled"}
    """

    def __init__(self, plant, reference, control_rate_hz: float = 1000.0, offsets_deg=np.zeros(6),
                 initial=None, step_ratio: float | None = None, engine: str = "numpy"):
        from exo_human import CoupledPlant, CoupledSettings
        from exo_human.trial import substeps_for

        if not isinstance(plant, CoupledPlant):
            raise ParameterError(f"plant: expected an exo_human.CoupledPlant, got {type(plant).__name__}")
        self.coupled = plant
        kw = {} if step_ratio is None else {"step_ratio": step_ratio}
        self.settings = CoupledSettings(control_rate_hz=control_rate_hz, output_dt=1.0 / control_rate_hz, **kw)
        self.sub, self.max_rate = substeps_for(plant, self.settings)
        period_ns = 1e9 / control_rate_hz
        if abs(period_ns - round(period_ns)) > 1e-6:
            raise ParameterError(f"control_rate_hz: expected a rate whose period is a whole number of "
                                 f"nanoseconds, got {control_rate_hz}")
        self.period_ns = int(round(period_ns))
        self.h = (1.0 / control_rate_hz) / self.sub
        self.reference = reference
        q0, qd0 = reference.evaluate(0.0)[:2] if initial is None else initial
        qa = (np.asarray(q0, dtype=float) + clinical_rate_to_model(np.asarray(offsets_deg, dtype=float)))[None]
        qda = np.array(qd0, dtype=float)[None]
        qh = plant.settle_human(qa)
        self.x = plant.pack_state(qh, qa, qda.copy(), qda)      # (1, 24)
        self.k = 0
        self.steps = 0                 # RK4 steps done: t = steps * h, as the offline trial keeps it
        self.tau = np.zeros(6)
        self.diverged = False
        self.diverged_at_s: float | None = None
        if engine not in ("numpy", "compiled"):
            raise ParameterError(f"engine: expected 'numpy' or 'compiled', got {engine!r}")
        self.engine = engine
        self._fast = None
        if engine == "compiled":
            from exo_human.compiled import CompiledCoupled

            self._fast = CompiledCoupled(plant)
        self._alive = np.ones(1, dtype=bool)

    # the Stepper's view ------------------------------------------------------------
    @property
    def t_ns(self) -> int:
        return self.k * self.period_ns

    @property
    def t(self) -> float:
        return self.k * self.period_ns * 1e-9

    @property
    def qa(self) -> np.ndarray:
        """Encoder angles, rad (6,)."""
        return self.x[0, 6:12].copy()

    @property
    def qda(self) -> np.ndarray:
        """Encoder rates, rad/s (6,) (the safe torque's damping acts on them)."""
        return self.x[0, 18:24].copy()

    def _f(self, t: float, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        acc = self.coupled.accelerations(x, tau, t)
        return np.concatenate([x[:, 12:], acc], axis=1)

    def advance(self, tau) -> bool:
        """Hold ``tau`` (6,) on the exoskeleton's joints for one control period. False once diverged."""
        tau = held_torque(tau)
        if self.diverged:
            return False
        self.tau = tau
        tau_rows = tau[None]
        x, h = self.x, self.h
        t = self.steps * h
        with np.errstate(over="ignore", invalid="ignore"):
            if self._fast is not None:
                x = self._fast.period(x, tau_rows, self.steps, h, self.sub, self._alive)
                self.steps += self.sub
                t = self.steps * h
            for _ in range(self.sub if self._fast is None else 0):
                k1 = self._f(t, x, tau_rows)
                k2 = self._f(t + 0.5 * h, x + 0.5 * h * k1, tau_rows)
                k3 = self._f(t + 0.5 * h, x + 0.5 * h * k2, tau_rows)
                k4 = self._f(t + h, x + h * k3, tau_rows)
                x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
                self.steps += 1
                t = self.steps * h
            q_d = np.asarray(self.reference.evaluate(t)[0], dtype=float)
            s = self.settings
            ok = (np.isfinite(x).all()
                  and np.abs(q_d - x[0, 6:12]).max() <= s.divergence_error_rad
                  and np.abs(q_d - x[0, 0:6]).max() <= s.divergence_error_rad
                  and np.abs(x[0, 12:]).max() <= s.divergence_rate_rad_s)
        if not ok:  # the last good state stays (as the offline trial freezes the row)
            self.diverged = True
            self.diverged_at_s = t
            return False
        self.x = x
        self.k += 1
        return True

    def joint_state(self) -> tuple[tuple[str, ...], list, list, list]:
        """(names, position, velocity, effort) of all nine coordinates, the exoskeleton's encoders
        (what the controller measures; effort: the torque held over the period that ended now)."""
        pos = [TRUNK_UPRIGHT, *self.x[0, 6:12].tolist(), 0.0, 0.0]
        vel = [0.0, *self.x[0, 18:24].tolist(), 0.0, 0.0]
        eff = [0.0, *self.tau.tolist(), 0.0, 0.0]
        return COORDINATE_NAMES, pos, vel, eff

    # the extra outputs ------------------------------------------------------------
    def human_joint_state(self) -> tuple[tuple[str, ...], np.ndarray, np.ndarray, np.ndarray]:
        """(names, position rad, velocity rad/s, effort N m) of the human's six joints (model
        angles, :data:`exo_dynamics.JOINT_NAMES`); effort = the torques at the human's own joints
        (passive elastic moments, joint damping and its own effort) at this state."""
        tau_h = self.coupled.human_joint_torques(self.x, self.steps * self.h)[0]
        return JOINT_NAMES, self.x[0, 0:6].copy(), self.x[0, 12:18].copy(), tau_h

    def cuff_loads(self) -> CuffLoads:
        """The cuffs' loads on the wearer at this state (:class:`CuffLoads`)."""
        f = self.coupled.cuff_forces(self.x)[0]
        d = self.coupled.cuff_deformation(self.x)[0]
        moment = -(f[:, 0] * d[:, 1] - f[:, 1] * d[:, 0])
        return CuffLoads(f, moment)


def warm_up_coupled(plant) -> None:
    """Load (or compile) the coupled plant's compiled kernels now (before the node's topics exist)."""
    from exo_human.compiled import CompiledCoupled

    fast = CompiledCoupled(plant)
    x = np.zeros((1, 24))
    fast.cuff_forces(x)
    fast.period(x, np.zeros((1, 6)), 0, 1e-3, 1, np.ones(1, dtype=bool))


def check_coupled_options(pelvis: str, actuator, engine: str) -> None:
    """Refuse what the coupled plant does not model (one line, the parameter named)."""
    if pelvis != "held":
        raise ParameterError(f"pelvis: expected 'held' with plant_model coupled (the coupled plant holds the "
                             f"pelvis), got {pelvis!r}")
    if actuator is not None and (actuator.filtered or any(actuator.armature_kg_m2)):
        raise ParameterError(f"torque_bandwidth_hz / armature_kg_m2: expected the ideal actuator (0, zeros) with "
                             f"plant_model coupled, got {actuator.label}")


def coupled_plant_of(model, human_file: str, reference):
    """The :class:`exo_human.CoupledPlant` of ``model``'s subject with the parameters of
    ``human_file`` ("" = the packaged ``config/human.yaml``); ``reference`` (t -> (q, qd, qdd)) is
    the gait the human's own effort follows."""
    from exo_human import CoupledPlant, HumanParams

    params = HumanParams.load(human_file or None)
    return CoupledPlant(model.subject, params, reference=reference)


def make_plant(plant_model: str, *, model, desired, rate: float, max_dt: float, offsets, pelvis: str,
               initial=None, actuator=None, engine: str = "numpy", coupled=None, step_ratio: float | None = None):
    """The plant ``plant_model`` names: :class:`exo_sim.plant.SteppedPlant` (``rigid``) or
    :class:`CoupledSteppedPlant` (``coupled``, built on ``coupled``, an exo_human.CoupledPlant)."""
    if plant_model == "rigid":
        from .plant import SteppedPlant

        return SteppedPlant(model, desired, rate, max_dt, offsets, pelvis, initial=initial, actuator=actuator,
                            engine=engine)
    if plant_model == "coupled":
        check_coupled_options(pelvis, actuator, engine)
        return CoupledSteppedPlant(coupled, desired, rate, offsets, initial=initial, step_ratio=step_ratio,
                                   engine=engine)
    raise ParameterError(f"plant_model: expected one of {PLANT_MODELS}, got {plant_model!r}")
