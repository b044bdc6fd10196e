"""The coupled plant's compiled path (numba): the same arithmetic as
:meth:`exo_human.CoupledPlant.accelerations` and :meth:`~exo_human.CoupledPlant.cuff_forces`,
row by row in scalar loops; whole control periods of RK4 sub-steps in one call
(:func:`rk4_period`, the plant node's stepped plant); and the whole closed loop of
:func:`exo_human.trial.simulate_coupled` (:func:`run_rows`).

:func:`pack` flattens one :class:`~exo_human.CoupledPlant`'s constants into a float vector
(layout in :func:`pack`); every kernel takes it. The human's own effort (``human_effort`` x
:meth:`~exo_human.CoupledPlant.human_need`, a function of time only, the same for every row) is
evaluated by the caller at the RK4 stage times and passed in. The pelvis is held. The row
functions work in a scratch made once per row or call (:func:`scratch`), never allocating.

:func:`run_rows` is the coupled counterpart of the rigid engine (:mod:`exo_sim._kernel`): the rows
spread over the threads (``prange``); per control period the registered law
(:func:`exo_control.laws.registry.dispatch`: a law's code, parameter rows and state, its state
advanced once per update), the cuff forces and their metrics, the 100 Hz record, the RK4 sub-steps
and the divergence freeze, in the numpy loop's order of operations; the controller's reference and
the wearer's torque come from tables on the loop's time grid. Its cache is stamped with the laws'
sources (:data:`exo_dynamics.compiled.LOOP_SOURCES` lists this file).

Tested against the numpy path (``test/test_human_compiled.py``): accelerations and cuff forces
on random states to 1e-12 relative, whole closed-loop trials to 1e-9 rad, cuff metrics to 1e-8 N.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

from exo_control.laws.base import OUT_TAU, U_Q, U_QD, U_QDES, U_SIZE
from exo_control.laws.registry import dispatch
from exo_dynamics.compiled import JIT

# layout of the packed constants (4 chains: human_l, human_r, exo_l, exo_r; 3 links each)
_OFF, _A, _BASE, _CUFF, _D, _E = 0, 12, 24, 32, 56, 92
_KT, _KN, _CT, _CN, _DAMP = 104, 107, 110, 113, 116
_PASSIVE, _SCALE, _G = 122, 123, 124
SIZE = 125
DEG = 180.0 / math.pi


def pack(plant) -> np.ndarray:
    """The constants of ``plant`` (an exo_human.CoupledPlant) as a (125,) float vector:
    relative-angle offsets (4, 3), link lengths (4, 3), bases (4, 2), cuff points (4, 3, 2), D
    (4, 3, 3), E (4, 3), cuff k_t, k_n, c_t, c_n (3 each), joint damping (6), passive on (0/1),
    passive scale, gravity."""
    P = np.zeros(SIZE)
    P[_OFF:_A] = plant._rel_offset.reshape(12)
    P[_A:_BASE] = plant._a.reshape(12)
    P[_BASE:_CUFF] = plant._base.reshape(8)
    P[_CUFF:_D] = plant._cuff.reshape(24)
    D = np.empty((4, 3, 3))
    for (j, k), v in plant._D.items():
        D[:, j, k] = v
    P[_D:_E] = D.reshape(36)
    P[_E:_KT] = plant._E.reshape(12)
    P[_KT:_KN], P[_KN:_CT], P[_CT:_CN], P[_CN:_DAMP] = plant._kt, plant._kn, plant._ct, plant._cn
    P[_DAMP:_PASSIVE] = plant._damp
    P[_PASSIVE] = 1.0 if plant._passive else 0.0
    P[_SCALE] = plant.params.passive_scale
    P[_G] = plant.gravity
    return P


# one row's scratch (:func:`scratch`): planes of (4, 3) [chain, link]; the cuff deformations use
# the first two chains' rows (the sides)
_S, _C, _W, _RX, _RY, _JX, _JY, _VX, _VY, _PX, _PY, _PVX, _PVY, _TAU, _Q, _DT, _DN, _DDT, _DDN = range(19)
NW = 19


@nb.njit(**JIT)
def scratch():
    """One row's work space for :func:`_kin` / :func:`_accel` (made once per row, not per call)."""
    return np.empty((NW, 4, 3))


