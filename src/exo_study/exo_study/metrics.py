"""The paper's tracking metrics (section 3.2.1; spec section 6), on sampled signals.

All functions take the error in **degrees** (clinical sign) and torques in N m, sampled at the
times ``t`` of one gait cycle, with the six joints on the last axis (joint order l_hip, l_knee,
l_ankle, r_hip, r_knee, r_ankle) and samples on the one before; leading axes (trials) broadcast.

- per-joint RMSE = sqrt(mean_k e_jk^2); overall RMSE = **mean of the six per-joint RMSEs**
  (this is how the paper's Table 7 "Mean" reproduces its Table 6 RMSE);
- max error = max over joints and samples of |e|;
- steady-state error (SSE) = mean |e| over all joints and the samples in the final 10 % of the
  cycle (t >= 0.9 T);
- torque RMS per joint, and their mean over the six joints; the same for the law's feedback and
  feed-forward parts when they are given (:meth:`exo_control.laws.ControlLaw.parts`);
- improvement of law X over PD = (RMSE_PD - RMSE_X) / RMSE_PD x 100 (element-wise: the caller
  decides what it pairs; the paper's Table 6 applies it to the mean RMSEs).

Every metric is computed over a window [start, T) of the cycle (:class:`exo_study.protocol.
MetricSpec`; default start 0, every sample). The same code serves the offline experiment runner
and the bag analysis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exo_dynamics.errors import ShapeError
from exo_dynamics.joints import JOINT_NAMES

from .protocol import DEFAULT_METRICS, SSE_FRACTION, MetricSpec


def _check(e: np.ndarray, name: str) -> np.ndarray:
    e = np.asarray(e, dtype=float)
    if e.ndim < 2 or e.shape[-1] != 6:
        raise ShapeError(f"{name}: expected shape (..., K, 6) with K samples, got {e.shape}")
    return e


def rmse_per_joint(error_deg) -> np.ndarray:
    """RMSE of each joint over the samples, deg, shape (..., 6)."""
    e = _check(error_deg, "error_deg")
    return np.sqrt(np.mean(e * e, axis=-2))


def max_error(error_deg) -> np.ndarray:
    """max |e| over joints and samples, deg, shape (...)."""
    return np.max(np.abs(_check(error_deg, "error_deg")), axis=(-2, -1))


def steady_state_mask(t, period: float, fraction: float = SSE_FRACTION) -> np.ndarray:
    """Samples in the final ``fraction`` of the cycle [0, period): t >= (1 - fraction) period."""
    t = np.asarray(t, dtype=float)
    return t >= (1.0 - fraction) * period - 1e-9


def steady_state_error(error_deg, t, period: float, fraction: float = SSE_FRACTION) -> np.ndarray:
    """mean |e| over all joints and the final ``fraction`` of the cycle, deg, shape (...).

    Each trial's mean is one reduction over its own contiguous samples, so its value does not
    depend on which other trials share the batch (a sweep's chunk gives the whole run's numbers).
    """
    e = _check(error_deg, "error_deg")
    mask = steady_state_mask(t, period, fraction)
    if mask.shape != e.shape[-2:-1]:
        raise ShapeError(f"t: expected {e.shape[-2]} sample times, got shape {mask.shape}")
    if not mask.any():  # a partial cycle that ends before its final 10 %: undefined, not a warning
        return np.full(e.shape[:-2], np.nan)
    window = np.abs(e[..., mask, :])
    return np.mean(window.reshape(*window.shape[:-2], -1), axis=-1)


def torque_rms_per_joint(tau) -> np.ndarray:
    """RMS of each joint torque over the samples, N m, shape (..., 6)."""
    tau = _check(tau, "tau")
    return np.sqrt(np.mean(tau * tau, axis=-2))


def improvement_percent(rmse_pd, rmse_x) -> np.ndarray:
    """(RMSE_PD - RMSE_X) / RMSE_PD x 100, element-wise (pair the trials before calling)."""
    rmse_pd = np.asarray(rmse_pd, dtype=float)
    return (rmse_pd - np.asarray(rmse_x, dtype=float)) / rmse_pd * 100.0


class ColumnAccess:
    """Read-only access by the results files' column names: ``row["rmse_l_hip_deg"]``.

    For code written against the earlier ``dict`` rows (and for tables keyed by name); typed
    attribute access (``row.rmse_joint_deg[0]``) is the interface. Subclasses define
    ``to_dict()``.
    """

    def to_dict(self) -> dict:  # pragma: no cover - abstract
        raise NotImplementedError

    def __getitem__(self, key: str):
        d = self.to_dict()
        if key not in d:
            raise KeyError(f"{type(self).__name__}: expected a column of {list(d)}, got {key!r}")
        return d[key]

    def __contains__(self, key) -> bool:
        return key in self.to_dict()

    def get(self, key: str, default=None):
        return self.to_dict().get(key, default)

    def keys(self):
        return self.to_dict().keys()


@dataclass(frozen=True)
class MetricValues(ColumnAccess):
    """One trial's (or cycle's) metrics, deg and N m; per-joint tuples in joint order."""

    rmse_deg: float
    max_error_deg: float
    sse_deg: float
    torque_rms_nm: float
    rmse_joint_deg: tuple[float, ...]
    torque_rms_joint_nm: tuple[float, ...]
    torque_rms_feedback_nm: float | None = None
    torque_rms_feedforward_nm: float | None = None
    #: chattering: the torque's total variation per second (:func:`torque_variation_per_s`), N m/s
    torque_tv_nm_per_s: float | None = None

    #: Flat names, in the order of the results files.
    KEYS = ("rmse_deg", "max_error_deg", "sse_deg", "torque_rms_nm",
            *[f"rmse_{j}_deg" for j in JOINT_NAMES], *[f"torque_rms_{j}_nm" for j in JOINT_NAMES],
            "torque_rms_feedback_nm", "torque_rms_feedforward_nm", "torque_tv_nm_per_s")

    def to_dict(self) -> dict:
        """Flat mapping (per-joint entries named after the joints), the results files' columns."""
        out = {"rmse_deg": self.rmse_deg, "max_error_deg": self.max_error_deg,
               "sse_deg": self.sse_deg, "torque_rms_nm": self.torque_rms_nm}
        out.update({f"rmse_{n}_deg": v for n, v in zip(JOINT_NAMES, self.rmse_joint_deg)})
        out.update({f"torque_rms_{n}_nm": v for n, v in zip(JOINT_NAMES, self.torque_rms_joint_nm)})
        out["torque_rms_feedback_nm"] = self.torque_rms_feedback_nm
        out["torque_rms_feedforward_nm"] = self.torque_rms_feedforward_nm
        out["torque_tv_nm_per_s"] = self.torque_tv_nm_per_s
        return out


