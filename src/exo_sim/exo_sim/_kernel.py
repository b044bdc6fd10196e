"""The closed loop of :mod:`exo_sim.simulate`, compiled (numba): one row after another, both cores.

Private; :mod:`exo_sim.fast` prepares the inputs (tables of the references on the loop's own time
grid, per-row parameters) and checks the result. The arithmetic is the numpy reference path's
(:mod:`exo_dynamics._closed_form`, :mod:`exo_dynamics.legs`, :mod:`exo_control.laws`,
:func:`exo_sim.simulate.rk4_step`) written out on scalars in the same order of operations, so the
two paths agree to rounding (the tests ask 1e-9; measured ~1e-13). Every row is independent:
``prange`` spreads the rows over the threads.

Parameter rows ``P`` (19,): g, then the left and the right leg's
:class:`exo_dynamics._closed_form.LegConstants` (D11, D22, D33, D12, D13, D23, E1, E2, E3).
Law codes: 0 PD, 1 PD+G, 2 CT (:data:`LAW_CODES`).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

LAW_CODES = {"pd": 0, "pd_g": 1, "ct": 2}
_JIT = dict(cache=True, nogil=True, error_model="numpy")


@nb.njit(**_JIT)
def _leg_geometry(P, o, qh, qk, qa):
    """Leg block of M (6 upper entries), the x0 / y0 columns and the trig, as _closed_form."""
    D11, D22, D33, D12, D13, D23 = P[o], P[o + 1], P[o + 2], P[o + 3], P[o + 4], P[o + 5]
    E1, E2, E3 = P[o + 6], P[o + 7], P[o + 8]
    p1 = qh
    p2 = p1 + qk
    p3 = p2 + qa
    s1, c1, s2, c2, s3, c3 = math.sin(p1), math.cos(p1), math.sin(p2), math.cos(p2), math.sin(p3), math.cos(p3)
    A12 = D12 * (c1 * c2 + s1 * s2)
    A13 = D13 * (c1 * c3 + s1 * s3)
    A23 = D23 * (c2 * c3 + s2 * s3)
    M23 = A23 + D33
    M22 = D22 + A23 + M23
    M13 = A13 + M23
    M12 = A12 + A13 + M22
    M11 = D11 + A12 + A12 + A13 + A13 + M22
    X3 = -E3 * s3
    X2 = X3 - E2 * s2
    X1 = X2 - E1 * s1
    Y3 = E3 * c3
    Y2 = Y3 + E2 * c2
    Y1 = Y2 + E1 * c1
    return (M11, M12, M13, M22, M23, D33), (X1, X2, X3), (Y1, Y2, Y3), (s1, c1, s2, c2, s3, c3)


@nb.njit(**_JIT)
def _leg_bias(P, o, tr, qd_hip, qd_knee, qd_ankle):
    """(H1, H2, H3): the leg's C(q, qd) qd, as _closed_form.leg_bias."""
    D12, D13, D23 = P[o + 3], P[o + 4], P[o + 5]
    s1, c1, s2, c2, s3, c3 = tr
    w1 = qd_hip
    w2 = w1 + qd_knee
    w3 = w2 + qd_ankle
    w1s, w2s, w3s = w1 * w1, w2 * w2, w3 * w3
    P12 = D12 * (s1 * c2 - c1 * s2)
    P13 = D13 * (s1 * c3 - c1 * s3)
    P23 = D23 * (s2 * c3 - c2 * s3)
    H3 = -P13 * w1s - P23 * w2s
    H2 = P23 * w3s - P12 * w1s + H3
    H1 = P12 * w2s + P13 * w3s + H2
    return H1, H2, H3


@nb.njit(**_JIT)
def _solve3(M, r1, r2, r3):
    a, b, c, d, e, f = M
    A11 = d * f - e * e
    A12 = c * e - b * f
    A13 = b * e - c * d
    A22 = a * f - c * c
    A23 = b * c - a * e
    A33 = a * d - b * b
    inv_det = 1.0 / (a * A11 + b * A12 + c * A13)
    return ((A11 * r1 + A12 * r2 + A13 * r3) * inv_det,
            (A12 * r1 + A22 * r2 + A23 * r3) * inv_det,
            (A13 * r1 + A23 * r2 + A33 * r3) * inv_det)


