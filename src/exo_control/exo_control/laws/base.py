"""The one definition of a control law: a compiled ``torque`` function over flat float64 vectors
and the Python class that packs its parameters, carries its state and checks its inputs.

A law is a discrete-time system in the shape of python-control's ``NonlinearIOSystem(updfcn,
outfcn)`` and of Drake's ``LeafSystem`` (declared parameters and discrete state): its parameters
``p`` (fixed for a run), its state ``x`` (what it carries from one control update to the next:
an adaptive law's parameter estimate, a filter, an observer; empty for the paper's three laws),
and one calculation that gives both the output and the next state::

    torque(p, x, t, dt, u, parts, out, xn) -> None        (numba njit, one state)

=========  ==========  ==========================================================================
argument   shape       meaning
=========  ==========  ==========================================================================
``p``      (P,)        parameters, layout :data:`P_MODEL`, :data:`P_KP`, :data:`P_KD`, :data:`P_LIM`
                       (the controller's model row, gains, torque limit), then the law's own from
                       :data:`P_LAW` (e.g. PD+G's gravity sign)
``x``      (S,)        the law's state at this update (read only)
``t``      scalar      time of the update, s
``dt``     scalar      time to the next update, s: the control period (sampled mode) or the RK4
                       step (continuous mode); what a stateful law integrates its state over
``u``      (32,)       inputs, layout :data:`U_Q` measured q, :data:`U_QD` measured qd,
                       :data:`U_QDES`, :data:`U_QDDES`, :data:`U_QDDDES` desired q, qd, qdd
                       (rad, rad/s, rad/s^2), :data:`U_PELVIS` the prescribed pelvis acceleration
                       (x0dd, y0dd) m/s^2 (0, 0 when held)
``parts``  bool        also compute the feed-forward / feedback split
``out``    (4, 6)      written: row :data:`OUT_TAU` the torque (N m, saturated), and if ``parts``
                       :data:`OUT_FF` feed-forward, :data:`OUT_FB` feedback; row :data:`OUT_SCRATCH`
                       is work space the law may overwrite
``xn``     (S,)        written: the law's next state
=========  ==========  ==========================================================================

How the state advances (every caller does the same: the offline numpy path, the compiled engine,
the controller node):

- **sampled mode**: once per control update. The state returned by update u is the state of update
  u + 1 (``dt`` = the control period), whether or not the command is delayed.
- **continuous mode**: once per RK4 step of ``dt`` = h. The law is evaluated at the four stages with
  the state of the step's start; the next state of the first stage (the step's start, t) is taken
  after the step (an explicit Euler step of the state: a law with continuous-time dynamics, e.g. an
  adaptive law theta_hat' = Gamma Y^T s, writes ``xn = x + dt * rate``). The evaluations that only
  record a sample (``parts``) do not advance the state.

Feed-forward is the law evaluated with zero tracking error at the measured state, feedback the
rest, each on its own arithmetic path (so feed-forward + feedback = total is a check); with a
torque limit the clipping is counted in the feedback (feedback = saturated total - feed-forward).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, ClassVar, NamedTuple

import numba as nb
import numpy as np

from exo_dynamics.compiled import JIT, PARAM_ROW, param_rows
from exo_dynamics.errors import NonFiniteError, ParameterError, ShapeError
from exo_dynamics.finite import all_finite
from exo_dynamics.legs import LegDynamics
from exo_dynamics.model import as_state

from ..gains import Gains

#: Parameter layout: the controller's model row (19: :func:`exo_dynamics.compiled.param_rows`).
P_MODEL = 0
#: Kp (6,), 1/s^2 ... as :class:`~exo_control.gains.Gains`.
P_KP = PARAM_ROW
#: Kd (6,).
P_KD = P_KP + 6
#: Torque limit (6,), N m, 0 = none.
P_LIM = P_KD + 6
#: First parameter of the law's own (:meth:`ControlLaw.law_params`).
P_LAW = P_LIM + 6

#: Input layout (:data:`U_SIZE` = 32).
U_Q, U_QD, U_QDES, U_QDDES, U_QDDDES, U_PELVIS = 0, 6, 12, 18, 24, 30
U_SIZE = 32
#: Output rows.
OUT_TAU, OUT_FF, OUT_FB, OUT_SCRATCH = 0, 1, 2, 3


# --------------------------------------------------------------------------- shared pieces
@nb.njit(**JIT)
def pd_feedback(p, u, out):
    """Kp e + Kd ed into ``out`` (6,), e = q_d - q, ed = qd_d - qd (the order of operations of
    the numpy reference)."""
    for j in range(6):
        out[j] = (p[P_KP + j] * (u[U_QDES + j] - u[U_Q + j])
                  + p[P_KD + j] * (u[U_QDDES + j] - u[U_QD + j]))


@nb.njit(**JIT)
def saturate(p, tau) -> bool:
    """Clip ``tau`` (6,) to +/- the torque limit where one is set; True if any limit is set."""
    limited = False
    for j in range(6):
        lim = p[P_LIM + j]
        if lim > 0.0:
            limited = True
            tau[j] = min(max(tau[j], -lim), lim)
    return limited


@nb.njit(**JIT)
def saturated_feedback(out):
    """feedback = saturated total - feed-forward (the split under a torque limit)."""
    for j in range(6):
        out[OUT_FB, j] = out[OUT_TAU, j] - out[OUT_FF, j]


# --------------------------------------------------------------------------- Python side
#: What the registry provides to the laws' class (``code_of``, ``torque_rows``): set by
#: :mod:`exo_control.laws.registry` when it is imported (the package imports it), so that this
#: module, which every law imports, imports no law.
_REGISTRY: dict = {}


def use_registry(code_of, torque_rows) -> None:
    """Called by :mod:`exo_control.laws.registry`: the code lookup and the compiled row loop."""
    _REGISTRY.update(code_of=code_of, torque_rows=torque_rows)


class LawParts(NamedTuple):
    """The law split at one state: ``feedforward + feedback = total``, N m, each like the state."""

    total: np.ndarray
    feedforward: np.ndarray
    feedback: np.ndarray


class LawOutput(NamedTuple):
    """One control update of a law (:meth:`ControlLaw.torque`): (6,) or (N, 6) torques, N m,
    and the next state (S,) or (N, S)."""

    tau: np.ndarray
    feedforward: np.ndarray
    feedback: np.ndarray
    state: np.ndarray


@dataclass(frozen=True)
class ControlLaw:
    """A control law: its gains, its model (the controller's, which may differ from the plant's),
    its own parameters, its state, and its compiled ``torque`` (module docstring).

    A subclass (one module per law, :mod:`exo_control.laws.registry`) sets ``name``, ``kernel``
    (the njit ``torque``), ``state_size`` and, if it has any, :meth:`law_params` and
    :meth:`initial_state`.

    Parameters
    ----------
    gains : Gains
    dynamics : LegDynamics
        The controller's model of the legs (per-row parameters allowed).
    """

    gains: Gains
    dynamics: LegDynamics
    name: ClassVar[str] = ""
    #: the njit ``torque(p, x, t, dt, u, parts, out, xn)``
    kernel: ClassVar[Callable | None] = None
    #: S, the length of the law's state
    state_size: ClassVar[int] = 0
    #: whether the law needs the desired acceleration (CT)
    needs_qdd: ClassVar[bool] = False
    _packed: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    # ---- what a law module provides
    def law_params(self) -> np.ndarray:
        """The law's own parameters (from :data:`P_LAW` on), float64 (K,); none by default."""
        return np.zeros(0)

    def initial_state(self, n: int | None = None) -> np.ndarray:
        """The state at t = 0: (S,) for one state (``n`` None) or (n, S) for rows; zeros by
        default."""
        return np.zeros(self.state_size) if n is None else np.zeros((n, self.state_size))

    # ---- derived
    @property
    def code(self) -> int:
        """This law's code in the registry (:data:`exo_control.laws.registry.LAWS`)."""
        return _REGISTRY["code_of"](type(self))

    @property
    def _code(self) -> int:
        hit = self._packed.get("code")
        if hit is None:
            hit = self._packed["code"] = self.code
        return hit

    def params(self, n: int | None = None) -> np.ndarray:
        """The parameter vector (P,) (``n`` None, the first row of the model) or rows (n, P).

        Layout: the module docstring. Memoised per n (a law is immutable)."""
        key = -1 if n is None else int(n)
        hit = self._packed.get(key)
        if hit is None:
            m = max(1, key)
            g = self.gains
            extra = np.asarray(self.law_params(), dtype=float).reshape(-1)
            tail = np.concatenate((g.kp, g.kd, g.torque_limit, extra)).astype(float)
            hit = np.ascontiguousarray(np.concatenate(
                (param_rows(self.dynamics, m), np.broadcast_to(tail, (m, tail.size))), axis=1))
            if n is None:
                hit = np.ascontiguousarray(hit[0])
            self._packed[key] = hit
        return hit

    def _pack(self, q, qd, q_d, qd_d, qdd_d, pelvis_acc) -> np.ndarray:
        """The inputs as rows U (N, 32) (one state: N = 1), validated: shapes (6,) or (N, 6)
        alike, finite (one check over all; the failing field named)."""
        fields = (("q", q, U_Q), ("qd", qd, U_QD), ("q_d", q_d, U_QDES), ("qd_d", qd_d, U_QDDES))
        if qdd_d is None:
            if self.needs_qdd:
                raise ParameterError(f"qdd_d: expected the desired acceleration ({self.name} needs it), got None")
        else:
            fields += (("qdd_d", qdd_d, U_QDDDES),)
        arrays = []
        for name, value, _ in fields:
            try:
                arrays.append(np.asarray(value, dtype=float))
            except (TypeError, ValueError) as exc:
                raise ShapeError(f"{name}: expected an array of numbers of shape (6,) or (N, 6), got "
                                 f"{type(value).__name__} ({exc})") from None
        shape = arrays[0].shape
        if not (shape == (6,) or (len(shape) == 2 and shape[1] == 6)):
            raise ShapeError(f"q: expected shape (6,) or (N, 6), got {shape}")
        for (name, _, _), a in zip(fields[1:], arrays[1:]):  # (6,) is every row's (a shared reference)
            if a.shape != shape and a.shape != (6,):
                raise ShapeError(f"{name}: expected shape {shape}, got {a.shape}")
            if len(shape) == 1 and a.shape != (6,):
                raise ShapeError(f"{name}: expected shape (6,) like q, got {a.shape}")
        n = 1 if len(shape) == 1 else shape[0]
        U = np.zeros((n, U_SIZE))
        for (_, _, at), a in zip(fields, arrays):
            U[:, at:at + 6] = a
        if pelvis_acc is not None:
            pel = np.asarray(pelvis_acc, dtype=float)
            if pel.shape not in ((2,), (n, 2)):
                raise ShapeError(f"pelvis_acc: expected shape (2,) or ({n}, 2), got {pel.shape}")
            U[:, U_PELVIS:U_PELVIS + 2] = pel
        if not np.isfinite(U).all():
            for name, value, at in fields + (("pelvis_acc", pelvis_acc, U_PELVIS),):
                w = 2 if at == U_PELVIS else 6
                if not np.isfinite(U[:, at:at + w]).all():
                    as_state(value, name, w)  # raises, naming the value and its index
                    raise NonFiniteError(f"{name}: expected finite values, got {np.asarray(value).tolist()}")
        return U

    def _finite(self, tau, what: str) -> np.ndarray:
        if not np.isfinite(tau).all():
            raise NonFiniteError(f"tau: expected finite {what} from the {self.name} law, got "
                                 f"{np.asarray(tau).tolist()} (the state or reference is far out of range)")
        return tau

    def torque(self, state, t: float, q, qd, q_d, qd_d, qdd_d=None, pelvis_acc=None, *,
               dt: float = 0.0, parts: bool = True) -> LawOutput:
        """One control update: the torque, its two parts and the next state.

        Parameters
        ----------
        state : ndarray, (S,) or (N, S)
            The law's state (:meth:`initial_state` at t = 0).
        t : float
            Time, s.
        q, qd : array_like, (6,) or (N, 6)
            Measured joint angles (rad) and rates (rad/s), model units.
        q_d, qd_d, qdd_d : array_like, like ``q``
            Desired angles, rates, accelerations (``qdd_d`` may be None except for CT).
        pelvis_acc : array_like, (2,) or (N, 2), optional
            Prescribed pelvis (x0dd, y0dd), m/s^2; None: held.
        dt : float
            Time to the next update, s (the state's step; see the module docstring).
        parts : bool
            Compute the feed-forward / feedback split (else those two are NaN).

        Returns
        -------
        LawOutput
            (tau, feedforward, feedback, state), tau saturated, N m.

        Raises
        ------
        NonFiniteError, ShapeError, ParameterError
            A non-finite or misshaped input, a non-finite torque, a CT call without ``qdd_d``.
        """
        U = self._pack(q, qd, q_d, qd_d, qdd_d, pelvis_acc)
        one = np.ndim(q) == 1
        n = U.shape[0]
        X = np.ascontiguousarray(np.asarray(state, dtype=float).reshape(n, self.state_size))
        P = self.params(n)
        OUT = np.empty((n, 4, 6))
        XN = np.empty((n, self.state_size))
        torque_rows = _REGISTRY["torque_rows"]
        with np.errstate(over="ignore", invalid="ignore"):
            torque_rows(self._code, P, X, float(t), float(dt), U, bool(parts), OUT, XN)
        if parts:
            self._finite(OUT[:, :3], "torques")
            tau, ff, fb = OUT[:, OUT_TAU], OUT[:, OUT_FF], OUT[:, OUT_FB]
        else:
            tau = self._finite(OUT[:, OUT_TAU], "torques")
            ff = fb = np.full_like(tau, np.nan)
        if one:
            return LawOutput(tau[0], ff[0], fb[0], XN[0])
        return LawOutput(tau, ff, fb, XN)

    def torque_one(self, state, t: float, q, qd, q_d, qd_d, qdd_d=None, pelvis_acc=None, *,
                   dt: float = 0.0) -> LawOutput:
        """:meth:`torque` (``parts=True``) for one state: the same compiled call on the same
        packed inputs, so the same numbers bit for bit (``test/test_control_laws.py``), with less
        work around it (the controller node's answer path, once per control period).

        Inputs that are not all float64 arrays of shape (6,) (``pelvis_acc``: (2,) or None) and
        a state of the law's length, or that are not all finite, go through :meth:`torque`
        itself (which raises the same errors for them). The arrays returned are new for every
        call.
        """
        S = self.state_size
        arrays = (q, qd, q_d, qd_d) if qdd_d is None else (q, qd, q_d, qd_d, qdd_d)
        if ((qdd_d is None and self.needs_qdd)
                or any(type(a) is not np.ndarray or a.shape != (6,) or a.dtype != np.float64 for a in arrays)
                or (pelvis_acc is not None and (type(pelvis_acc) is not np.ndarray or pelvis_acc.shape != (2,)
                                                or pelvis_acc.dtype != np.float64))
                or type(state) is not np.ndarray or state.shape != (S,) or state.dtype != np.float64):
            return self.torque(state, t, q, qd, q_d, qd_d, qdd_d, pelvis_acc, dt=dt, parts=True)
        U = np.zeros((1, U_SIZE))
        u = U[0]
        u[U_Q:U_Q + 6] = q
        u[U_QD:U_QD + 6] = qd
        u[U_QDES:U_QDES + 6] = q_d
        u[U_QDDES:U_QDDES + 6] = qd_d
        if qdd_d is not None:
            u[U_QDDDES:U_QDDDES + 6] = qdd_d
        if pelvis_acc is not None:
            u[U_PELVIS:U_PELVIS + 2] = pelvis_acc
        if not all_finite(u):
            return self.torque(state, t, q, qd, q_d, qd_d, qdd_d, pelvis_acc, dt=dt, parts=True)
        OUT = np.empty((1, 4, 6))
        XN = np.empty((1, S))
        # (numba's compiled arithmetic raises no floating-point warnings: no np.errstate needed)
        _REGISTRY["torque_rows"](self._code, self.params(1), np.ascontiguousarray(state.reshape(1, S)), float(t),
                                 float(dt), U, True, OUT, XN)
        out = OUT[0]
        if not all_finite(out[:3]):
            self._finite(OUT[:, :3], "torques")  # raises
        return LawOutput(out[OUT_TAU], out[OUT_FF], out[OUT_FB], XN[0])

    def warm_up(self) -> None:
        """Load (or, the first time after an edit of the loop's sources, compile) the compiled law
        now: a node calls it before it subscribes, so that a compile never looks like a stall."""
        z = np.zeros(6)
        self.torque(self.initial_state(), 0.0, z, z, z, z, z)

    def __call__(self, qa, qda, q_d, qd_d, qdd_d=None, pelvis_acc=None, state=None, t: float = 0.0) -> np.ndarray:
        """The torque alone, N m, (6,) or (N, 6) like ``qa`` (at the initial state unless
        ``state`` is given)."""
        x = self.initial_state(None if np.ndim(qa) == 1 else np.shape(qa)[0]) if state is None else state
        return self.torque(x, t, qa, qda, q_d, qd_d, qdd_d, pelvis_acc, parts=False).tau

    def parts(self, qa, qda, q_d, qd_d, qdd_d=None, pelvis_acc=None, state=None, t: float = 0.0) -> LawParts:
        """The torque and its feed-forward and feedback parts (module docstring), N m."""
        x = self.initial_state(None if np.ndim(qa) == 1 else np.shape(qa)[0]) if state is None else state
        out = self.torque(x, t, qa, qda, q_d, qd_d, qdd_d, pelvis_acc, parts=True)
        return LawParts(out.tau, out.feedforward, out.feedback)
