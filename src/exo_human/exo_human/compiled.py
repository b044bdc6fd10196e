"""The coupled plant's compiled path (numba): the same arithmetic as
:meth:`exo_human.CoupledPlant.accelerations` and :meth:`~exo_human.CoupledPlant.cuff_forces`,
row by row in scalar loops, and whole control periods of RK4 sub-steps in one call.

:func:`pack` flattens one :class:`~exo_human.CoupledPlant`'s constants into a float vector
(layout in :func:`pack`); :func:`accelerations_rows`, :func:`cuff_forces_rows` and
:func:`rk4_period` take it. The human's own effort (``human_effort`` x
:meth:`~exo_human.CoupledPlant.human_need`, a function of time only, the same for every row) is
evaluated by the caller at the RK4 stage times and passed in. The pelvis is held.

Tested against the numpy path (``test/test_human_compiled.py``): accelerations and cuff forces
on random states to 1e-12 relative, whole closed-loop trials to 1e-9 rad.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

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


@nb.njit(**JIT)
def _passive(qh, qk, qa, scale, out, at):
    h = (qh + math.pi / 2) * DEG
    k = -qk * DEG
    a = -(qa - math.pi / 2) * DEG
    m_h = math.exp(1.4655 - 0.0034 * k - 0.0750 * h) - math.exp(1.3403 - 0.0226 * k + 0.0305 * h) + 8.072
    m_k = (math.exp(1.800 - 0.0460 * a - 0.0352 * k + 0.0217 * h)
           - math.exp(-3.971 - 0.0004 * a + 0.0495 * k - 0.0128 * h) - 4.820 + math.exp(2.220 - 0.150 * k))
    m_a = math.exp(2.1016 - 0.0843 * a - 0.0176 * k) - math.exp(-7.9763 + 0.1949 * a + 0.0008 * k) - 1.792
    out[at] = scale * m_h
    out[at + 1] = -scale * m_k
    out[at + 2] = -scale * m_a


@nb.njit(**JIT)
def _kin(P, x, s, c, w, Rx, Ry, dt_, dn_, ddt, ddn):
    """Per row: sin/cos and rates of the absolute angles (4, 3), the cuff points' levers, and the
    cuff deformations and their rates (2 sides, 3 cuffs)."""
    jx = np.empty((4, 3))
    jy = np.empty((4, 3))
    vx = np.empty((4, 3))
    vy = np.empty((4, 3))
    px = np.empty((4, 3))
    py = np.empty((4, 3))
    pvx = np.empty((4, 3))
    pvy = np.empty((4, 3))
    for ch in range(4):
        phi = 0.0
        om = 0.0
        for j in range(3):
            phi += x[3 * ch + j] + P[_OFF + 3 * ch + j]
            om += x[12 + 3 * ch + j]
            s[ch, j] = math.sin(phi)
            c[ch, j] = math.cos(phi)
            w[ch, j] = om
        jx[ch, 0] = P[_BASE + 2 * ch]
        jy[ch, 0] = P[_BASE + 2 * ch + 1]
        vx[ch, 0] = 0.0
        vy[ch, 0] = 0.0
        for j in range(2):
            a = P[_A + 3 * ch + j]
            jx[ch, j + 1] = jx[ch, j] + a * c[ch, j]
            jy[ch, j + 1] = jy[ch, j] + a * s[ch, j]
            vx[ch, j + 1] = vx[ch, j] - a * w[ch, j] * s[ch, j]
            vy[ch, j + 1] = vy[ch, j] + a * w[ch, j] * c[ch, j]
        for j in range(3):
            rx = P[_CUFF + 6 * ch + 2 * j]
            ry = P[_CUFF + 6 * ch + 2 * j + 1]
            Rx[ch, j] = rx * c[ch, j] - ry * s[ch, j]
            Ry[ch, j] = rx * s[ch, j] + ry * c[ch, j]
            px[ch, j] = jx[ch, j] + Rx[ch, j]
            py[ch, j] = jy[ch, j] + Ry[ch, j]
            pvx[ch, j] = vx[ch, j] - w[ch, j] * Ry[ch, j]
            pvy[ch, j] = vy[ch, j] + w[ch, j] * Rx[ch, j]
    for sd in range(2):
        for j in range(3):
            dx = px[2 + sd, j] - px[sd, j]
            dy = py[2 + sd, j] - py[sd, j]
            dvx = pvx[2 + sd, j] - pvx[sd, j]
            dvy = pvy[2 + sd, j] - pvy[sd, j]
            ux = c[sd, j]
            uy = s[sd, j]
            wh = w[sd, j]
            d_t = dx * ux + dy * uy
            d_n = -dx * uy + dy * ux
            dt_[sd, j] = d_t
            dn_[sd, j] = d_n
            ddt[sd, j] = dvx * ux + dvy * uy + wh * d_n
            ddn[sd, j] = -dvx * uy + dvy * ux - wh * d_t


@nb.njit(**JIT)
def _accel_row(P, x, tau_exo, need, out):
    """qdd (12,) [human (6), exo (6)] of one row x (24,) under tau_exo (6,) and the human's own
    torque need (6,) (already x human_effort)."""
    s = np.empty((4, 3))
    c = np.empty((4, 3))
    w = np.empty((4, 3))
    Rx = np.empty((4, 3))
    Ry = np.empty((4, 3))
    d_t = np.empty((2, 3))
    d_n = np.empty((2, 3))
    dd_t = np.empty((2, 3))
    dd_n = np.empty((2, 3))
    _kin(P, x, s, c, w, Rx, Ry, d_t, d_n, dd_t, dd_n)
    tau = np.empty((4, 3))
    th = np.empty(6)
    if P[_PASSIVE] > 0:
        _passive(x[0], x[1], x[2], P[_SCALE], th, 0)
        _passive(x[3], x[4], x[5], P[_SCALE], th, 3)
    else:
        th[:] = 0.0
    for i in range(6):
        tau[i // 3, i % 3] = th[i] - P[_DAMP + i] * x[12 + i] + need[i]
        tau[2 + i // 3, i % 3] = tau_exo[i]
    Q = np.empty((4, 3))
    for ch in range(4):
        for j in range(3):
            Q[ch, j] = tau[ch, j] - (tau[ch, j + 1] if j < 2 else 0.0)
    for sd in range(2):
        for j in range(3):
            f_t = P[_KT + j] * d_t[sd, j] + P[_CT + j] * dd_t[sd, j]
            f_n = P[_KN + j] * d_n[sd, j] + P[_CN + j] * dd_n[sd, j]
            ux = c[sd, j]
            uy = s[sd, j]
            Fx = -(f_t * ux - f_n * uy)
            Fy = -(f_t * uy + f_n * ux)
            for ch, sign in ((sd, -1.0), (2 + sd, 1.0)):
                FX = sign * Fx
                FY = sign * Fy
                Q[ch, j] += FX * (-Ry[ch, j]) + FY * Rx[ch, j]
                for l in range(j):
                    Q[ch, l] += P[_A + 3 * ch + l] * (-FX * s[ch, l] + FY * c[ch, l])
            Q[sd, j] -= f_t * d_n[sd, j] - f_n * d_t[sd, j]
    g = P[_G]
    for ch in range(4):
        for j in range(3):
            Q[ch, j] -= P[_E + 3 * ch + j] * (g * c[ch, j])
        b = _D + 9 * ch
        D00, D11, D22 = P[b], P[b + 4], P[b + 8]
        D01, D02, D12 = P[b + 1], P[b + 2], P[b + 5]
        s12 = s[ch, 0] * c[ch, 1] - c[ch, 0] * s[ch, 1]
        s13 = s[ch, 0] * c[ch, 2] - c[ch, 0] * s[ch, 2]
        s23 = s[ch, 1] * c[ch, 2] - c[ch, 1] * s[ch, 2]
        c12 = c[ch, 0] * c[ch, 1] + s[ch, 0] * s[ch, 1]
        c13 = c[ch, 0] * c[ch, 2] + s[ch, 0] * s[ch, 2]
        c23 = c[ch, 1] * c[ch, 2] + s[ch, 1] * s[ch, 2]
        w1 = w[ch, 0] ** 2
        w2 = w[ch, 1] ** 2
        w3 = w[ch, 2] ** 2
        r1 = Q[ch, 0] - (D01 * s12 * w2 + D02 * s13 * w3)
        r2 = Q[ch, 1] - (-D01 * s12 * w1 + D12 * s23 * w3)
        r3 = Q[ch, 2] - (-D02 * s13 * w1 - D12 * s23 * w2)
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
    for r in range(X.shape[0]):
        _accel_row(P, X[r], TAU[r], NEED, OUT[r])


@nb.njit(**JIT)
def cuff_forces_rows(P, X, OUT):
    """OUT (N, 6, 2) = each cuff's force on the human [tangential, normal], N (CUFF_NAMES order)."""
    s = np.empty((4, 3))
    c = np.empty((4, 3))
    w = np.empty((4, 3))
    Rx = np.empty((4, 3))
    Ry = np.empty((4, 3))
    d_t = np.empty((2, 3))
    d_n = np.empty((2, 3))
    dd_t = np.empty((2, 3))
    dd_n = np.empty((2, 3))
    for r in range(X.shape[0]):
        _kin(P, X[r], s, c, w, Rx, Ry, d_t, d_n, dd_t, dd_n)
        for sd in range(2):
            for j in range(3):
                OUT[r, 3 * sd + j, 0] = P[_KT + j] * d_t[sd, j] + P[_CT + j] * dd_t[sd, j]
                OUT[r, 3 * sd + j, 1] = P[_KN + j] * d_n[sd, j] + P[_CN + j] * dd_n[sd, j]


