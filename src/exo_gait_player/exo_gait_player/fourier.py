"""Truncated Fourier series: least-squares fit and analytic evaluation with derivatives.

Coefficient layout (one row per channel), with ``H`` harmonics::

    c = [a0, a1, ..., aH, b1, ..., bH]                        (2H + 1 values)
    q(t)   = a0 + sum_k  a_k cos(k w t) + b_k sin(k w t),      w = 2 pi / period
    qd(t)  =      sum_k  k w (-a_k sin(k w t) + b_k cos(k w t))
    qdd(t) =     -sum_k  (k w)^2 (a_k cos(k w t) + b_k sin(k w t))

The series is periodic and infinitely differentiable by construction, and the derivatives are
exact (not finite differences).
"""

from __future__ import annotations

import numpy as np

from .errors import ParameterError

__all__ = ["design_matrix", "fit_series", "evaluate_series"]


def design_matrix(phase, n_harmonics: int, derivative: int = 0) -> np.ndarray:
    """Basis functions at ``phase`` (fraction of the cycle, period 1).

    Parameters
    ----------
    phase : ndarray, shape (M,)
    n_harmonics : int
    derivative : {0, 1, 2}
        Derivative with respect to the phase.

    Returns
    -------
    ndarray, shape (M, 2H + 1)
    """
    s = np.asarray(phase, dtype=float).ravel()
    k = np.arange(1, n_harmonics + 1)
    w = 2.0 * np.pi * k
    arg = np.outer(s, w)
    c, sn = np.cos(arg), np.sin(arg)
    if derivative == 0:
        return np.concatenate([np.ones((s.size, 1)), c, sn], axis=1)
    if derivative == 1:
        return np.concatenate([np.zeros((s.size, 1)), -w * sn, w * c], axis=1)
    if derivative == 2:
        return np.concatenate([np.zeros((s.size, 1)), -w ** 2 * c, -w ** 2 * sn], axis=1)
    raise ParameterError(f"derivative: expected 0, 1 or 2, got {derivative!r}")


def fit_series(phase, values, n_harmonics: int) -> np.ndarray:
    """Least-squares Fourier coefficients of samples over one cycle.

    Parameters
    ----------
    phase : ndarray, shape (M,)
        Sample phases in [0, 1) (fraction of the cycle), M >= 2H + 1.
    values : ndarray, shape (M,) or (M, k)
    n_harmonics : int

    Returns
    -------
    ndarray, shape (k, 2H + 1) (or (2H + 1,) for 1-D ``values``)
    """
    if not (isinstance(n_harmonics, (int, np.integer)) and n_harmonics >= 1):
        raise ParameterError(f"n_harmonics: expected an integer >= 1, got {n_harmonics!r}")
    v = np.asarray(values, dtype=float)
    one = v.ndim == 1
    v2 = v[:, None] if one else v
    B = design_matrix(phase, n_harmonics)
    if B.shape[0] < B.shape[1]:
        raise ParameterError(f"n_harmonics: expected at most {(B.shape[0] - 1) // 2} for "
                             f"{B.shape[0]} samples per cycle, got {n_harmonics}")
    coef, *_ = np.linalg.lstsq(B, v2, rcond=None)
    return coef[:, 0] if one else coef.T


def evaluate_series(coefficients, period: float, t):
    """Value and first two time derivatives of Fourier series.

    Parameters
    ----------
    coefficients : ndarray, shape (k, 2H + 1) or (2H + 1,)
        Layout of the module docstring.
    period : float
        s.
    t : float or ndarray of any shape
        s.

    Returns
    -------
    q, qd, qdd : ndarray, each of shape ``t.shape + (k,)`` (or ``t.shape`` for 1-D coefficients)
    """
    c = np.asarray(coefficients, dtype=float)
    one = c.ndim == 1
    c2 = c[None, :] if one else c
    h = (c2.shape[1] - 1) // 2
    t = np.asarray(t, dtype=float)
    w = 2.0 * np.pi / period
    kw = w * np.arange(1, h + 1)                      # (H,)
    # reduce t modulo the period first: exact periodicity and accuracy at large t
    arg = np.mod(t, period)[..., None] * kw           # t.shape + (H,)
    cs, sn = np.cos(arg), np.sin(arg)
    a0, a, b = c2[:, 0], c2[:, 1:h + 1], c2[:, h + 1:]
    q = a0 + cs @ a.T + sn @ b.T
    qd = (-sn * kw) @ a.T + (cs * kw) @ b.T
    qdd = -(cs * kw ** 2) @ a.T - (sn * kw ** 2) @ b.T
    if one:
        return q[..., 0], qd[..., 0], qdd[..., 0]
    return q, qd, qdd