@nb.njit(**_JIT)
def _forward(P, arm, q, v, tau, pelvis, p0, p1, out):
    """qdd (into ``out``) of the plant: LegDynamics.forward with the armature on M's diagonal."""
    g = P[0]
    for leg in range(2):
        o = 1 + 9 * leg
        j = 3 * leg
        M, X, Y, tr = _leg_geometry(P, o, q[j], q[j + 1], q[j + 2])
        H = _leg_bias(P, o, tr, v[j], v[j + 1], v[j + 2])
        r1 = tau[j] - H[0] - g * Y[0]
        r2 = tau[j + 1] - H[1] - g * Y[1]
        r3 = tau[j + 2] - H[2] - g * Y[2]
        if pelvis:
            r1 = r1 - X[0] * p0 - Y[0] * p1
            r2 = r2 - X[1] * p0 - Y[1] * p1
            r3 = r3 - X[2] * p0 - Y[2] * p1
        Ma = (M[0] + arm[j], M[1], M[2], M[3] + arm[j + 1], M[4], M[5] + arm[j + 2])
        x1, x2, x3 = _solve3(Ma, r1, r2, r3)
        out[j], out[j + 1], out[j + 2] = x1, x2, x3


@nb.njit(**_JIT)
def _inverse(P, q, v, qdd, pelvis, p0, p1, out):
    """tau (into ``out``) = M qdd + C qd + G [+ M_ab qdd_b]: LegDynamics.inverse."""
    g = P[0]
    for leg in range(2):
        o = 1 + 9 * leg
        j = 3 * leg
        M, X, Y, tr = _leg_geometry(P, o, q[j], q[j + 1], q[j + 2])
        H = _leg_bias(P, o, tr, v[j], v[j + 1], v[j + 2])
        a, b, c, d, e, f = M
        x0, x1, x2 = qdd[j], qdd[j + 1], qdd[j + 2]
        Ma = (a * x0 + b * x1 + c * x2, b * x0 + d * x1 + e * x2, c * x0 + e * x1 + f * x2)
        for i in range(3):
            extra = X[i] * p0 + Y[i] * p1 if pelvis else 0.0
            out[j + i] = Ma[i] + H[i] + g * Y[i] + extra


@nb.njit(**_JIT)
def _gravity(P, q, sign, out):
    """sign * G_a(q) into ``out`` (LegDynamics.gravity: g times the y0 column)."""
    g = P[0]
    for leg in range(2):
        o = 1 + 9 * leg
        j = 3 * leg
        _, _, Y, _ = _leg_geometry(P, o, q[j], q[j + 1], q[j + 2])
        for i in range(3):
            out[j + i] = g * Y[i] if sign == 1.0 else -(g * Y[i])


@nb.njit(**_JIT)
def _mass_times(P, q, x, out):
    """M_aa(q) x into ``out`` (the einsum of ComputedTorque._feedback over the 6x6 block matrix)."""
    for leg in range(2):
        o = 1 + 9 * leg
        j = 3 * leg
        M, _, _, _ = _leg_geometry(P, o, q[j], q[j + 1], q[j + 2])
        a, b, c, d, e, f = M
        # the 6x6 row has zeros for the other leg: adding them is exact, the order of the rest kept
        if leg == 0:
            out[0] = a * x[0] + b * x[1] + c * x[2] + 0.0 * x[3] + 0.0 * x[4] + 0.0 * x[5]
            out[1] = b * x[0] + d * x[1] + e * x[2] + 0.0 * x[3] + 0.0 * x[4] + 0.0 * x[5]
            out[2] = c * x[0] + e * x[1] + f * x[2] + 0.0 * x[3] + 0.0 * x[4] + 0.0 * x[5]
        else:
            out[3] = 0.0 * x[0] + 0.0 * x[1] + 0.0 * x[2] + a * x[3] + b * x[4] + c * x[5]
            out[4] = 0.0 * x[0] + 0.0 * x[1] + 0.0 * x[2] + b * x[3] + d * x[4] + e * x[5]
            out[5] = 0.0 * x[0] + 0.0 * x[1] + 0.0 * x[2] + c * x[3] + e * x[4] + f * x[5]