@nb.njit(**JIT)
def _passive(qh, qk, qa, scale):
    h = (qh + math.pi / 2) * DEG
    k = -qk * DEG
    a = -(qa - math.pi / 2) * DEG
    m_h = math.exp(1.4655 - 0.0034 * k - 0.0750 * h) - math.exp(1.3403 - 0.0226 * k + 0.0305 * h) + 8.072
    m_k = (math.exp(1.800 - 0.0460 * a - 0.0352 * k + 0.0217 * h)
           - math.exp(-3.971 - 0.0004 * a + 0.0495 * k - 0.0128 * h) - 4.820 + math.exp(2.220 - 0.150 * k))
    m_a = math.exp(2.1016 - 0.0843 * a - 0.0176 * k) - math.exp(-7.9763 + 0.1949 * a + 0.0008 * k) - 1.792
    return scale * m_h, -scale * m_k, -scale * m_a


@nb.njit(**JIT)
def _kin(P, x, W):
    """Per row x (24,), into the scratch W: sin/cos and rates of the absolute angles (4, 3), the
    cuff points' levers, and the cuff deformations and their rates (2 sides, 3 cuffs)."""
    for ch in range(4):
        phi = 0.0
        om = 0.0
        for j in range(3):
            phi += x[3 * ch + j] + P[_OFF + 3 * ch + j]
            om += x[12 + 3 * ch + j]
            W[_S, ch, j] = math.sin(phi)
            W[_C, ch, j] = math.cos(phi)
            W[_W, ch, j] = om
        W[_JX, ch, 0] = P[_BASE + 2 * ch]
        W[_JY, ch, 0] = P[_BASE + 2 * ch + 1]
        W[_VX, ch, 0] = 0.0
        W[_VY, ch, 0] = 0.0
        for j in range(2):
            a = P[_A + 3 * ch + j]
            W[_JX, ch, j + 1] = W[_JX, ch, j] + a * W[_C, ch, j]
            W[_JY, ch, j + 1] = W[_JY, ch, j] + a * W[_S, ch, j]
            W[_VX, ch, j + 1] = W[_VX, ch, j] - a * W[_W, ch, j] * W[_S, ch, j]
            W[_VY, ch, j + 1] = W[_VY, ch, j] + a * W[_W, ch, j] * W[_C, ch, j]
        for j in range(3):
            rx = P[_CUFF + 6 * ch + 2 * j]
            ry = P[_CUFF + 6 * ch + 2 * j + 1]
            Rx = rx * W[_C, ch, j] - ry * W[_S, ch, j]
            Ry = rx * W[_S, ch, j] + ry * W[_C, ch, j]
            W[_RX, ch, j] = Rx
            W[_RY, ch, j] = Ry
            W[_PX, ch, j] = W[_JX, ch, j] + Rx
            W[_PY, ch, j] = W[_JY, ch, j] + Ry
            W[_PVX, ch, j] = W[_VX, ch, j] - W[_W, ch, j] * Ry
            W[_PVY, ch, j] = W[_VY, ch, j] + W[_W, ch, j] * Rx
    for sd in range(2):
        for j in range(3):
            dx = W[_PX, 2 + sd, j] - W[_PX, sd, j]
            dy = W[_PY, 2 + sd, j] - W[_PY, sd, j]
            dvx = W[_PVX, 2 + sd, j] - W[_PVX, sd, j]
            dvy = W[_PVY, 2 + sd, j] - W[_PVY, sd, j]
            ux = W[_C, sd, j]
            uy = W[_S, sd, j]
            wh = W[_W, sd, j]
            d_t = dx * ux + dy * uy
            d_n = -dx * uy + dy * ux
            W[_DT, sd, j] = d_t
            W[_DN, sd, j] = d_n
            W[_DDT, sd, j] = dvx * ux + dvy * uy + wh * d_n
            W[_DDN, sd, j] = -dvx * uy + dvy * ux - wh * d_t