class SeriesKernel:
    """:func:`evaluate_series` at one time t (a float), several times faster: the weights of
    q, qd and qdd on [1, cos(k w t), sin(k w t)] are laid out once as one (2H + 1, 3k) matrix, so
    an evaluation is two ufuncs on H values and one small matrix product (the control loop's
    per-step reference). Tested against :func:`evaluate_series` to rounding.

    Parameters
    ----------
    coefficients : ndarray, shape (k, 2H + 1)
    period : float
        s.
    """

    __slots__ = ("period", "kw", "W", "k")

    def __init__(self, coefficients, period: float):
        c = np.asarray(coefficients, dtype=float)
        h = (c.shape[1] - 1) // 2
        self.period = float(period)
        self.k = c.shape[0]
        self.kw = 2.0 * np.pi / self.period * np.arange(1, h + 1)
        a, b = c[:, 1:h + 1].T, c[:, h + 1:].T                      # (H, k)
        kw = self.kw[:, None]
        zeros = np.zeros((1, self.k))
        # rows: 1, cos(k w t) (H), sin(k w t) (H); columns: q (k), qd (k), qdd (k)
        self.W = np.block([[c[:, :1].T, zeros, zeros],
                           [a, b * kw, -a * kw ** 2],
                           [b, -a * kw, -b * kw ** 2]])

    def at(self, t: float):
        """(q, qd, qdd) at time ``t`` (s), each (k,)."""
        arg = self.kw * (float(t) % self.period)
        v = np.concatenate(((1.0,), np.cos(arg), np.sin(arg))) @ self.W
        k = self.k
        return v[:k], v[k:2 * k], v[2 * k:]


def evaluate_many(coefficients, periods, t: float):
    """Several series of the same layout at one time t: the hot path of batch simulation.

    Parameters
    ----------
    coefficients : ndarray, shape (R, k, 2H + 1)
        R series (for example one reference per subject), harmonics padded with zeros to a
        common H.
    periods : ndarray, shape (R,)
        s.
    t : float
        s.

    Returns
    -------
    q, qd, qdd : ndarray, each of shape (R, k)
    """
    c = np.asarray(coefficients, dtype=float)
    T = np.asarray(periods, dtype=float)
    h = (c.shape[2] - 1) // 2
    kw = (2.0 * np.pi / T)[:, None] * np.arange(1, h + 1)        # (R, H)
    arg = np.mod(t, T)[:, None] * kw
    cs, sn = np.cos(arg), np.sin(arg)
    a, b = c[:, :, 1:h + 1], c[:, :, h + 1:]
    q = c[:, :, 0] + np.einsum("rh,rkh->rk", cs, a) + np.einsum("rh,rkh->rk", sn, b)
    csw, snw = cs * kw, sn * kw
    qd = np.einsum("rh,rkh->rk", csw, b) - np.einsum("rh,rkh->rk", snw, a)
    qdd = -np.einsum("rh,rkh->rk", csw * kw, a) - np.einsum("rh,rkh->rk", snw * kw, b)
    return q, qd, qdd


def pad_harmonics(coefficients, n_harmonics: int) -> np.ndarray:
    """The same series with zero coefficients up to ``n_harmonics``: shape (k, 2 n_harmonics + 1)."""
    c = np.atleast_2d(np.asarray(coefficients, dtype=float))
    h = (c.shape[1] - 1) // 2
    if n_harmonics < h:
        raise ValueError(f"n_harmonics: expected >= {h}, got {n_harmonics}")
    out = np.zeros((c.shape[0], 2 * n_harmonics + 1))
    out[:, 0] = c[:, 0]
    out[:, 1:h + 1] = c[:, 1:h + 1]
    out[:, n_harmonics + 1:n_harmonics + 1 + h] = c[:, h + 1:]
    return out