@nb.njit(**_JIT)
def _law(code, sign, C, kp, kd, lim, q, v, qd_, qdd_d, pelvis, p0, p1, want_parts,
         tau, ff, fb, tmp, tmp2):
    """The law's torque into ``tau`` (ControlLaw.__call__) and, if ``want_parts``, its
    feed-forward and feedback parts into ``ff``, ``fb`` (ControlLaw.parts). ``qd_`` (12,):
    q_d then qd_d of the reference as the controller sees it."""
    saturated = False
    for j in range(6):
        if lim[j] > 0.0:
            saturated = True
    if code == 2:
        for j in range(6):
            tmp[j] = qdd_d[j] + kp[j] * (qd_[j] - q[j]) + kd[j] * (qd_[6 + j] - v[j])
        _inverse(C, q, v, tmp, pelvis, p0, p1, tau)
    else:
        for j in range(6):
            tau[j] = kp[j] * (qd_[j] - q[j]) + kd[j] * (qd_[6 + j] - v[j])
        if code == 1:
            _gravity(C, q, sign, tmp)
            for j in range(6):
                tau[j] = tau[j] + tmp[j]
    if saturated:
        for j in range(6):
            if lim[j] > 0.0:
                tau[j] = min(max(tau[j], -lim[j]), lim[j])
    if not want_parts:
        return
    if code == 0:
        for j in range(6):
            ff[j] = 0.0
    elif code == 1:
        _gravity(C, q, sign, ff)
    else:
        _inverse(C, q, v, qdd_d, pelvis, p0, p1, ff)
    if saturated:
        for j in range(6):
            fb[j] = tau[j] - ff[j]
    elif code == 2:
        for j in range(6):
            tmp2[j] = kp[j] * (qd_[j] - q[j]) + kd[j] * (qd_[6 + j] - v[j])
        _mass_times(C, q, tmp2, fb)
    else:
        for j in range(6):
            fb[j] = kp[j] * (qd_[j] - q[j]) + kd[j] * (qd_[6 + j] - v[j])


@nb.njit(**_JIT)
def _out_of_bounds(q_d, q, v, err_max, rate_max):
    e = 0.0
    r = 0.0
    for j in range(6):
        if not (math.isfinite(q[j]) and math.isfinite(v[j])):
            return True
        e = max(e, abs(q_d[j] - q[j]))
        r = max(r, abs(v[j]))
    return not (e <= err_max and r <= rate_max)



@nb.njit(**_JIT)
def _update(u, r, k, record, delay, per_out, filtered, noisy, pos_noise, vel_noise, q, v, qs, vs,
            code, sign, C, kp, kd, lim, ref_u, pelvis, pel_u, buf_tau, buf_ff, buf_fb, held, held_ff,
            y, y_ff, filt_m, out_tau, out_ff, out_fb, tmp, tmp2, estimate, est_plain, est_alpha,
            est_period, q_prev, v_est):
    """Control update u (sampled mode): the command from the sensed state goes into the delay
    line; ``held``, ``held_ff`` become the command applied over period u (zero before the first
    arrives); with ``record`` the sample k gets the torque applied from it on. With ``estimate``
    the law sees the rate estimated from the sensed angles (exo_control.sensing.VelocityEstimate:
    ``q_prev``, ``v_est`` its state)."""
    for j in range(6):
        qs[j] = q[j] + pos_noise[u, r, j] if noisy else q[j]
        vs[j] = v[j] + vel_noise[u, r, j] if noisy else v[j]
    if estimate:
        for j in range(6):
            if u > 0:
                rate = (qs[j] - q_prev[j]) / est_period
                v_est[j] = rate if est_plain else v_est[j] + est_alpha * (rate - v_est[j])
            else:
                v_est[j] = vs[j]
            q_prev[j] = qs[j]
            vs[j] = v_est[j]
    slots = delay + 1
    slot = u % slots
    parts = filtered or (u + delay) % per_out == 0
    _law(code, sign, C, kp, kd, lim, qs, vs, ref_u[:12], ref_u[12:], pelvis, pel_u[0], pel_u[1],
         parts, buf_tau[slot], buf_ff[slot], buf_fb[slot], tmp, tmp2)
    src = (u - delay) % slots
    for j in range(6):
        if u >= delay:
            held[j] = buf_tau[src, j]
            held_ff[j] = buf_ff[src, j]
            fb = buf_fb[src, j]
        else:
            held[j] = 0.0
            held_ff[j] = 0.0
            fb = 0.0
        if record:
            if filtered:
                m_tot = held[j] + (y[j] - held[j]) * filt_m
                m_ff = held_ff[j] + (y_ff[j] - held_ff[j]) * filt_m
                out_tau[r, k, j] = m_tot
                out_ff[r, k, j] = m_ff
                out_fb[r, k, j] = m_tot - m_ff
            else:
                out_tau[r, k, j] = held[j]
                out_ff[r, k, j] = held_ff[j]
                out_fb[r, k, j] = fb