def _opt(x, i):
    return None if x is None else float(x[i])


@dataclass(frozen=True)
class TrialMetrics:
    """Metrics of N trials (leading shape (N,)); every field in degrees or N m."""

    rmse_joint_deg: np.ndarray       # (N, 6)
    rmse_deg: np.ndarray             # (N,) mean of the six
    max_error_deg: np.ndarray        # (N,)
    sse_deg: np.ndarray              # (N,)
    torque_rms_joint_nm: np.ndarray  # (N, 6)
    torque_rms_nm: np.ndarray        # (N,) mean of the six
    torque_rms_feedback_nm: np.ndarray | None = None     # (N,) mean of the six, if given
    torque_rms_feedforward_nm: np.ndarray | None = None  # (N,)
    torque_tv_nm_per_s: np.ndarray | None = None         # (N,) chattering

    def row(self, i: int) -> MetricValues:
        """Trial ``i`` as plain floats."""
        return MetricValues(
            rmse_deg=float(self.rmse_deg[i]), max_error_deg=float(self.max_error_deg[i]),
            sse_deg=float(self.sse_deg[i]), torque_rms_nm=float(self.torque_rms_nm[i]),
            rmse_joint_deg=tuple(float(v) for v in self.rmse_joint_deg[i]),
            torque_rms_joint_nm=tuple(float(v) for v in self.torque_rms_joint_nm[i]),
            torque_rms_feedback_nm=_opt(self.torque_rms_feedback_nm, i),
            torque_rms_feedforward_nm=_opt(self.torque_rms_feedforward_nm, i),
            torque_tv_nm_per_s=_opt(self.torque_tv_nm_per_s, i))


