"""REFERENCE ONLY (tests): the paper's three laws written independently in vectorised numpy, the
check of the one definition (:mod:`exo_control.laws.pd`, :mod:`.pd_g`, :mod:`.ct`), which every
caller runs; nothing outside the tests imports this module (test_control_laws.py compares the two
to 1e-12 at seeded random states).

With e = q_d - q and ed = qd_d - qd (model radians, joint order
:data:`exo_dynamics.joints.JOINT_NAMES`):

- ``pd``   PD:        tau = Kp e + Kd ed
- ``pd_g`` PD + G:    tau = Kp e + Kd ed + G_a(q)
- ``ct``   computed torque:
           tau = M_aa(q) (qdd_d + Kp e + Kd ed) + (C(q, qd) qd)_a + G_a(q) [+ M_ab qdd_b]
  so that, on the exact model, e'' + Kd e' + Kp e = 0 joint by joint. The M_ab qdd_b term
  compensates a prescribed pelvis acceleration (zero when the pelvis is held).

Every law splits into a **feed-forward** part, the law evaluated with zero tracking error
(e = ed = 0) at the measured state, and a **feedback** part, the rest (:meth:`ControlLaw.parts`):

- PD:   feed-forward 0, feedback Kp e + Kd ed;
- PD+G: feed-forward s G_a(q) (s the gravity sign, +1 for the law as written), feedback Kp e + Kd ed;
- CT:   feed-forward M_aa(q) qdd_d + (C(q, qd) qd)_a + G_a(q) [+ M_ab qdd_b], feedback
  M_aa(q) (Kp e + Kd ed).

Each part is computed on its own arithmetic path (CT's feedback from the mass matrix), so that
feed-forward + feedback = the law is a check, not an identity. With a torque limit the limit
acts on the sum; its clipping is counted in the feedback part (feedback = saturated total -
feed-forward).

``pd_g`` takes a ``gravity_sign`` (+1 default, the physically correct law; -1 subtracts the
gravity term): an audit switch to test the paper's PD+G result, never a default.

A law holds its own model (a :class:`~exo_dynamics.legs.LegDynamics`), so the controller's
parameters may differ from the plant's. Every call validates its inputs: a NaN or infinite
state or reference raises :class:`~exo_dynamics.errors.NonFiniteError`; a law never returns NaN
silently. Optional per-joint torque saturation (off by default).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, NamedTuple

import numpy as np

from exo_dynamics.errors import NonFiniteError, ParameterError, ShapeError
from exo_dynamics.legs import LegDynamics
from exo_dynamics.model import as_state

from ..gains import Gains

LAW_NAMES: tuple[str, ...] = ("pd", "pd_g", "ct")


def _check(name: str, a, n: int | None) -> np.ndarray:
    """(6,) or (N, 6) finite values (:func:`exo_dynamics.model.as_state`), N = n if given."""
    a = as_state(a, name, 6)
    if a.ndim == 2 and n is not None and a.shape[0] != n:
        raise ShapeError(f"{name}: expected shape ({n}, 6), got {a.shape}")
    return a


class LawParts(NamedTuple):
    """The law split at one state: ``feedforward + feedback = total``, N m, each like the state."""

    total: np.ndarray
    feedforward: np.ndarray
    feedback: np.ndarray


@dataclass(frozen=True)
class ControlLaw:
    """One law with its gains, its model and an optional saturation.

    Call it with the measured joint state and the reference; all arrays (6,) or (N, 6):

    >>> tau = law(qa, qda, q_d, qd_d, qdd_d)          # doctest: +SKIP

    Parameters
    ----------
    gains : Gains
    dynamics : LegDynamics
        The controller's model of the legs (unused by ``pd``).
    """

    gains: Gains
    dynamics: LegDynamics
    name: ClassVar[str] = ""

    def _inputs(self, qa, qda, q_d, qd_d, qdd_d, pelvis_acc):
        """Validated (qa, qda, q_d, qd_d, qdd_d, pelvis_acc)."""
        qa = _check("q", qa, None)
        n = qa.shape[0] if qa.ndim == 2 else None
        qda = _check("qd", qda, n)
        q_d = _check("q_d", q_d, n)
        qd_d = _check("qd_d", qd_d, n)
        if qdd_d is not None:
            qdd_d = _check("qdd_d", qdd_d, n)
        if pelvis_acc is not None:
            p = np.asarray(pelvis_acc, dtype=float)
            if not np.isfinite(p).all():
                raise NonFiniteError(f"pelvis_acc: expected finite values, got {p}")
        if qa.ndim == 1 and (q_d.ndim != 1 or qd_d.ndim != 1 or (qdd_d is not None and qdd_d.ndim != 1)):
            raise ShapeError(f"q_d, qd_d, qdd_d: expected shape (6,) like q, got {q_d.shape}, "
                             f"{qd_d.shape}, {None if qdd_d is None else qdd_d.shape}")
        return qa, qda, q_d, qd_d, qdd_d, pelvis_acc

    def _finite(self, tau, what: str = "torques") -> np.ndarray:
        if not np.isfinite(tau).all():
            raise NonFiniteError(f"tau: expected finite {what} from the {self.name} law, got "
                                 f"{np.asarray(tau).tolist()} (the state or reference is far out of range)")
        return tau

    def __call__(self, qa, qda, q_d, qd_d, qdd_d=None, pelvis_acc=None) -> np.ndarray:
        """Joint torques tau_a, N m, shape (6,) or (N, 6) like ``qa``."""
        qa, qda, q_d, qd_d, qdd_d, pelvis_acc = self._inputs(qa, qda, q_d, qd_d, qdd_d, pelvis_acc)
        with np.errstate(over="ignore", invalid="ignore"):  # an overflow is reported below
            tau = self._law(qa, qda, q_d - qa, qd_d - qda, qdd_d, pelvis_acc, qa.ndim == 1)
        return self.gains.saturate(self._finite(tau))

    def parts(self, qa, qda, q_d, qd_d, qdd_d=None, pelvis_acc=None) -> LawParts:
        """The torque and its feed-forward and feedback parts (module docstring), N m.

        ``total`` is exactly what :meth:`__call__` returns; ``feedforward`` and ``feedback``
        (before saturation) are computed separately and add up to the unsaturated total to
        rounding; with a torque limit, ``feedback`` is the saturated total minus feed-forward.
        """
        qa, qda, q_d, qd_d, qdd_d, pelvis_acc = self._inputs(qa, qda, q_d, qd_d, qdd_d, pelvis_acc)
        one = qa.ndim == 1
        e, ed = q_d - qa, qd_d - qda
        with np.errstate(over="ignore", invalid="ignore"):
            total = self.gains.saturate(self._finite(self._law(qa, qda, e, ed, qdd_d, pelvis_acc, one)))
            ff = self._finite(self._feedforward(qa, qda, qdd_d, pelvis_acc, one), "feed-forward torques")
            fb = (total - ff) if self.gains.saturated else self._finite(
                self._feedback(qa, e, ed, one), "feedback torques")
        return LawParts(total, ff, fb)

    def _feedforward(self, qa, qda, qdd_d, pelvis_acc, one):
        """The law with zero error at the measured state (PD: 0)."""
        return np.zeros_like(qa)

    def _feedback(self, qa, e, ed, one):
        """The error-driven part (PD and PD+G: Kp e + Kd ed)."""
        return self.gains.kp * e + self.gains.kd * ed

    def _law(self, qa, qda, e, ed, qdd_d, pelvis_acc, one):  # pragma: no cover - abstract
        """The law on (N, 6) arrays, or on (6,) arrays when ``one`` (scalar fast path)."""
        raise NotImplementedError


class PD(ControlLaw):
    """tau = Kp e + Kd ed (model-free)."""

    name: ClassVar[str] = "pd"

    def _law(self, qa, qda, e, ed, qdd_d, pelvis_acc, one):
        return self.gains.kp * e + self.gains.kd * ed


@dataclass(frozen=True)
class PDGravity(ControlLaw):
    """tau = Kp e + Kd ed + s G_a(q), s = ``gravity_sign`` (+1: the law as written; -1: audit)."""

    gravity_sign: float = 1.0
    name: ClassVar[str] = "pd_g"

    def __post_init__(self) -> None:
        if self.gravity_sign not in (1, -1) or isinstance(self.gravity_sign, bool):
            raise ParameterError(f"pd_g_gravity_sign: expected +1 or -1, got {self.gravity_sign!r}")
        object.__setattr__(self, "gravity_sign", float(self.gravity_sign))

    def _gravity(self, qa, one):
        g = self.dynamics.gravity_one(qa) if one else self.dynamics.gravity(qa)
        return g if self.gravity_sign == 1.0 else -g

    def _law(self, qa, qda, e, ed, qdd_d, pelvis_acc, one):
        return self.gains.kp * e + self.gains.kd * ed + self._gravity(qa, one)

    def _feedforward(self, qa, qda, qdd_d, pelvis_acc, one):
        return self._gravity(qa, one)


class ComputedTorque(ControlLaw):
    """tau = M_aa (qdd_d + Kp e + Kd ed) + (C qd)_a + G_a [+ M_ab qdd_b]."""

    name: ClassVar[str] = "ct"

    def _law(self, qa, qda, e, ed, qdd_d, pelvis_acc, one):
        if qdd_d is None:
            raise ParameterError("qdd_d: expected the desired acceleration (computed torque needs "
                                 "it), got None")
        v = qdd_d + self.gains.kp * e + self.gains.kd * ed
        if one:
            return self.dynamics.inverse_one(qa, qda, v, pelvis_acc)
        return self.dynamics.inverse(qa, qda, v, pelvis_acc)

    def _feedforward(self, qa, qda, qdd_d, pelvis_acc, one):
        if qdd_d is None:
            raise ParameterError("qdd_d: expected the desired acceleration (computed torque needs "
                                 "it), got None")
        if one:
            return self.dynamics.inverse_one(qa, qda, qdd_d, pelvis_acc)
        return self.dynamics.inverse(qa, qda, qdd_d, pelvis_acc)

    def _feedback(self, qa, e, ed, one):
        """M_aa(q) (Kp e + Kd ed), from the mass matrix."""
        v = self.gains.kp * e + self.gains.kd * ed
        M = self.dynamics.mass_matrix(qa[None] if one else qa)
        out = np.einsum("nij,nj->ni", M, v[None] if one else v)
        return out[0] if one else out


_LAWS = {cls.name: cls for cls in (PD, PDGravity, ComputedTorque)}


def make_reference_law(name: str, model, gains: Gains | None = None, *, gravity_sign: float = 1.0) -> ControlLaw:
    """A law by name (``pd``, ``pd_g``, ``ct``).

    Parameters
    ----------
    name : str
    model : ExoModel or LegDynamics
        The controller's own model.
    gains : Gains, optional
        Default: :meth:`Gains.default` (the paper's Table 2).
    gravity_sign : {+1, -1}
        Sign of PD+G's gravity term (ignored by the other laws); -1 is an audit of the paper's
        PD+G result, not a law to use.
    """
    if name not in _LAWS:
        raise ParameterError(f"controller: expected one of the reference laws {tuple(_LAWS)}, got {name!r}")
    dyn = model if isinstance(model, LegDynamics) else model.leg_dynamics()
    g = gains if gains is not None else Gains.default()
    if name == "pd_g":
        return PDGravity(g, dyn, gravity_sign)
    if gravity_sign not in (1, -1) or isinstance(gravity_sign, bool):
        raise ParameterError(f"pd_g_gravity_sign: expected +1 or -1, got {gravity_sign!r}")
    return _LAWS[name](g, dyn)