@nb.njit(parallel=True, **_JIT)
def run_rows(continuous, h, sub, per_out, k_samples, err_max, rate_max,
             qa0, qda0, plant, arm, ctrl, code, sign, kp, kd, lim,
             exact_q, exact_out, ref_row, ctrl_tab, ctrl_row, pelvis, pel_tab, pel_row,
             delay, pos_noise, vel_noise, noisy, filt_e, filt_m, filtered,
             estimate, est_plain, est_alpha, est_period,
             out_q, out_qd, out_tau, out_ff, out_fb, out_qdes, out_qddes, diverged_at):
    """Integrate every row (see :func:`exo_sim.fast.simulate_compiled` for the meaning).

    Tables: ``exact_q`` (S + 1, R, 6) the exact q_d at t = step h; ``exact_out`` (K, R, 12) the
    exact q_d, qd_d at the samples; ``ctrl_tab`` (U, Rc, 18) the controller's q_d, qd_d, qdd_d at
    each control update (sampled) or at the half steps t = i h / 2 (continuous); ``pel_tab``
    (2 S + 1, Rp, 2) the pelvis acceleration at the half steps. ``*_row`` (N,) pick each row's
    column. ``pos_noise``, ``vel_noise`` (U, N, 6) (unused unless ``noisy``). ``estimate``: the
    velocity estimate (``est_alpha`` its low-pass weight, ``est_plain`` none, ``est_period`` T, s).
    """
    n = qa0.shape[0]
    for r in nb.prange(n):
        P = plant[r]
        C = ctrl[r]
        ar = arm[r]
        q = qa0[r].copy()
        v = qda0[r].copy()
        qs = np.empty(6)
        vs = np.empty(6)
        a1 = np.empty(6)
        a2 = np.empty(6)
        a3 = np.empty(6)
        a4 = np.empty(6)
        q2 = np.empty(6)
        v2 = np.empty(6)
        q3 = np.empty(6)
        v3 = np.empty(6)
        q4 = np.empty(6)
        v4 = np.empty(6)
        tmp = np.empty(6)
        tmp2 = np.empty(6)
        held = np.zeros(6)
        held_ff = np.zeros(6)
        sub_tau = np.zeros(6)
        stage_tau = np.zeros((4, 6))
        y = np.zeros(6)        # filter states (actual torque, its feed-forward part)
        y_ff = np.zeros(6)
        q_prev = np.zeros(6)   # the velocity estimate's state (last sensed angles, estimate)
        v_est = np.zeros(6)
        slots = delay + 1
        buf_tau = np.zeros((slots, 6))
        buf_ff = np.zeros((slots, 6))
        buf_fb = np.zeros((slots, 6))
        ct = ctrl_row[r]
        rr = ref_row[r]
        pr = pel_row[r]
        step = 0
        u = 0
        dead = False
        for k in range(k_samples):
            for j in range(6):
                out_q[r, k, j] = q[j]
                out_qd[r, k, j] = v[j]
                out_qdes[r, k, j] = exact_out[k, rr, j]
                out_qddes[r, k, j] = exact_out[k, rr, 6 + j]
            if continuous:
                p0 = pel_tab[2 * step, pr, 0] if pelvis else 0.0
                p1 = pel_tab[2 * step, pr, 1] if pelvis else 0.0
                _law(code, sign, C, kp, kd, lim, q, v, ctrl_tab[2 * step, ct, :12],
                     ctrl_tab[2 * step, ct, 12:], pelvis, p0, p1, True,
                     held, held_ff, tmp2, tmp, a1)
                for j in range(6):
                    out_tau[r, k, j] = held[j]
                    out_ff[r, k, j] = held_ff[j]
                    out_fb[r, k, j] = tmp2[j]
            pi = 2 * step if pelvis else 0
            if not continuous:  # update u at the sample: its record, the torque applied from it on
                _update(u, r, k, True, delay, per_out, filtered, noisy, pos_noise, vel_noise, q, v,
                        qs, vs, code, sign, C, kp, kd, lim, ctrl_tab[u, ct], pelvis, pel_tab[pi, pr],
                        buf_tau, buf_ff, buf_fb, held, held_ff, y, y_ff, filt_m,
                        out_tau, out_ff, out_fb, tmp, tmp2, estimate, est_plain, est_alpha, est_period,
                        q_prev, v_est)
                u += 1
            if k == k_samples - 1:
                break
            for c in range(per_out):
                pi = 2 * step if pelvis else 0
                if c > 0 and not continuous:
                    _update(u, r, k, False, delay, per_out, filtered, noisy, pos_noise, vel_noise, q, v,
                            qs, vs, code, sign, C, kp, kd, lim, ctrl_tab[u, ct], pelvis,
                            pel_tab[pi, pr], buf_tau, buf_ff, buf_fb, held, held_ff, y, y_ff,
                            filt_m, out_tau, out_ff, out_fb, tmp, tmp2, estimate, est_plain, est_alpha,
                            est_period, q_prev, v_est)
                    u += 1
                for s in range(sub):
                    t_half = 2 * step
                    if not continuous:
                        for j in range(6):
                            if filtered:
                                sub_tau[j] = held[j] + (y[j] - held[j]) * filt_m
                                y[j] = held[j] + (y[j] - held[j]) * filt_e
                                y_ff[j] = held_ff[j] + (y_ff[j] - held_ff[j]) * filt_e
                            else:
                                sub_tau[j] = held[j]
                    # RK4 (simulate.rk4_step), the torque held or the law at each stage
                    for st in range(4):
                        if st == 0:
                            src_q, src_v, ti = q, v, t_half
                        elif st == 1:
                            src_q, src_v, ti = q2, v2, t_half + 1
                        elif st == 2:
                            src_q, src_v, ti = q3, v3, t_half + 1
                        else:
                            src_q, src_v, ti = q4, v4, t_half + 2
                        p0 = pel_tab[ti, pr, 0] if pelvis else 0.0
                        p1 = pel_tab[ti, pr, 1] if pelvis else 0.0
                        if continuous:
                            _law(code, sign, C, kp, kd, lim, src_q, src_v, ctrl_tab[ti, ct, :12],
                                 ctrl_tab[ti, ct, 12:], pelvis, p0, p1, False,
                                 stage_tau[st], tmp, tmp, tmp, tmp2)
                            torque = stage_tau[st]
                        else:
                            torque = sub_tau
                        if st == 0:
                            _forward(P, ar, q, v, torque, pelvis, p0, p1, a1)
                            for j in range(6):
                                q2[j] = q[j] + 0.5 * h * v[j]
                                v2[j] = v[j] + 0.5 * h * a1[j]
                        elif st == 1:
                            _forward(P, ar, q2, v2, torque, pelvis, p0, p1, a2)
                            for j in range(6):
                                q3[j] = q[j] + 0.5 * h * v2[j]
                                v3[j] = v[j] + 0.5 * h * a2[j]
                        elif st == 2:
                            _forward(P, ar, q3, v3, torque, pelvis, p0, p1, a3)
                            for j in range(6):
                                q4[j] = q[j] + h * v3[j]
                                v4[j] = v[j] + h * a3[j]
                        else:
                            _forward(P, ar, q4, v4, torque, pelvis, p0, p1, a4)
                    h6 = h / 6
                    for j in range(6):
                        qs[j] = q[j] + h6 * (v[j] + 2 * v2[j] + 2 * v3[j] + v4[j])
                        vs[j] = v[j] + h6 * (a1[j] + 2 * a2[j] + 2 * a3[j] + a4[j])
                    step += 1
                    if _out_of_bounds(exact_q[step, rr], qs, vs, err_max, rate_max):
                        diverged_at[r] = step * h
                        dead = True
                        break
                    for j in range(6):
                        q[j] = qs[j]
                        v[j] = vs[j]
                if dead:
                    break
            if dead:
                break