@nb.njit(**JIT)
def rk4_period(P, X, TAU, h, sub, NEED, ALIVE, XN):
    """``sub`` classical RK4 steps of h on every row of X (N, 24) under the held TAU (N, 6): XN.
    NEED (sub, 3, 6): the human's own torque at each step's stage times t, t + h/2, t + h. Rows
    not ALIVE stay where they are."""
    n = X.shape[0]
    k1 = np.empty(24)
    k2 = np.empty(24)
    k3 = np.empty(24)
    k4 = np.empty(24)
    y = np.empty(24)
    acc = np.empty(12)
    for r in range(n):
        x = X[r].copy()
        if not ALIVE[r]:
            XN[r] = x
            continue
        for i in range(sub):
            _accel_row(P, x, TAU[r], NEED[i, 0], acc)
            for m in range(12):
                k1[m] = x[12 + m]
                k1[12 + m] = acc[m]
            for m in range(24):
                y[m] = x[m] + 0.5 * h * k1[m]
            _accel_row(P, y, TAU[r], NEED[i, 1], acc)
            for m in range(12):
                k2[m] = y[12 + m]
                k2[12 + m] = acc[m]
            for m in range(24):
                y[m] = x[m] + 0.5 * h * k2[m]
            _accel_row(P, y, TAU[r], NEED[i, 1], acc)
            for m in range(12):
                k3[m] = y[12 + m]
                k3[12 + m] = acc[m]
            for m in range(24):
                y[m] = x[m] + h * k3[m]
            _accel_row(P, y, TAU[r], NEED[i, 2], acc)
            for m in range(12):
                k4[m] = y[12 + m]
                k4[12 + m] = acc[m]
            for m in range(24):
                x[m] = x[m] + h / 6 * (k1[m] + 2 * k2[m] + 2 * k3[m] + k4[m])
        XN[r] = x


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
