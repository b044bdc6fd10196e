"""The legs' closed-form dynamics compiled (numba), on one state of scalars: the one compiled
model that the control laws (:mod:`exo_control.laws`), the offline engine (:mod:`exo_sim._kernel`)
and the lock-step plant's compiled step call.

The arithmetic is :mod:`exo_dynamics._closed_form` and :class:`exo_dynamics.legs.LegDynamics`
written out on scalars in the same order of operations, so the two agree to rounding (tested to
1e-12 in test_fast.py and test_control_laws.py).

A model is a parameter row ``P`` (19,) float64 (:func:`param_rows`): g, then the left and the
right leg's :class:`exo_dynamics._closed_form.LegConstants` (D11, D22, D33, D12, D13, D23, E1, E2,
E3). A state is (6,) in joint order :data:`exo_dynamics.joints.JOINT_NAMES`. ``p0``, ``p1`` are the
prescribed pelvis acceleration (x0dd, y0dd), m/s^2 (0, 0 when the pelvis is held: adding the zero
terms is exact). With ``NUMBA_DISABLE_JIT=1`` the same functions run as Python.
"""

from __future__ import annotations

import glob
import importlib.util
import math
import os

import numba as nb
import numpy as np
from numba.core import caching as _caching

#: The source files of the compiled loop (this module, the laws, the sensing effects, the
#: engine, the coupled plant's kernels, whose loop calls the laws): a compiled function in any of
#: them is cached under a stamp of all of them.
LOOP_SOURCES = (("exo_dynamics", "compiled*.py"), ("exo_control", "laws/*.py"), ("exo_control", "sensing.py"),
                ("exo_sim", "_kernel.py"), ("exo_sim", "disturbances.py"), ("exo_human", "compiled.py"))


def _loop_files() -> tuple[str, ...]:
    files = []
    for pkg, pattern in LOOP_SOURCES:
        spec = importlib.util.find_spec(pkg) if pkg != __package__ else None
        where = ([os.path.dirname(__file__)] if pkg == __package__
                 else list(spec.submodule_search_locations or ()) if spec else [])
        for d in where:
            files.extend(glob.glob(os.path.join(d, pattern)))
    return tuple(sorted(os.path.realpath(f) for f in files))


class _LoopLocatorMixin:
    """Numba's cache checks only the stamp of the file that defines a function, not of the
    functions it calls in other modules: after an edit of a law, the engine that calls it would
    load a stale compiled copy. A function of the loop's files is therefore stamped with the
    modification times and sizes of all of them (:data:`LOOP_SOURCES`)."""

    def get_source_stamp(self):
        out = []
        for f in _loop_files():
            st = os.stat(f)
            out.append((f, st.st_mtime, st.st_size))
        return tuple(out)

    @classmethod
    def from_function(cls, py_func, py_file):
        if os.path.realpath(py_file) not in _loop_files():
            return None
        return super().from_function(py_func, py_file)


class _LoopUserProvided(_LoopLocatorMixin, _caching.UserProvidedCacheLocator):
    pass


class _LoopInTree(_LoopLocatorMixin, _caching.InTreeCacheLocator):
    pass


class _LoopUserWide(_LoopLocatorMixin, _caching.UserWideCacheLocator):
    pass


if _LoopInTree not in _caching.CacheImpl._locator_classes:
    _caching.CacheImpl._locator_classes[:0] = [_LoopUserProvided, _LoopInTree, _LoopUserWide]

#: Options of every compiled function of the loop (cached on disk: a process loads, not compiles).
JIT = dict(cache=True, nogil=True, error_model="numpy")
_JIT = JIT
#: Length of a parameter row.
PARAM_ROW = 19


def param_rows(dyn, n: int) -> np.ndarray:
    """The model rows of a :class:`~exo_dynamics.legs.LegDynamics` (one per row, per-row
    parameters kept).

    Parameters
    ----------
    dyn : LegDynamics
    n : int
        Rows.

    Returns
    -------
    ndarray, (n, 19), C-contiguous
        g, left and right LegConstants of every row.
    """
    P = dyn.params
    cols = [P.g, *P.left, *P.right]
    return np.ascontiguousarray(np.stack([np.broadcast_to(np.asarray(x, dtype=float), (n,)) for x in cols], -1))


@nb.njit(**_JIT)
def leg_geometry(P, o, qh, qk, qa):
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
def leg_bias(P, o, tr, qd_hip, qd_knee, qd_ankle):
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
def solve3(M, r1, r2, r3):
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
def forward(P, arm, q, v, tau, pelvis, p0, p1, out):
    """qdd (into ``out``) of the plant: LegDynamics.forward with the armature on M's diagonal."""
    g = P[0]
    for leg in range(2):
        o = 1 + 9 * leg
        j = 3 * leg
        M, X, Y, tr = leg_geometry(P, o, q[j], q[j + 1], q[j + 2])
        H = leg_bias(P, o, tr, v[j], v[j + 1], v[j + 2])
        r1 = tau[j] - H[0] - g * Y[0]
        r2 = tau[j + 1] - H[1] - g * Y[1]
        r3 = tau[j + 2] - H[2] - g * Y[2]
        if pelvis:
            r1 = r1 - X[0] * p0 - Y[0] * p1
            r2 = r2 - X[1] * p0 - Y[1] * p1
            r3 = r3 - X[2] * p0 - Y[2] * p1
        Ma = (M[0] + arm[j], M[1], M[2], M[3] + arm[j + 1], M[4], M[5] + arm[j + 2])
        x1, x2, x3 = solve3(Ma, r1, r2, r3)
        out[j], out[j + 1], out[j + 2] = x1, x2, x3


@nb.njit(**_JIT)
def inverse(P, q, v, qdd, pelvis, p0, p1, out):
    """tau (into ``out``) = M qdd + C qd + G [+ M_ab qdd_b]: LegDynamics.inverse."""
    g = P[0]
    for leg in range(2):
        o = 1 + 9 * leg
        j = 3 * leg
        M, X, Y, tr = leg_geometry(P, o, q[j], q[j + 1], q[j + 2])
        H = leg_bias(P, o, tr, v[j], v[j + 1], v[j + 2])
        a, b, c, d, e, f = M
        x0, x1, x2 = qdd[j], qdd[j + 1], qdd[j + 2]
        Ma = (a * x0 + b * x1 + c * x2, b * x0 + d * x1 + e * x2, c * x0 + e * x1 + f * x2)
        for i in range(3):
            extra = X[i] * p0 + Y[i] * p1 if pelvis else 0.0
            out[j + i] = Ma[i] + H[i] + g * Y[i] + extra


@nb.njit(**_JIT)
def gravity(P, q, sign, out):
    """sign * G_a(q) into ``out`` (LegDynamics.gravity: g times the y0 column)."""
    g = P[0]
    for leg in range(2):
        o = 1 + 9 * leg
        j = 3 * leg
        _, _, Y, _ = leg_geometry(P, o, q[j], q[j + 1], q[j + 2])
        for i in range(3):
            out[j + i] = g * Y[i] if sign == 1.0 else -(g * Y[i])


@nb.njit(**_JIT)
def mass_times(P, q, x, out):
    """M_aa(q) x into ``out`` (the einsum of ComputedTorque._feedback over the 6x6 block matrix)."""
    for leg in range(2):
        o = 1 + 9 * leg
        j = 3 * leg
        M, _, _, _ = leg_geometry(P, o, q[j], q[j + 1], q[j + 2])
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