@nb.njit(**JIT)
def _forces(P, W, F):
    """F (6, 2) = each cuff's force on the human [tangential, normal], N, from :func:`_kin`'s W."""
    for sd in range(2):
        for j in range(3):
            F[3 * sd + j, 0] = P[_KT + j] * W[_DT, sd, j] + P[_CT + j] * W[_DDT, sd, j]
            F[3 * sd + j, 1] = P[_KN + j] * W[_DN, sd, j] + P[_CN + j] * W[_DDN, sd, j]


@nb.njit(**JIT)
def _accel(P, x, tau_exo, need, out, W):
    """qdd (12,) [human (6), exo (6)] of one row x (24,) under tau_exo (6,) and the human's own
    torque need (6,) (already x human_effort), into ``out``; W: the row's scratch."""
    _kin(P, x, W)
    passive = P[_PASSIVE] > 0
    for sd in range(2):
        b = 3 * sd
        if passive:
            th0, th1, th2 = _passive(x[b], x[b + 1], x[b + 2], P[_SCALE])
        else:
            th0, th1, th2 = 0.0, 0.0, 0.0
        W[_TAU, sd, 0] = th0 - P[_DAMP + b] * x[12 + b] + need[b]
        W[_TAU, sd, 1] = th1 - P[_DAMP + b + 1] * x[13 + b] + need[b + 1]
        W[_TAU, sd, 2] = th2 - P[_DAMP + b + 2] * x[14 + b] + need[b + 2]
        for j in range(3):
            W[_TAU, 2 + sd, j] = tau_exo[b + j]
    for ch in range(4):
        for j in range(3):
            W[_Q, ch, j] = W[_TAU, ch, j] - (W[_TAU, ch, j + 1] if j < 2 else 0.0)
    for sd in range(2):
        for j in range(3):
            f_t = P[_KT + j] * W[_DT, sd, j] + P[_CT + j] * W[_DDT, sd, j]
            f_n = P[_KN + j] * W[_DN, sd, j] + P[_CN + j] * W[_DDN, sd, j]
            ux = W[_C, sd, j]
            uy = W[_S, sd, j]
            Fx = -(f_t * ux - f_n * uy)
            Fy = -(f_t * uy + f_n * ux)
            for side in range(2):  # the human chain (-F), then the exoskeleton's (+F)
                ch = sd + 2 * side
                sign = -1.0 if side == 0 else 1.0
                FX = sign * Fx
                FY = sign * Fy
                W[_Q, ch, j] += FX * (-W[_RY, ch, j]) + FY * W[_RX, ch, j]
                for l in range(j):
                    W[_Q, ch, l] += P[_A + 3 * ch + l] * (-FX * W[_S, ch, l] + FY * W[_C, ch, l])
            W[_Q, sd, j] -= f_t * W[_DN, sd, j] - f_n * W[_DT, sd, j]
    g = P[_G]
    for ch in range(4):
        for j in range(3):
            W[_Q, ch, j] -= P[_E + 3 * ch + j] * (g * W[_C, ch, j])
        b = _D + 9 * ch
        D00, D11, D22 = P[b], P[b + 4], P[b + 8]
        D01, D02, D12 = P[b + 1], P[b + 2], P[b + 5]
        s0, s1, s2 = W[_S, ch, 0], W[_S, ch, 1], W[_S, ch, 2]
        c0, c1, c2 = W[_C, ch, 0], W[_C, ch, 1], W[_C, ch, 2]
        s12 = s0 * c1 - c0 * s1
        s13 = s0 * c2 - c0 * s2
        s23 = s1 * c2 - c1 * s2
        c12 = c0 * c1 + s0 * s1
        c13 = c0 * c2 + s0 * s2
        c23 = c1 * c2 + s1 * s2
        w1 = W[_W, ch, 0] ** 2
        w2 = W[_W, ch, 1] ** 2
        w3 = W[_W, ch, 2] ** 2
        r1 = W[_Q, ch, 0] - (D01 * s12 * w2 + D02 * s13 * w3)
        r2 = W[_Q, ch, 1] - (-D01 * s12 * w1 + D12 * s23 * w3)
        r3 = W[_Q, ch, 2] - (-D02 * s13 * w1 - D12 * s23 * w2)
        m12 = D01 * c12
        m13 = D02 * c13
        m23 = D12 * c23
        A11 = D11 * D22 - m23 * m23
        A12 = m13 * m23 - m12 * D22
        A13 = m12 * m23 - m13 * D11
        A22 = D00 * D22 - m13 * m13
        A23 = m12 * m13 - D00 * m23
        A33 = D00 * D11 - m12 * m12
        inv = 1.0 / (D00 * A11 + m12 * A12 + m13 * A13)
        p1 = (A11 * r1 + A12 * r2 + A13 * r3) * inv
        p2 = (A12 * r1 + A22 * r2 + A23 * r3) * inv
        p3 = (A13 * r1 + A23 * r2 + A33 * r3) * inv
        # out: human_l (0:3), human_r (3:6), exo_l (6:9), exo_r (9:12)
        out[3 * ch] = p1
        out[3 * ch + 1] = p2 - p1
        out[3 * ch + 2] = p3 - p2


