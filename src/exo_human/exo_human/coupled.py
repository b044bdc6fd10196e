"""The coupled plant: human leg and exoskeleton as separate planar chains joined by cuffs.

Bodies (per side, pelvis held; both hips hang off the same pelvis):

- the **human chain**: thigh, shank, foot of the subject's human segments (uniform rods, masses
  and lengths of :class:`exo_dynamics.Subject`'s ``human`` part, as the rigid model has them),
  hip centre at the pelvis origin;
- the **exoskeleton chain**: three links carrying the exoskeleton's masses
  (``config/exoskeleton.yaml``: uniform rods between the exoskeleton's own joint axes; the foot
  link a rod of the foot's length), hip axis at the pelvis origin plus the hip misalignment.

The rigid model's segment = human segment + exoskeleton component, so with coincident axes and
rigid cuffs the two chains move as the rigid model's legs (the convergence test).

Geometry. In the standing reference posture (thighs and shanks down, feet forward) the
exoskeleton's axes sit at the human joint centres plus the misalignment
(:attr:`HumanParams.misalignment_m`): its link lengths and the constant angle offsets of its links
from the human segments follow. The encoders are zeroed so that they read the human's joint
angles in that posture: encoder angle = link angle - offset (:attr:`CoupledPlant.encoder_offsets`).
Each cuff joins the point at ``position_fraction`` x segment length along the human segment's axis
to the exoskeleton link point that coincides with it in the reference posture.

Cuff law (:class:`~exo_human.params.CuffParams`): deformation d = exoskeleton point - human point,
resolved in the human segment's frame (u along the segment distally, n = u rotated by +90 deg):
d_t = d.u, d_n = d.n, and their rates in that frame d_t' = dv.u + w d_n, d_n' = dv.n - w d_t
(w the human segment's angular rate). Force on the exoskeleton point
F = -(k_t d_t + c_t d_t') u - (k_n d_n + c_n d_n') n, on the human point -F, and the moment
-(f_t d_n - f_n d_t) on the human segment (the frame turns with it: this is the term that makes
the cuff conservative for k_t != k_n and dissipative exactly by c_t d_t'^2 + c_n d_n'^2).

Human joints: passive elastic moments (:mod:`exo_human.passive`) x ``passive_scale``, joint
damping -b qd, and ``human_effort`` x the torque the human limb alone needs along the reference
(:meth:`CoupledPlant.human_need`). Exoskeleton joints: the actuators' torques.

State layout (one row per trial, model radians; joint order of :data:`exo_dynamics.JOINT_NAMES`)::

    x = [q_h (6) | q_e (6) | qd_h (6) | qd_e (6)]        shape (N, 24)

q_h the human's joint angles (th_hip absolute thigh angle, th_knee, th_ankle relative, per side),
q_e the exoskeleton's encoder angles (what the controller measures). :meth:`CoupledPlant.
accelerations` maps (x, exoskeleton torque, t) to (qdd_h, qdd_e): the one function a node or a
compiled engine needs.

The dynamics of each chain are written in absolute link angles phi (phi = cumulative sums of the
relative angles): M_jk = D_jk cos(phi_j - phi_k), bias D_jk sin(phi_j - phi_k) phid_k^2, gravity
g E_j cos(phi_j), with D_jj = I_j + m_j c_j^2 + a_j^2 sum_{i>j} m_i, D_jk = a_j E_k (j < k),
E_j = m_j c_j + a_j sum_{i>j} m_i (a joint-to-joint length, c centre-of-mass distance, I centroidal
inertia). For uniform rods this is exo_dynamics' closed form; the tests check both chains against
Pinocchio built from :mod:`exo_human.urdf`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from exo_dynamics import GRAVITY, Subject
from exo_dynamics.errors import ParameterError, ShapeError

from .params import CUFF_SEGMENTS, HumanParams, PassiveModel
from .passive import passive_torques

#: Cuff names in the order of every cuff array: (side, segment).
CUFF_NAMES: tuple[str, ...] = tuple(f"{s}_{seg}" for s in ("l", "r") for seg in CUFF_SEGMENTS)
#: Chains in the order of the internal (N, 4, 3) arrays.
CHAINS: tuple[str, ...] = ("human_l", "human_r", "exo_l", "exo_r")
#: Absolute segment angles of the standing reference posture (thigh, shank down; foot forward).
PHI_REF = np.array([-np.pi / 2, -np.pi / 2, 0.0])
NX = 24

#: t -> (q_d, qd_d, qdd_d), each (6,) or (N, 6), model units.
ReferenceFn = Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]]


def _rot(phi: float) -> np.ndarray:
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, -s], [s, c]])


@dataclass(frozen=True)
class ChainGeometry:
    """One planar 3-link chain (per side), SI.

    Attributes
    ----------
    base : ndarray (2,)
        Position of the first joint in the pelvis frame, m.
    length : ndarray (3,)
        Joint-to-next-joint length a_j of each link (the foot: its rod length), m.
    mass, com, inertia : ndarray (3,)
        Link mass (kg), centre-of-mass distance along the link from its proximal joint (m),
        centroidal moment of inertia (kg m^2).
    offset : ndarray (3,)
        Constant absolute-angle offset of each link from the coordinate that measures it, rad
        (zero for the human; the encoder offsets for the exoskeleton).
    cuff : ndarray (3, 2)
        Cuff attachment point in each link's frame (x along the link), m.
    """

    base: np.ndarray
    length: np.ndarray
    mass: np.ndarray
    com: np.ndarray
    inertia: np.ndarray
    offset: np.ndarray
    cuff: np.ndarray

    def constants(self):
        """(D (3, 3), E (3,)) of the closed form (module docstring)."""
        a, m, c, inertia = self.length, self.mass, self.com, self.inertia
        below = np.array([m[1] + m[2], m[2], 0.0])
        E = m * c + a * below
        D = np.zeros((3, 3))
        for j in range(3):
            D[j, j] = inertia[j] + m[j] * c[j] ** 2 + a[j] ** 2 * below[j]
            for k in range(j + 1, 3):
                D[j, k] = D[k, j] = a[j] * E[k]
        return D, E


def _rods(lengths, masses):
    lengths, masses = np.asarray(lengths, float), np.asarray(masses, float)
    return lengths / 2, masses * lengths ** 2 / 12


class CoupledPlant:
    """Human and exoskeleton legs joined by cuffs (module docstring), pelvis held or prescribed.

    Parameters
    ----------
    subject : Subject
        Human segments and exoskeleton masses (both must be > 0 for every leg segment).
    params : HumanParams, optional
        Default: ``HumanParams.load()`` (``config/human.yaml``).
    reference : callable, optional
        t -> (q_d, qd_d, qdd_d): the gait the human's own effort follows; required when
        ``params.human_effort > 0``.
    gravity : float
        m/s^2.
    """

    nx = NX

    def __init__(self, subject: Subject, params: HumanParams | None = None,
                 reference: ReferenceFn | None = None, gravity: float = GRAVITY):
        if not isinstance(subject, Subject):
            raise ParameterError(f"subject: expected an exo_dynamics.Subject, got {type(subject).__name__}")
        self.subject = subject
        self.params = params if params is not None else HumanParams.load()
        if not isinstance(self.params, HumanParams):
            raise ParameterError(f"params: expected a HumanParams, got {type(self.params).__name__}")
        if self.params.human_effort > 0 and reference is None:
            raise ParameterError(f"reference: expected the gait the human follows (human_effort = "
                                 f"{self.params.human_effort:g} > 0), got None")
        self.reference = reference
        self.gravity = float(gravity)
        chains = []
        for side in ("l", "r"):
            segs = [f"{side}_{s}" for s in CUFF_SEGMENTS]
            L = np.array([subject.human[s].length_m for s in segs])
            m_h = np.array([subject.human[s].mass_kg for s in segs])
            m_e = np.array([subject.exoskeleton_kg[s] for s in segs])
            if (m_e <= 0).any():
                raise ParameterError(f"subject {subject.name}: exoskeleton: expected a mass > 0 kg on every "
                                     f"leg segment for the coupled plant, got {dict(zip(segs, m_e.tolist()))}")
            chains.append((L, m_h, m_e))
        human, exo = [], []
        mis = self.params.misalignment_m
        for L, m_h, m_e in chains:
            c_h, i_h = _rods(L, m_h)
            fr = np.array([self.params.cuffs[s].position_fraction for s in CUFF_SEGMENTS])
            human.append(ChainGeometry(np.zeros(2), L, m_h, c_h, i_h, np.zeros(3),
                                       np.stack([fr * L, np.zeros(3)], axis=1)))
            # the reference posture: human joint centres and segment frames
            u = np.stack([np.cos(PHI_REF), np.sin(PHI_REF)], axis=1)
            n = np.stack([-np.sin(PHI_REF), np.cos(PHI_REF)], axis=1)
            hip, knee = np.zeros(2), L[0] * u[0]
            ankle = knee + L[1] * u[1]
            axes = [hip + mis[0], knee + mis[1, 0] * u[0] + mis[1, 1] * n[0],
                    ankle + mis[2, 0] * u[1] + mis[2, 1] * n[1]]
            psi = np.empty(3)
            a_e = np.empty(3)
            for j in range(2):
                v = axes[j + 1] - axes[j]
                a_e[j], psi[j] = math.hypot(*v), math.atan2(v[1], v[0])
            a_e[2], psi[2] = L[2], PHI_REF[2]
            offset = psi - PHI_REF
            cuff_e = np.empty((3, 2))
            proximal = [hip, knee, ankle]
            for j in range(3):
                p_h = proximal[j] + fr[j] * L[j] * u[j]
                cuff_e[j] = _rot(-psi[j]) @ (p_h - axes[j])
            c_e, i_e = _rods(a_e, m_e)
            exo.append(ChainGeometry(axes[0], a_e, m_e, c_e, i_e, offset, cuff_e))
        self.chains: tuple[ChainGeometry, ...] = (human[0], human[1], exo[0], exo[1])
        self._pack()

    # ------------------------------------------------------------------ set-up
    def _pack(self) -> None:
        ch = self.chains
        cons = [c.constants() for c in ch]
        D = np.stack([d for d, _ in cons])                 # (4, 3, 3)
        self._D = {(j, k): D[:, j, k].copy() for j in range(3) for k in range(3)}
        self._E = np.stack([e for _, e in cons])           # (4, 3)
        self._a = np.stack([c.length for c in ch])         # (4, 3)
        self._base = np.stack([c.base for c in ch])        # (4, 2)
        self._cuff = np.stack([c.cuff for c in ch])        # (4, 3, 2)
        off = np.stack([c.offset for c in ch])             # (4, 3) absolute
        rel = off.copy()
        rel[:, 1:] -= off[:, :-1]
        self._rel_offset = rel                             # relative-angle offsets
        cuffs = [self.params.cuffs[s] for s in CUFF_SEGMENTS]
        self._kt = np.array([c.tangential_stiffness for c in cuffs])
        self._kn = np.array([c.normal_stiffness for c in cuffs])
        self._ct = np.array([c.tangential_damping for c in cuffs])
        self._cn = np.array([c.normal_damping for c in cuffs])
        self._damp = np.tile(self.params.joint_damping, 2)
        self._passive = self.params.passive_model is not PassiveModel.NONE and self.params.passive_scale > 0

    @property
    def encoder_offsets(self) -> np.ndarray:
        """Exoskeleton link relative angle minus encoder angle, rad, (6,) in joint order."""
        return self._rel_offset[2:].reshape(6).copy()

    @property
    def exo_link_lengths(self) -> np.ndarray:
        """Joint-to-joint lengths of the exoskeleton links (left, right), m, (2, 3)."""
        return self._a[2:].copy()

    def with_params(self, params: HumanParams) -> "CoupledPlant":
        """The same subject and reference with other parameters."""
        return CoupledPlant(self.subject, params, self.reference, self.gravity)

    # ------------------------------------------------------------------ state helpers
    @staticmethod
    def check_state(x, name: str = "x") -> np.ndarray:
        """x as an (N, 24) finite float array (one (24,) row is promoted)."""
        a = np.asarray(x, dtype=float)
        if a.ndim == 1 and a.shape[0] == NX:
            a = a[None]
        if a.ndim != 2 or a.shape[1] != NX:
            raise ShapeError(f"{name}: expected shape (24,) or (N, 24) [q_h, q_e, qd_h, qd_e], got {a.shape}")
        return a

    @staticmethod
    def pack_state(q_h, q_e, qd_h, qd_e) -> np.ndarray:
        """x (N, 24) from the four (N, 6) blocks."""
        return np.concatenate([np.atleast_2d(np.asarray(v, float)) for v in (q_h, q_e, qd_h, qd_e)], axis=1)

    def _chain_coords(self, x):
        n = x.shape[0]
        th = np.concatenate([x[:, 0:6].reshape(n, 2, 3), x[:, 6:12].reshape(n, 2, 3)], axis=1) + self._rel_offset
        thd = np.concatenate([x[:, 12:18].reshape(n, 2, 3), x[:, 18:24].reshape(n, 2, 3)], axis=1)
        return th, thd

    # ------------------------------------------------------------------ kinematics
    def _kinematics(self, th, thd):
        """Absolute angles, their sin/cos and rates, and the cuff deformation (all chains)."""
        phi = np.cumsum(th, axis=2)
        w = np.cumsum(thd, axis=2)
        s, c = np.sin(phi), np.cos(phi)
        a = self._a
        n = th.shape[0]
        # proximal joint positions / velocities of each link
        jx = np.empty((n, 4, 3))
        jy = np.empty((n, 4, 3))
        vx = np.empty((n, 4, 3))
        vy = np.empty((n, 4, 3))
        jx[:, :, 0], jy[:, :, 0] = self._base[:, 0], self._base[:, 1]
        vx[:, :, 0] = vy[:, :, 0] = 0.0
        for j in range(2):
            jx[:, :, j + 1] = jx[:, :, j] + a[:, j] * c[:, :, j]
            jy[:, :, j + 1] = jy[:, :, j] + a[:, j] * s[:, :, j]
            vx[:, :, j + 1] = vx[:, :, j] - a[:, j] * w[:, :, j] * s[:, :, j]
            vy[:, :, j + 1] = vy[:, :, j] + a[:, j] * w[:, :, j] * c[:, :, j]
        rx, ry = self._cuff[:, :, 0], self._cuff[:, :, 1]      # (4, 3)
        Rx = rx * c - ry * s                                   # R(phi) r, (n, 4, 3)
        Ry = rx * s + ry * c
        px, py = jx + Rx, jy + Ry
        pvx, pvy = vx - w * Ry, vy + w * Rx
        # deformation exo - human, per side and cuff, in the human segment frame
        dx, dy = px[:, 2:] - px[:, :2], py[:, 2:] - py[:, :2]              # (n, 2, 3)
        dvx, dvy = pvx[:, 2:] - pvx[:, :2], pvy[:, 2:] - pvy[:, :2]
        uh_x, uh_y = c[:, :2], s[:, :2]
        wh = w[:, :2]
        d_t = dx * uh_x + dy * uh_y
        d_n = -dx * uh_y + dy * uh_x
        dd_t = dvx * uh_x + dvy * uh_y + wh * d_n
        dd_n = -dvx * uh_y + dvy * uh_x - wh * d_t
        return phi, w, s, c, (Rx, Ry), (d_t, d_n, dd_t, dd_n)

    def cuff_deformation(self, x) -> np.ndarray:
        """Cuff deformations [tangential, normal], m, shape (N, 6, 2) in :data:`CUFF_NAMES` order."""
        x = self.check_state(x)
        th, thd = self._chain_coords(x)
        d_t, d_n, _, _ = self._kinematics(th, thd)[5]
        return np.stack([d_t, d_n], axis=-1).reshape(x.shape[0], 6, 2)

    def _cuff_forces(self, d):
        d_t, d_n, dd_t, dd_n = d
        f_t = self._kt * d_t + self._ct * dd_t
        f_n = self._kn * d_n + self._cn * dd_n
        return f_t, f_n

    def cuff_forces(self, x) -> np.ndarray:
        """Force of each cuff on the human [tangential, normal], N, shape (N, 6, 2).

        Tangential along the human segment (distal positive), normal across it (+90 deg from the
        segment axis: anterior for thigh and shank in standing, upward for the foot). The force on
        the exoskeleton is the opposite.
        """
        x = self.check_state(x)
        th, thd = self._chain_coords(x)
        f_t, f_n = self._cuff_forces(self._kinematics(th, thd)[5])
        return np.stack([f_t, f_n], axis=-1).reshape(x.shape[0], 6, 2)

    # ------------------------------------------------------------------ human torques
    def human_joint_torques(self, x, t: float = 0.0) -> np.ndarray:
        """Torques the human applies or suffers at its own joints, N m, (N, 6): passive elastic
        moments, joint damping and its own effort (``human_effort`` x :meth:`human_need` at t)."""
        x = self.check_state(x)
        return self._human_torques(x[:, 0:6], x[:, 12:18], t)

    def _passive_elastic(self, q):
        if not self._passive:
            return np.zeros_like(q)
        out = np.empty_like(q)
        for side in (0, 3):
            h, k, a = passive_torques(q[:, side], q[:, side + 1], q[:, side + 2], self.params.passive_scale)
            out[:, side], out[:, side + 1], out[:, side + 2] = h, k, a
        return out

    def _human_torques(self, q, qd, t):
        tau = self._passive_elastic(q) - self._damp * qd
        if self.params.human_effort > 0:
            tau = tau + self.params.human_effort * self.human_need(t, q.shape[0])
        return tau

    def human_need(self, t: float, n: int = 1) -> np.ndarray:
        """The torque the human limb alone needs at its joints to follow the reference at t, N m,
        (n, 6): inverse dynamics of the human chains (human masses only, no exoskeleton, no cuff)
        along (q_d, qd_d, qdd_d), minus its passive elastic moments and damping there."""
        if self.reference is None:
            raise ParameterError("reference: expected the gait the human follows, got None")
        q_d, qd_d, qdd_d = (np.broadcast_to(np.asarray(v, float), (n, 6)) for v in self.reference(t))
        return self.human_need_along(q_d, qd_d, qdd_d)

    def human_need_along(self, q_d, qd_d, qdd_d) -> np.ndarray:
        """:meth:`human_need` from the reference's values, row by row: q_d, qd_d, qdd_d (n, 6)
        (rad, rad/s, rad/s^2) -> (n, 6) N m (rows may be different times: the compiled loop
        tabulates the need at every RK4 stage time in one call)."""
        n = q_d.shape[0]
        th = q_d.reshape(n, 2, 3)
        thd = qd_d.reshape(n, 2, 3)
        thdd = qdd_d.reshape(n, 2, 3)
        phi = np.cumsum(th, axis=2)
        w = np.cumsum(thd, axis=2)
        wd = np.cumsum(thdd, axis=2)
        s, c = np.sin(phi), np.cos(phi)
        D = {k: v[:2] for k, v in self._D.items()}
        Q = np.empty((n, 2, 3))
        for j in range(3):
            acc = self.gravity * self._E[:2, j] * c[:, :, j]
            for k in range(3):
                cjk = c[:, :, j] * c[:, :, k] + s[:, :, j] * s[:, :, k]
                sjk = s[:, :, j] * c[:, :, k] - c[:, :, j] * s[:, :, k]
                acc = acc + D[(j, k)] * (cjk * wd[:, :, k] + sjk * w[:, :, k] ** 2)
            Q[:, :, j] = acc
        tau = np.flip(np.cumsum(np.flip(Q, axis=2), axis=2), axis=2).reshape(n, 6)  # suffix sums
        return tau - self._passive_elastic(q_d) + self._damp * qd_d

    # ------------------------------------------------------------------ dynamics
    def accelerations(self, x, tau_exo, t: float = 0.0, pelvis_acc=None, *, forces: bool = False):
        """Joint accelerations of the coupled legs.

        Parameters
        ----------
        x : array_like, (N, 24) or (24,)
            State [q_h, q_e, qd_h, qd_e] (module docstring).
        tau_exo : array_like, (N, 6) or (6,)
            Actuator torques at the exoskeleton's joints, N m.
        t : float
            Time, s (the human's own effort follows the reference at t).
        pelvis_acc : array_like, (2,) or (N, 2), optional
            Prescribed pelvis acceleration (x0dd, y0dd), m/s^2; None: held.
        forces : bool
            Also return the cuff forces on the human (N, 6, 2) [tangential, normal], N.

        Returns
        -------
        qdd : ndarray, (N, 12)
            [qdd_h (6), qdd_e (6)], rad/s^2; and the cuff forces if ``forces``.
        """
        x = self.check_state(x)
        n = x.shape[0]
        tau_exo = np.asarray(tau_exo, dtype=float)
        if tau_exo.shape == (6,):
            tau_exo = np.broadcast_to(tau_exo, (n, 6))
        if tau_exo.shape != (n, 6):
            raise ShapeError(f"tau_exo: expected shape (6,) or ({n}, 6), got {tau_exo.shape}")
        th, thd = self._chain_coords(x)
        phi, w, s, c, (Rx, Ry), d = self._kinematics(th, thd)
        f_t, f_n = self._cuff_forces(d)
        d_t, d_n = d[0], d[1]
        # relative joint torques -> absolute-angle generalised forces
        tau = np.concatenate([self._human_torques(x[:, 0:6], x[:, 12:18], t).reshape(n, 2, 3),
                              tau_exo.reshape(n, 2, 3)], axis=1)
        Q = tau.copy()
        Q[:, :, :2] -= tau[:, :, 1:]
        # cuff forces: on the exo point F = -(f_t u_h + f_n n_h), on the human point -F
        uh_x, uh_y = c[:, :2], s[:, :2]
        Fx = -(f_t * uh_x - f_n * uh_y)
        Fy = -(f_t * uh_y + f_n * uh_x)
        FX = np.concatenate([-Fx, Fx], axis=1)     # (n, 4, 3): force on each chain's cuff point j
        FY = np.concatenate([-Fy, Fy], axis=1)
        a = self._a
        for j in range(3):
            # the cuff on link j loads link j (lever R r_j) and every link before it (lever a_l n_l)
            Q[:, :, j] += FX[:, :, j] * (-Ry[:, :, j]) + FY[:, :, j] * Rx[:, :, j]
            for l in range(j):
                Q[:, :, l] += a[:, l] * (-FX[:, :, j] * s[:, :, l] + FY[:, :, j] * c[:, :, l])
        Q[:, :2, :] -= f_t * d_n - f_n * d_t   # the moment on the human segment
        # gravity (and a prescribed pelvis acceleration as an inertial field)
        gx, gy = 0.0, -self.gravity
        if pelvis_acc is not None:
            p = np.asarray(pelvis_acc, dtype=float)
            if p.shape not in ((2,), (n, 2)):
                raise ShapeError(f"pelvis_acc: expected shape (2,) or ({n}, 2), got {p.shape}")
            p = np.broadcast_to(p, (n, 2))
            gx, gy = -p[:, 0:1], -self.gravity - p[:, 1:2]
        E = self._E
        Q -= E * (gx * s - gy * c)
        # bias and mass matrix in absolute angles, 3x3 symmetric per chain
        D = self._D
        s12 = s[:, :, 0] * c[:, :, 1] - c[:, :, 0] * s[:, :, 1]
        s13 = s[:, :, 0] * c[:, :, 2] - c[:, :, 0] * s[:, :, 2]
        s23 = s[:, :, 1] * c[:, :, 2] - c[:, :, 1] * s[:, :, 2]
        c12 = c[:, :, 0] * c[:, :, 1] + s[:, :, 0] * s[:, :, 1]
        c13 = c[:, :, 0] * c[:, :, 2] + s[:, :, 0] * s[:, :, 2]
        c23 = c[:, :, 1] * c[:, :, 2] + s[:, :, 1] * s[:, :, 2]
        w1, w2, w3 = w[:, :, 0] ** 2, w[:, :, 1] ** 2, w[:, :, 2] ** 2
        r1 = Q[:, :, 0] - (D[0, 1] * s12 * w2 + D[0, 2] * s13 * w3)
        r2 = Q[:, :, 1] - (-D[0, 1] * s12 * w1 + D[1, 2] * s23 * w3)
        r3 = Q[:, :, 2] - (-D[0, 2] * s13 * w1 - D[1, 2] * s23 * w2)
        m11, m22, m33 = D[0, 0], D[1, 1], D[2, 2]
        m12, m13, m23 = D[0, 1] * c12, D[0, 2] * c13, D[1, 2] * c23
        A11 = m22 * m33 - m23 * m23
        A12 = m13 * m23 - m12 * m33
        A13 = m12 * m23 - m13 * m22
        A22 = m11 * m33 - m13 * m13
        A23 = m12 * m13 - m11 * m23
        A33 = m11 * m22 - m12 * m12
        inv = 1.0 / (m11 * A11 + m12 * A12 + m13 * A13)
        p1 = (A11 * r1 + A12 * r2 + A13 * r3) * inv
        p2 = (A12 * r1 + A22 * r2 + A23 * r3) * inv
        p3 = (A13 * r1 + A23 * r2 + A33 * r3) * inv
        qdd = np.stack([p1, p2 - p1, p3 - p2], axis=-1)          # (n, 4, 3) relative
        out = np.concatenate([qdd[:, :2].reshape(n, 6), qdd[:, 2:].reshape(n, 6)], axis=1)
        if forces:
            return out, np.stack([f_t, f_n], axis=-1).reshape(n, 6, 2)
        return out

    def derivative(self, x, tau_exo, t: float = 0.0, pelvis_acc=None) -> np.ndarray:
        """xdot = [qd_h, qd_e, qdd_h, qdd_e], (N, 24)."""
        x = self.check_state(x)
        return np.concatenate([x[:, 12:], self.accelerations(x, tau_exo, t, pelvis_acc)], axis=1)

    # ------------------------------------------------------------------ energy
    def energy(self, x) -> np.ndarray:
        """Kinetic + gravity + cuff elastic energy, J, (N,) (pelvis held; passive joint moments
        are not from a potential and have none, see :mod:`exo_human.passive`)."""
        x = self.check_state(x)
        th, thd = self._chain_coords(x)
        phi, w, s, c, _, (d_t, d_n, _, _) = self._kinematics(th, thd)
        D = self._D
        k = 0.0
        for j in range(3):
            for l in range(3):
                cjl = c[:, :, j] * c[:, :, l] + s[:, :, j] * s[:, :, l]
                k = k + 0.5 * D[j, l] * cjl * w[:, :, j] * w[:, :, l]
        u_g = self.gravity * (self._E * s).sum(axis=2)
        u_c = 0.5 * (self._kt * d_t ** 2 + self._kn * d_n ** 2).sum(axis=2)
        return (k + u_g).sum(axis=1) + u_c.sum(axis=1)

    def power(self, x, tau_exo, t: float = 0.0) -> np.ndarray:
        """Rate of change of :meth:`energy` from the non-conservative forces, W, (N,): joint
        torques (actuators, human passive moments, damping, effort) times joint rates, minus the
        cuffs' dissipation c_t d_t'^2 + c_n d_n'^2 (pelvis held)."""
        x = self.check_state(x)
        th, thd = self._chain_coords(x)
        _, _, dd_t, dd_n = self._kinematics(th, thd)[5]
        tau_h = self._human_torques(x[:, 0:6], x[:, 12:18], t)
        p = (tau_h * x[:, 12:18]).sum(axis=1) + (np.asarray(tau_exo, float) * x[:, 18:24]).sum(axis=1)
        return p - (self._ct * dd_t ** 2 + self._cn * dd_n ** 2).sum(axis=(1, 2))

    # ------------------------------------------------------------------ initial state, stiffness
    def settle_human(self, q_e, iterations: int = 8) -> np.ndarray:
        """Human joint angles that leave the cuffs least loaded for the exoskeleton at ``q_e``.

        Gauss-Newton on the stiffness-weighted cuff deformations (3 unknowns and 6 residuals per
        leg), starting from the encoder angles. With no misalignment the answer is ``q_e`` itself
        (zero deformation). Gravity is not included: the cuffs take the limb's weight from there.

        Parameters
        ----------
        q_e : array_like, (N, 6)
            Encoder angles, rad.

        Returns
        -------
        q_h : ndarray, (N, 6)
        """
        q_e = np.atleast_2d(np.asarray(q_e, float))
        n = q_e.shape[0]
        zeros = np.zeros((n, 6))
        weight = np.sqrt(np.stack([self._kt, self._kn], axis=-1))[None, None]   # (1, 1, 3, 2)

        def residual(q_h):
            th, thd = self._chain_coords(self.pack_state(q_h, q_e, zeros, zeros))
            d_t, d_n, _, _ = self._kinematics(th, thd)[5]
            return (np.stack([d_t, d_n], axis=-1) * weight).reshape(n, 2, 6)

        q_h = q_e.copy()
        eps = 1e-7
        for _ in range(iterations):
            r = residual(q_h)
            if np.abs(r).max() < 1e-12:
                break
            J = np.empty((n, 2, 6, 3))
            for k in range(3):
                dq = np.zeros(6)
                dq[[k, k + 3]] = eps
                J[..., k] = (residual(q_h + dq) - residual(q_h - dq)) / (2 * eps)
            JT = np.swapaxes(J, -1, -2)
            delta = np.linalg.solve(JT @ J, -(JT @ r[..., None]))[..., 0]       # (n, 2, 3)
            q_h = q_h + delta.reshape(n, 6)
        return q_h

    def max_rate(self, states=None) -> float:
        """Largest |eigenvalue| of the linearised free dynamics (1/s) over ``states``.

        The stiff cuffs set it; the fixed-step integrator takes h = step_ratio / max_rate
        (:mod:`exo_human.trial`). ``states`` default: standing still with the cuffs unloaded.
        """
        if states is None:
            q = np.tile([-np.pi / 2, 0.0, np.pi / 2], 2)
            states = self.pack_state(self.settle_human(q[None]), q[None], np.zeros((1, 6)), np.zeros((1, 6)))
        X = self.check_state(states)
        worst = 0.0
        eps = 1e-6
        zero = np.zeros(6)
        for x in X:
            P = x + eps * np.eye(NX)
            M = x - eps * np.eye(NX)
            J = (self.derivative(P, zero) - self.derivative(M, zero)).T / (2 * eps)
            worst = max(worst, float(np.abs(np.linalg.eigvals(J)).max()))
        return worst


def chain_terms(plant: CoupledPlant, chain: int, q, qd):
    """M (N, 3, 3), C(q, qd) qd (N, 3) and G (N, 3) of one chain alone, in its own relative
    coordinates (the human's joint angles, or the exoskeleton's encoder angles), pelvis held.

    ``chain`` indexes :data:`CHAINS` (0 human left, 1 human right, 2 exo left, 3 exo right). The
    cuffs, joint torques and passive moments are not included: this is the chain's rigid-body
    dynamics, the part the tests compare with Pinocchio.
    """
    if chain not in range(4):
        raise ParameterError(f"chain: expected 0..3 ({', '.join(CHAINS)}), got {chain!r}")
    q = np.atleast_2d(np.asarray(q, float))
    qd = np.atleast_2d(np.asarray(qd, float))
    if q.shape[1:] != (3,) or qd.shape != q.shape:
        raise ShapeError(f"q, qd: expected shape (N, 3) each, got {q.shape} and {qd.shape}")
    th = q + plant._rel_offset[chain]
    phi = np.cumsum(th, axis=1)
    w = np.cumsum(qd, axis=1)
    D = {k: v[chain] for k, v in plant._D.items()}
    E = plant._E[chain]
    n = q.shape[0]
    A = np.empty((n, 3, 3))
    hb = np.zeros((n, 3))
    for j in range(3):
        for k in range(3):
            A[:, j, k] = D[(j, k)] * np.cos(phi[:, j] - phi[:, k])
            hb[:, j] += D[(j, k)] * np.sin(phi[:, j] - phi[:, k]) * w[:, k] ** 2
    G = plant.gravity * E * np.cos(phi)
    T = np.tril(np.ones((3, 3)))
    return T.T @ A @ T, hb @ T, G @ T