@nb.njit(**_JIT)
def held_rk4_step(P, arm, q, v, tau, h, q_d, err_max, rate_max, out_q, out_v):
    """One RK4 step of the legs (pelvis held) under the held torque ``tau``, into ``out_q``,
    ``out_v``: :func:`exo_sim.simulate.rk4_step` with ``LegDynamics.forward_one``, in the same
    order of operations (the lock-step plant's period, :class:`exo_sim.plant.SteppedPlant`).
    Returns True if the new state is out of bounds against ``q_d`` (simulate.out_of_bounds)."""
    sq = np.empty((4, 6))  # the stages' states and accelerations
    sv = np.empty((4, 6))
    a = np.empty((4, 6))
    for j in range(6):
        sq[0, j] = q[j]
        sv[0, j] = v[j]
    for st in range(4):
        _forward(P, arm, sq[st], sv[st], tau, False, 0.0, 0.0, a[st])
        if st < 3:
            wh = (0.5 if st < 2 else 1.0) * h
            for j in range(6):
                sq[st + 1, j] = q[j] + wh * sv[st, j]
                sv[st + 1, j] = v[j] + wh * a[st, j]
    h6 = h / 6
    for j in range(6):
        out_q[j] = q[j] + h6 * (v[j] + 2 * sv[1, j] + 2 * sv[2, j] + sv[3, j])
        out_v[j] = v[j] + h6 * (a[0, j] + 2 * a[1, j] + 2 * a[2, j] + a[3, j])
    return _out_of_bounds(q_d, out_q, out_v, err_max, rate_max)