def torque_variation_per_s(tau, duration: float) -> np.ndarray:
    """Chattering: the torque's total variation over the samples, summed over the joints, per
    second of ``duration`` (``sum_j sum_k |tau_k+1,j - tau_k,j| / duration``), N m/s.

    It depends on the samples' rate (a 100 Hz trace hides what a 1 kHz one shows): compare values
    of one sample rate only (the results' ``mode`` and output step).

    Parameters
    ----------
    tau : array_like, (N, K, 6)
        N m.
    duration : float
        s (> 0): the cycle's duration.
    """
    tau = np.asarray(tau, dtype=float)
    return np.abs(np.diff(tau, axis=-2)).sum(axis=(-2, -1)) / float(duration)


def trial_metrics(error_deg, tau, t, period: float, *, spec: MetricSpec = DEFAULT_METRICS,
                  tau_feedback=None, tau_feedforward=None) -> TrialMetrics:
    """All per-trial metrics of one cycle.

    Parameters
    ----------
    error_deg : array_like, (N, K, 6)
        Tracking error against the exact reference, clinical deg, at times ``t``.
    tau : array_like, (N, K, 6)
        Applied torque from each sample on, N m.
    t : array_like, (K,)
        Sample times within the cycle, s (0 <= t < period).
    period : float
        The cycle's duration T, s.
    spec : MetricSpec
        The window (default: every sample) and the SSE fraction.
    tau_feedback, tau_feedforward : array_like (N, K, 6), optional
        The law's parts of ``tau``; their torque RMS is reported when given.
    """
    e = _check(error_deg, "error_deg")
    tau = _check(tau, "tau")
    if tau.shape != e.shape:
        raise ShapeError(f"tau: expected the shape of error_deg {e.shape}, got {tau.shape}")
    parts = []
    for name, x in (("tau_feedback", tau_feedback), ("tau_feedforward", tau_feedforward)):
        if x is not None:
            x = _check(x, name)
            if x.shape != e.shape:
                raise ShapeError(f"{name}: expected the shape of error_deg {e.shape}, got {x.shape}")
        parts.append(x)
    t = np.asarray(t, dtype=float)
    if not spec.window.is_whole_cycle:  # the default keeps every sample: today's arithmetic exactly
        keep = t >= spec.window.check(period) - 1e-9
        e, tau, t = e[..., keep, :], tau[..., keep, :], t[keep]
        parts = [None if x is None else x[..., keep, :] for x in parts]
    rj = rmse_per_joint(e)
    tj = torque_rms_per_joint(tau)
    fb, ff = (None if x is None else torque_rms_per_joint(x).mean(-1) for x in parts)
    return TrialMetrics(rmse_joint_deg=rj, rmse_deg=rj.mean(-1), max_error_deg=max_error(e),
                        sse_deg=steady_state_error(e, t, period, spec.sse_fraction),
                        torque_rms_joint_nm=tj, torque_rms_nm=tj.mean(-1),
                        torque_rms_feedback_nm=fb, torque_rms_feedforward_nm=ff,
                        torque_tv_nm_per_s=torque_variation_per_s(tau, period))


def mean_std(x) -> tuple[float, float]:
    """Mean and sample standard deviation (ddof = 1) over the finite entries of x; NaN if none."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return float("nan"), float("nan")
    return float(x.mean()), float(x.std(ddof=1)) if x.size > 1 else 0.0