@nb.njit(**JIT)
def accelerations_rows(P, X, TAU, NEED, OUT):
    """OUT (N, 12) = the accelerations of every row of X (N, 24) under TAU (N, 6), NEED (6,)."""
    W = scratch()
    for r in range(X.shape[0]):
        _accel(P, X[r], TAU[r], NEED, OUT[r], W)


@nb.njit(**JIT)
def cuff_forces_rows(P, X, OUT):
    """OUT (N, 6, 2) = each cuff's force on the human [tangential, normal], N (CUFF_NAMES order)."""
    W = scratch()
    for r in range(X.shape[0]):
        _kin(P, X[r], W)
        _forces(P, W, OUT[r])


@nb.njit(**JIT)
def _rk4_step(P, x, tau, h, need, K, acc, W):
    """One classical RK4 step of h of the row x (24,) in place, under the held tau (6,); need
    (3, 6) the human's own torque at the stage times t, t + h/2, t + h; K (5, 24) stage scratch
    (k1..k4, the stage state), acc (12,). The numpy loop's order of operations."""
    y = K[4]
    for st in range(4):
        src = x if st == 0 else y
        _accel(P, src, tau, need[(st + 1) // 2], acc, W)
        k = K[st]
        for m in range(12):
            k[m] = src[12 + m]
            k[12 + m] = acc[m]
        if st < 3:
            wh = 0.5 * h if st < 2 else h
            for m in range(24):
                y[m] = x[m] + wh * k[m]
    h6 = h / 6
    for m in range(24):
        x[m] = x[m] + h6 * (K[0, m] + 2 * K[1, m] + 2 * K[2, m] + K[3, m])


@nb.njit(**JIT)
def rk4_period(P, X, TAU, h, sub, NEED, ALIVE, XN):
    """``sub`` classical RK4 steps of h on every row of X (N, 24) under the held TAU (N, 6): XN.
    NEED (sub, 3, 6): the human's own torque at each step's stage times t, t + h/2, t + h. Rows
    not ALIVE stay where they are."""
    K = np.empty((5, 24))
    acc = np.empty(12)
    W = scratch()
    for r in range(X.shape[0]):
        for m in range(24):
            XN[r, m] = X[r, m]
        if not ALIVE[r]:
            continue
        for i in range(sub):
            _rk4_step(P, XN[r], TAU[r], h, NEED[i], K, acc, W)


# ------------------------------------------------------------------------ the whole loop
class Plan(NamedTuple):
    """How :func:`run_rows` runs the loop: RK4 step ``h`` s, ``sub`` steps per control period,
    ``per_out`` periods per output sample, ``k_samples`` samples; the law's state step ``law_dt``
    (the control period), s; the divergence thresholds ``err_max`` rad, ``rate_max`` rad/s."""

    h: float
    sub: int
    per_out: int
    k_samples: int
    law_dt: float
    err_max: float
    rate_max: float


class Law(NamedTuple):
    """The registered law ``code`` (:data:`exo_control.laws.registry.LAWS`), its parameter rows
    ``params`` (N, P) and initial states ``x0`` (N, S)."""

    code: int
    params: np.ndarray
    x0: np.ndarray


class Tables(NamedTuple):
    """What depends on time only, on the loop's grid: ``ctrl`` (U + 1, R, 18) the reference's
    q_d, qd_d, qdd_d at each control update t = u sub h (R columns, ``ctrl_row`` (N,) each row's),
    ``need`` (S, 3, 6) the human's own torque (x human_effort) at each RK4 step's stage times."""

    ctrl: np.ndarray
    ctrl_row: np.ndarray
    need: np.ndarray


class Outputs(NamedTuple):
    """Written (prefilled with NaN): (N, K, 6) ``q_exo``, ``qd_exo``, ``q_human``, ``qd_human``,
    ``tau``, ``q_d``, ``qd_d``; ``cuff`` (N, K, 6, 2); ``rms``, ``peak`` (N, 6, 2) over every
    control period (rows that never diverge); ``diverged_at`` (N,) s."""

    q_exo: np.ndarray
    qd_exo: np.ndarray
    q_human: np.ndarray
    qd_human: np.ndarray
    tau: np.ndarray
    q_d: np.ndarray
    qd_d: np.ndarray
    cuff: np.ndarray
    rms: np.ndarray
    peak: np.ndarray
    diverged_at: np.ndarray


@nb.njit(parallel=True, **JIT)
def run_rows(plan, P, X0, law, tabs, out):
    """The closed loop of :func:`exo_human.trial.simulate_coupled` on every row of X0 (N, 24)
    (the rows spread over the threads)."""
    for r in nb.prange(X0.shape[0]):
        _run_row(r, plan, P, X0, law, tabs, out)


@nb.njit(**JIT)
def _run_row(r, plan, P, X0, law, tabs, out):
    """One row, in the numpy loop's order: per control period the law on the encoders (its state
    advanced once), the cuff forces and their metrics, the record at a sample, ``sub`` RK4 steps
    under the held torque, the divergence check (frozen: the row stops, its record NaN on)."""
    x = X0[r].copy()
    K = np.empty((5, 24))
    acc = np.empty(12)
    W = scratch()
    F = np.empty((6, 2))
    sq = np.zeros((6, 2))
    pk = np.zeros((6, 2))
    u_in = np.zeros(U_SIZE)
    lout = np.zeros((4, 6))
    lx = law.x0[r].copy()
    lxn = law.x0[r].copy()
    lp = law.params[r]
    tau = np.zeros(6)
    cr = tabs.ctrl_row[r]
    h = plan.h
    step = 0
    u = 0
    periods = 0
    for k in range(plan.k_samples):
        for c in range(plan.per_out):
            ref = tabs.ctrl[u, cr]
            for j in range(6):
                u_in[U_Q + j] = x[6 + j]
                u_in[U_QD + j] = x[18 + j]
            for j in range(18):
                u_in[U_QDES + j] = ref[j]
            dispatch(law.code, lp, lx, step * h, plan.law_dt, u_in, False, lout, lxn)
            for i in range(lx.shape[0]):
                lx[i] = lxn[i]
            for j in range(6):
                tau[j] = lout[OUT_TAU, j]
            _kin(P, x, W)
            _forces(P, W, F)
            for i in range(6):
                for m in range(2):
                    f = F[i, m]
                    sq[i, m] += f * f
                    pk[i, m] = max(pk[i, m], abs(f))
            periods += 1
            if c == 0:
                for j in range(6):
                    out.q_exo[r, k, j] = x[6 + j]
                    out.qd_exo[r, k, j] = x[18 + j]
                    out.q_human[r, k, j] = x[j]
                    out.qd_human[r, k, j] = x[12 + j]
                    out.tau[r, k, j] = tau[j]
                    out.q_d[r, k, j] = ref[j]
                    out.qd_d[r, k, j] = ref[6 + j]
                for i in range(6):
                    out.cuff[r, k, i, 0] = F[i, 0]
                    out.cuff[r, k, i, 1] = F[i, 1]
                if k == plan.k_samples - 1:
                    break
            for i in range(plan.sub):
                _rk4_step(P, x, tau, h, tabs.need[step], K, acc, W)
                step += 1
            u += 1
            q_d = tabs.ctrl[u, cr]
            bad = False
            e = 0.0
            rate = 0.0
            for m in range(24):
                if not math.isfinite(x[m]):
                    bad = True
            for j in range(6):
                e = max(e, abs(q_d[j] - x[6 + j]), abs(q_d[j] - x[j]))
            for m in range(12):
                rate = max(rate, abs(x[12 + m]))
            if bad or not (e <= plan.err_max and rate <= plan.rate_max):
                out.diverged_at[r] = step * h   # frozen: the record stays NaN from here on
                return
    for i in range(6):
        for m in range(2):
            out.rms[r, i, m] = math.sqrt(sq[i, m] / max(periods, 1))
            out.peak[r, i, m] = pk[i, m]


class CompiledCoupled:
    """The compiled path of one :class:`~exo_human.CoupledPlant` (same results as its numpy
    methods, module docstring).

    Parameters
    ----------
    plant : CoupledPlant
    """

    def __init__(self, plant):
        self.plant = plant
        self.P = pack(plant)
        self.effort = float(plant.params.human_effort)

    def need(self, t: float) -> np.ndarray:
        """human_effort x the human's need at t, (6,) (zeros for a passive wearer)."""
        if self.effort <= 0:
            return np.zeros(6)
        return self.effort * self.plant.human_need(t, 1)[0]

    def need_table(self, steps: int, h: float) -> np.ndarray:
        """human_effort x the human's need at the stage times t, t + h/2, t + h of RK4 steps
        t = i h, i = 0 .. steps - 1: (steps, 3, 6) N m (zeros for a passive wearer). The same
        times, and numbers, as :meth:`need` at each stage; the reference is evaluated once per
        distinct time and the inverse dynamics in one vectorised call."""
        out = np.zeros((max(steps, 1), 3, 6))
        if self.effort <= 0 or steps <= 0:
            return out
        t0 = np.arange(steps) * h
        times = np.stack([t0, t0 + 0.5 * h, t0 + h], axis=1)         # (steps, 3), the loop's own floats
        uniq, inverse = np.unique(times.reshape(-1), return_inverse=True)
        ref = np.empty((3, len(uniq), 6))
        for i, t in enumerate(uniq):
            for j, v in enumerate(self.plant.reference(float(t))):
                ref[j, i] = v   # (6,): the one gait the wearer follows, as human_need takes it
        need = self.effort * self.plant.human_need_along(ref[0], ref[1], ref[2])
        return np.ascontiguousarray(need[inverse.reshape(-1)].reshape(steps, 3, 6))

    def accelerations(self, x, tau_exo, t: float = 0.0) -> np.ndarray:
        X = np.ascontiguousarray(self.plant.check_state(x), dtype=float)
        tau = np.ascontiguousarray(np.broadcast_to(np.asarray(tau_exo, float), (X.shape[0], 6)))
        out = np.empty((X.shape[0], 12))
        accelerations_rows(self.P, X, tau, self.need(t), out)
        return out

    def cuff_forces(self, x) -> np.ndarray:
        X = np.ascontiguousarray(self.plant.check_state(x), dtype=float)
        out = np.empty((X.shape[0], 6, 2))
        cuff_forces_rows(self.P, X, out)
        return out

    def period(self, x, tau, step: int, h: float, sub: int, alive) -> np.ndarray:
        """x after ``sub`` RK4 steps of h from the time step x h (the numpy loop's stage times)."""
        need = np.zeros((sub, 3, 6))
        if self.effort > 0:
            for i in range(sub):
                t = (step + i) * h
                need[i, 0], need[i, 1], need[i, 2] = self.need(t), self.need(t + 0.5 * h), self.need(t + h)
        X = np.ascontiguousarray(x, dtype=float)
        out = np.empty_like(X)
        rk4_period(self.P, X, np.ascontiguousarray(tau, dtype=float), float(h), int(sub), need,
                   np.ascontiguousarray(alive, dtype=np.bool_), out)
        return out
