"""The desired trajectory as a controller sees it: exactly, or through a stream of samples.

The gait player publishes the desired joint positions and velocities at 100 Hz; the torque loop
runs at 1 kHz. How the controller turns the samples into q_d, qd_d, qdd_d at the time of a state
is a :class:`ReferenceMode`:

``exact``
    The analytic reference (a Fourier series) at the state's time: no sampling at all. Needs the
    reference itself, not a stream (the paper's protocol read as a continuous-time law).
``hermite`` (the graph's default)
    Piecewise cubic Hermite interpolation between the samples bracketing t, from their positions
    and velocities; qd_d and qdd_d are its first and second derivatives (C1: qdd_d jumps at the
    samples; on a sample, that of the segment starting there). Needs one sample of look-ahead:
    the one after the latest sample at or before t, whatever the arrival timing, so that a run
    is deterministic.
``hold``
    q_d, qd_d and qdd_d of the latest sample at or before t, held until the next one (a 100 Hz
    table looked up without interpolation). The samples must carry accelerations (sampled from
    the analytic reference: :func:`sample_reference`).
``fd``
    Positions only: q_d of the latest sample at or before t, qd_d and qdd_d from central finite
    differences of the positions around it (non-uniform spacing allowed), held. Needs one sample
    of look-ahead.

Everything here is plain numpy on arrays whose last axis is the joint (6 leg joints, model
units: rad, rad/s, rad/s^2) and whose first axis is the sample; any axes between (rows of a
batch) are carried through. The same functions serve the offline runner (samples of the
analytic reference) and the controller node (samples received on the stream), so both see
identical references.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from exo_dynamics.errors import ExoError, ParameterError, ShapeError


#: Times closer than this to a sample time are taken as on it, s (far below any control period).
SNAP_S = 1e-12
#: Events of :class:`StreamFollower` (the controller publishes them; the lock-step plant reads them:
#: a controller that lost the stream stops answering).
STREAM_LOST, STREAM_RESUMED = "desired_stream_lost", "desired_stream_resumed"


class ReferenceMode(enum.Enum):
    """How the desired trajectory is evaluated at a state's time (see the module docstring)."""

    EXACT = "exact"
    HERMITE = "hermite"
    HOLD = "hold"
    FD = "fd"

    @classmethod
    def parse(cls, value, field: str = "reference_mode") -> "ReferenceMode":
        """A mode from its name; ``expected one of ..., got ...`` otherwise."""
        if isinstance(value, cls):
            return value
        try:
            return cls(value)
        except ValueError:
            raise ParameterError(f"{field}: expected one of {[m.value for m in cls]}, got {value!r}") from None

    @property
    def sampled(self) -> bool:
        """True for the modes that work from samples (all but ``exact``)."""
        return self is not ReferenceMode.EXACT

    @property
    def lookahead(self) -> int:
        """Samples needed after the one at or before t (hermite and fd: 1)."""
        return 1 if self in (ReferenceMode.HERMITE, ReferenceMode.FD) else 0


class SampleNotAvailable(ExoError, LookupError):
    """The samples do not cover the time asked (before the first, or beyond the look-ahead)."""


@dataclass(frozen=True)
class Samples:
    """Desired samples at strictly increasing times.

    Attributes
    ----------
    t : ndarray, (K,)
        Sample times, s, in the reference's time base.
    q, qd : ndarray, (K, ..., 6)
        Desired positions (rad) and velocities (rad/s).
    qdd : ndarray (K, ..., 6) or None
        Desired accelerations (rad/s^2), when the source has them (``hold`` needs them).
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray | None = None

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        if t.ndim != 1 or t.size < 1:
            raise ShapeError(f"t: expected a 1-D array of sample times, got shape {t.shape}")
        if t.size > 1 and not (np.diff(t) > 0).all():
            raise ParameterError("t: expected strictly increasing sample times, got a step <= 0")
        for name in ("q", "qd", "qdd"):
            a = getattr(self, name)
            if a is None:
                continue
            a = np.asarray(a, dtype=float)
            if a.shape[:1] != t.shape or a.shape[-1] != 6:
                raise ShapeError(f"{name}: expected shape ({t.size}, ..., 6), got {a.shape}")

    def __len__(self) -> int:
        return len(self.t)


def hermite(s, dt, q0, qd0, q1, qd1):
    """Cubic Hermite segment from (q0, qd0) at s = 0 to (q1, qd1) at s = dt.

    Parameters
    ----------
    s : float
        Time since the first sample, s (0 <= s <= dt for interpolation).
    dt : float
        Segment length, s (> 0).
    q0, qd0, q1, qd1 : ndarray (..., 6)

    Returns
    -------
    q, qd, qdd : ndarray (..., 6)
        Position, velocity and acceleration of the segment at s.
    """
    u = s / dt
    u2, u3 = u * u, u * u * u
    m0, m1 = dt * qd0, dt * qd1
    q = (2 * u3 - 3 * u2 + 1) * q0 + (u3 - 2 * u2 + u) * m0 + (-2 * u3 + 3 * u2) * q1 + (u3 - u2) * m1
    qd = ((6 * u2 - 6 * u) * q0 + (3 * u2 - 4 * u + 1) * m0 + (-6 * u2 + 6 * u) * q1
          + (3 * u2 - 2 * u) * m1) / dt
    qdd = ((12 * u - 6) * q0 + (6 * u - 4) * m0 + (-12 * u + 6) * q1 + (6 * u - 2) * m1) / (dt * dt)
    return q, qd, qdd


def central_differences(t_prev, t0, t_next, q_prev, q0, q_next):
    """First and second derivative at t0 from three positions (non-uniform spacing).

    Second-order accurate for the first derivative (exact for a parabola), first-order for the
    second derivative when the spacing is uneven (second-order when it is even).
    """
    h1, h2 = t0 - t_prev, t_next - t0
    qd = (h1 * h1 * (q_next - q0) + h2 * h2 * (q0 - q_prev)) / (h1 * h2 * (h1 + h2))
    qdd = 2.0 * (h1 * (q_next - q0) - h2 * (q0 - q_prev)) / (h1 * h2 * (h1 + h2))
    return qd, qdd


def evaluate(samples: Samples, t: float, mode: ReferenceMode):
    """q_d, qd_d, qdd_d at time ``t`` from ``samples`` by ``mode`` (not ``exact``).

    Raises
    ------
    SampleNotAvailable
        If ``t`` is before the first sample, or the mode's look-ahead sample is not there yet.
    """
    ts = samples.t
    if not math.isfinite(t):
        raise ParameterError(f"t: expected a finite time, got {t!r}")
    # the latest sample at or before t; a time within SNAP_S of a sample is on it, so that times
    # computed as k * h (offline) and from integer nanoseconds (the nodes) pick the same segment
    i = int(np.searchsorted(ts, t + SNAP_S, side="right")) - 1
    if i < 0:
        raise SampleNotAvailable(f"t = {t:.6f} s: before the first desired sample ({ts[0]:.6f} s)")
    if mode is ReferenceMode.HOLD:
        if samples.qdd is None:
            raise ParameterError("reference_mode hold: expected samples with accelerations (sampled from "
                                 "the reference), got positions and velocities only")
        return samples.q[i], samples.qd[i], samples.qdd[i]
    if mode is ReferenceMode.HERMITE:
        if i + 1 >= len(ts):
            raise SampleNotAvailable(f"t = {t:.6f} s: beyond the newest desired sample ({ts[-1]:.6f} s)")
        return hermite(max(t - ts[i], 0.0), ts[i + 1] - ts[i], samples.q[i], samples.qd[i], samples.q[i + 1],
                       samples.qd[i + 1])
    if mode is ReferenceMode.FD:
        if i + 1 >= len(ts):
            raise SampleNotAvailable(f"t = {t:.6f} s: finite differences need the sample after "
                                     f"{ts[i]:.6f} s (newest {ts[-1]:.6f} s)")
        if i == 0:  # no sample before the first: one-sided (forward) differences
            if len(ts) < 3:
                raise SampleNotAvailable(f"t = {t:.6f} s: finite differences need 3 samples, have {len(ts)}")
            qd, qdd = central_differences(ts[0], ts[1], ts[2], samples.q[0], samples.q[1], samples.q[2])
            qd = qd - qdd * (ts[1] - ts[0])
            return samples.q[0], qd, qdd
        qd, qdd = central_differences(ts[i - 1], ts[i], ts[i + 1], samples.q[i - 1], samples.q[i],
                                      samples.q[i + 1])
        return samples.q[i], qd, qdd
    raise ParameterError(f"reference_mode: expected a sampled mode ({[m.value for m in ReferenceMode if m.sampled]}), "
                         f"got {mode.value!r}")


def sample_reference(reference, rate_hz: float, t_end: float, *, t_start: float = 0.0) -> Samples:
    """Samples of an analytic reference at ``rate_hz``, from ``t_start`` to past ``t_end``.

    Sample k is at t_start + k / rate_hz, computed as the gait player computes it (integer
    nanoseconds, then seconds), so offline runs see exactly the values the stream carries. One
    sample beyond ``t_end`` (and at least up to it) is included, for the look-ahead.

    Parameters
    ----------
    reference : object with ``evaluate(t) -> (q, qd, qdd)`` on an array of times
    rate_hz : float
    t_end, t_start : float
        s.
    """
    if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
        raise ParameterError(f"rate_hz: expected a finite rate > 0, got {rate_hz!r}")
    dt_ns = int(round(1e9 / rate_hz))
    n = int(math.floor((t_end - t_start) * 1e9 / dt_ns + 1e-9)) + 2
    t = sample_times(int(round(t_start * 1e9)), dt_ns, n)
    q, qd, qdd = (np.asarray(x, dtype=float) for x in reference.evaluate(t))
    return Samples(t, q, qd, qdd)


def sample_times(start_ns: int, dt_ns: int, n: int) -> np.ndarray:
    """t_k = (start_ns + k dt_ns) * 1e-9, k = 0..n-1: the player's sample times, s."""
    return (int(start_ns) + np.arange(int(n), dtype=np.int64) * int(dt_ns)) * 1e-9


class StreamedReference:
    """t -> :func:`evaluate` (samples, t, mode), for one or many rows: the controller's view.

    ``samples`` may hold several references side by side (shape (K, C, 6)); ``index`` (N,) then
    picks, for each of N rows, its reference's column, so the result is (N, 6). The last time
    asked is memoised (a loop asks several times per step); the returned arrays must not be
    modified.

    Parameters
    ----------
    samples : Samples
    mode : ReferenceMode
        A sampled mode (hermite, hold, fd).
    index : array_like of int, (N,), optional
        Column of ``samples`` for each row; None returns the samples' own shape.
    """

    def __init__(self, samples: Samples, mode: ReferenceMode, index=None):
        self.samples = samples
        self.mode = ReferenceMode.parse(mode)
        if not self.mode.sampled:
            raise ParameterError(f"reference_mode: expected a sampled mode "
                                 f"({[m.value for m in ReferenceMode if m.sampled]}), got {self.mode.value!r}")
        self.index = None if index is None else np.asarray(index, dtype=int)
        self._memo = (None, None)

    def __call__(self, t: float):
        if self._memo[0] == t:
            return self._memo[1]
        vals = evaluate(self.samples, t, self.mode)
        if self.index is not None:
            vals = tuple(np.asarray(v)[self.index] for v in vals)
        self._memo = (t, vals)
        return vals


class _View:
    """The arrays of a :class:`StreamBuffer` in the shape :func:`evaluate` reads (no copies, no
    re-validation: the buffer validated each sample as it came)."""

    __slots__ = ("t", "q", "qd", "qdd")

    def __init__(self, t, q, qd, qdd=None):
        self.t, self.q, self.qd, self.qdd = t, q, qd, qdd


class SampleRejected(ExoError, ValueError):
    """A streamed sample that is not taken: out of order, a duplicate, or not six finite joints."""


class StreamBuffer:
    """The desired samples received so far, as the controller node evaluates them.

    Samples arrive one at a time with their stamp (integer ns). Times are kept relative to the
    first sample's stamp (``base_ns``): t_k = (stamp_k - base_ns) * 1e-9 s, so a stream that starts
    at 0 (lock-step) gives exactly the sample times of the offline runner
    (:func:`sample_times`), and :meth:`evaluate` is :func:`evaluate` on the samples received
    (``fd``: the same code; ``hermite``: a fast path tested against it to 1e-12,
    ``test/test_desired_modes.py``).

    Only the newest ``capacity`` samples are kept (the state being answered is always near the
    newest ones); a sample whose stamp is not after the newest one's is rejected
    (:class:`SampleRejected`), never inserted.

    Parameters
    ----------
    mode : ReferenceMode
        ``hermite`` or ``fd`` (``hold`` needs accelerations, which a JointState does not carry:
        the node serves it from its own copy of the reference).
    capacity : int
        Samples kept (at least 8).
    """

    def __init__(self, mode: ReferenceMode, capacity: int = 4096):
        self.mode = ReferenceMode.parse(mode)
        if self.mode not in (ReferenceMode.HERMITE, ReferenceMode.FD):
            raise ParameterError(f"reference_mode: expected 'hermite' or 'fd' for a stream of positions and "
                                 f"velocities, got {self.mode.value!r}")
        if int(capacity) < 8:
            raise ParameterError(f"capacity: expected at least 8 samples, got {capacity!r}")
        self.capacity = int(capacity)
        self._t = np.empty(self.capacity)
        self._q = np.empty((self.capacity, 6))
        self._qd = np.empty((self.capacity, 6))
        self.n = 0
        self.base_ns: int | None = None
        self.newest_ns: int | None = None
        #: the oldest kept sample is the stream's first (forward differences apply only there)
        self._from_start = True
        self._last_i = -1      # the segment of the last evaluation (hermite's fast path)
        self._seg_i = -1       # the segment whose [q0, dt qd0, q1, dt qd1] is in _seg
        self._seg = None

    def __len__(self) -> int:
        return self.n

    def push(self, stamp_ns: int, q, qd) -> None:
        """Append one sample (6 positions, rad; 6 velocities, rad/s; model joint order).

        Raises
        ------
        SampleRejected
            If the stamp is not after the newest sample's or the values are not 6 finite numbers.
        """
        stamp_ns = int(stamp_ns)
        if self.newest_ns is not None and stamp_ns <= self.newest_ns:
            raise SampleRejected(f"desired sample stamped {stamp_ns} ns: expected a stamp after the newest "
                                 f"({self.newest_ns} ns); out of order or duplicate, skipped")
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        if q.shape != (6,) or qd.shape != (6,) or not (np.isfinite(q).all() and np.isfinite(qd).all()):
            raise SampleRejected(f"desired sample stamped {stamp_ns} ns: expected 6 finite positions and "
                                 f"velocities, got {q.tolist()} and {qd.tolist()}")
        if self.base_ns is None:
            self.base_ns = stamp_ns
        if self.n == self.capacity:  # keep the newer half
            keep = self.capacity // 2
            for a in (self._t, self._q, self._qd):
                a[:keep] = a[self.n - keep:self.n]
            self.n = keep
            self._from_start = False
            self._last_i = self._seg_i = -1
        self._t[self.n] = (stamp_ns - self.base_ns) * 1e-9
        self._q[self.n] = q
        self._qd[self.n] = qd
        self.n += 1
        self.newest_ns = stamp_ns

    def time_of(self, stamp_ns: int) -> float:
        """Seconds since the first sample of a stamp (ns)."""
        if self.base_ns is None:
            raise SampleNotAvailable("no desired sample yet")
        return (int(stamp_ns) - self.base_ns) * 1e-9

    def evaluate(self, stamp_ns: int):
        """q_d, qd_d, qdd_d (6,) at a state's stamp, by the buffer's mode.

        Raises
        ------
        SampleNotAvailable
            Before the first sample, or while the look-ahead sample has not arrived.
        """
        if self.n == 0:
            raise SampleNotAvailable("no desired sample yet")
        n = self.n
        t = self.time_of(stamp_ns)
        if self.mode is ReferenceMode.HERMITE:
            return self._hermite(t)
        view = _View(self._t[:n], self._q[:n], self._qd[:n])
        if not self._from_start and self.mode is ReferenceMode.FD and t < view.t[1]:
            raise SampleNotAvailable(f"t = {t:.6f} s: older than the samples kept")
        return evaluate(view, t, self.mode)

    def _segment(self, t: float) -> int:
        """The latest sample at or before t (within SNAP_S), as :func:`evaluate` picks it; the
        previous answer is tried first (states advance through the samples in order)."""
        ts, n, i = self._t, self.n, self._last_i
        x = t + SNAP_S
        if not (0 <= i < n and ts[i] <= x and (i + 1 >= n or x < ts[i + 1])):
            i = int(np.searchsorted(ts[:n], x, side="right")) - 1
            self._last_i = i
        return i

    def _hermite(self, t: float):
        """:func:`evaluate` in ``hermite`` mode on the samples kept, as one (3, 4) x (4, 6)
        product per call (the reference path costs ~30 small-array operations; the two agree to
        rounding: ``test/test_desired_modes.py``)."""
        if not math.isfinite(t):
            raise ParameterError(f"t: expected a finite time, got {t!r}")
        i = self._segment(t)
        if i < 0:
            raise SampleNotAvailable(f"t = {t:.6f} s: before the first desired sample ({self._t[0]:.6f} s)")
        if i + 1 >= self.n:
            raise SampleNotAvailable(f"t = {t:.6f} s: beyond the newest desired sample ({self._t[self.n - 1]:.6f} s)")
        t0 = float(self._t[i])
        dt = float(self._t[i + 1]) - t0
        if self._seg_i != i:
            self._seg = np.stack((self._q[i], dt * self._qd[i], self._q[i + 1], dt * self._qd[i + 1]))
            self._seg_i = i
        u = max(t - t0, 0.0) / dt
        u2 = u * u
        u3 = u2 * u
        d1, d2 = 1.0 / dt, 1.0 / (dt * dt)
        basis = np.array(((2 * u3 - 3 * u2 + 1, u3 - 2 * u2 + u, -2 * u3 + 3 * u2, u3 - u2),
                          ((6 * u2 - 6 * u) * d1, (3 * u2 - 4 * u + 1) * d1, (-6 * u2 + 6 * u) * d1, (3 * u2 - 2 * u) * d1),
                          ((12 * u - 6) * d2, (6 * u - 4) * d2, (-12 * u + 6) * d2, (6 * u - 2) * d2)))
        out = basis @ self._seg
        return out[0], out[1], out[2]

    def sample_time_at(self, stamp_ns: int) -> float:
        """Time of the latest sample at or before a stamp, s (the ``hold`` mode's sample). Only
        once a sample after the stamp has arrived is it sure that no later one is still coming.

        Raises
        ------
        SampleNotAvailable
            Before the first sample, or while no sample after the stamp has arrived.
        """
        if self.n == 0:
            raise SampleNotAvailable("no desired sample yet")
        t = self.time_of(stamp_ns)
        i = int(np.searchsorted(self._t[:self.n], t + SNAP_S, side="right")) - 1
        if i < 0:
            raise SampleNotAvailable(f"t = {t:.6f} s: before the first desired sample kept")
        if i + 1 >= self.n:
            raise SampleNotAvailable(f"t = {t:.6f} s: no sample after it yet (newest {self._t[self.n - 1]:.6f} s)")
        return float(self._t[i])

    def hold(self):
        """The newest sample held: (q, qd, zeros) (6,): what the controller tracks while the
        stream is late."""
        if self.n == 0:
            raise SampleNotAvailable("no desired sample yet")
        return self._q[self.n - 1].copy(), self._qd[self.n - 1].copy(), np.zeros(6)

    def beyond_ns(self, stamp_ns: int) -> int | None:
        """How far a stamp lies past the newest sample, ns (negative inside the stream; None
        before any sample)."""
        return None if self.newest_ns is None else int(stamp_ns) - self.newest_ns


class Wait(enum.Enum):
    """Why :meth:`StreamFollower.at` gives no desired state for a state (keep it pending)."""

    #: the samples it needs have not arrived yet (lock-step: the plant waits for the answer)
    FOR_SAMPLES = "for_samples"
    #: the stream is late by more than the timeout: no command (the plant's safe torque)
    STREAM_LOST = "stream_lost"


@dataclass(frozen=True)
class DesiredAt:
    """The desired state for one measured state: q_d, qd_d, qdd_d (6,), rad, rad/s, rad/s^2, at
    ``t`` s since the stream's first sample; ``held``: the newest sample held (the stream late)."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    t: float
    held: bool = False


class StreamFollower:
    """What the controller node does with the desired stream, without ROS: samples in, the
    desired state for each measured state out (the ``pendulum_control`` shape: the node only
    converts messages).

    :meth:`at` answers a state's stamp by ``mode`` (``hermite`` / ``fd`` from the samples;
    ``exact`` / ``hold`` from ``reference``, phase 0 at the first sample). When the samples a
    state needs are missing it returns :attr:`Wait.FOR_SAMPLES` (keep the state; in lock-step
    nothing moves until they arrive, so a run is deterministic) unless the caller says the state
    ``superseded`` a waiting one (time is moving on without us: the stream is late), or the
    stream's publisher is gone (:meth:`source_gone`: the samples will never come; in lock-step
    nothing supersedes a waiting state, so without this a dead player would hold the run until
    the plant's bound for a live controller). From then on, until samples cover the states
    again, each state is answered at once on the newest sample held (``held``), for at most
    ``stream_timeout_s`` past it; beyond, :attr:`Wait.STREAM_LOST`.
    Transitions are queued as events (:meth:`take_events`): ``desired_stream_lost``,
    ``desired_stream_resumed``.

    Parameters
    ----------
    mode : ReferenceMode
    reference : object with ``evaluate(t)``, optional
        The analytic reference (``exact`` and ``hold`` modes).
    stream_timeout_s : float
        s, >= 0.
    """

    def __init__(self, mode: ReferenceMode, reference=None, stream_timeout_s: float = 0.05):
        self.mode = ReferenceMode.parse(mode)
        if self.mode in (ReferenceMode.EXACT, ReferenceMode.HOLD) and reference is None:
            raise ParameterError(f"reference_mode {self.mode.value}: expected the analytic reference, got none")
        if not (isinstance(stream_timeout_s, (int, float)) and math.isfinite(stream_timeout_s) and stream_timeout_s >= 0):
            raise ParameterError(f"stream_timeout_s: expected a finite number of seconds >= 0, got {stream_timeout_s!r}")
        self.reference = reference
        self.buffer = StreamBuffer(ReferenceMode.FD if self.mode is ReferenceMode.FD else ReferenceMode.HERMITE)
        self.timeout_ns = int(round(stream_timeout_s * 1e9))
        self.late = False      # answering at once on held samples
        self.lost = False      # past the timeout: no command
        self.gone = False      # the stream's publisher left (until a sample arrives again)
        self.held = 0
        self.unanswered = 0
        self._events: list[tuple[str, dict]] = []

    def push(self, stamp_ns: int, q, qd) -> None:
        """One sample (raises :class:`SampleRejected`, see :meth:`StreamBuffer.push`)."""
        self.buffer.push(stamp_ns, q, qd)
        self.gone = False

    def source_gone(self) -> None:
        """The stream has no publisher any more: a state waiting for samples is late, not waiting
        (the next :meth:`at` holds or loses it). A sample arriving again undoes it."""
        self.gone = True

    def _lookup(self, ns: int):
        t = self.buffer.time_of(ns)
        if self.mode is ReferenceMode.EXACT:
            return (*self.reference.evaluate(t), t)
        if self.mode is ReferenceMode.HOLD:
            return (*self.reference.evaluate(self.buffer.sample_time_at(ns)), t)
        return (*self.buffer.evaluate(ns), t)

    def at(self, stamp_ns: int, superseded: bool = False) -> "DesiredAt | Wait":
        """The desired state at a measured state's stamp, or why there is none yet."""
        try:
            q, qd, qdd, t = self._lookup(stamp_ns)
        except SampleNotAvailable:
            if not (superseded or self.late or self.gone):
                return Wait.FOR_SAMPLES
            self.late = True
            beyond = self.buffer.beyond_ns(stamp_ns)
            if beyond is None or beyond > self.timeout_ns:
                self.unanswered += 1
                if not self.lost:
                    self.lost = True
                    self._events.append((STREAM_LOST, {
                        "stamp_ns": int(stamp_ns), "newest_sample_ns": self.buffer.newest_ns,
                        "stream_timeout_s": self.timeout_ns * 1e-9}))
                return Wait.STREAM_LOST
            self.held += 1
            q, qd, qdd = self.buffer.hold()
            return DesiredAt(q, qd, qdd, self.buffer.time_of(stamp_ns), held=True)
        self.late = False
        if self.lost:
            self.lost = False
            self._events.append((STREAM_RESUMED, {"stamp_ns": int(stamp_ns)}))
        return DesiredAt(q, qd, qdd, t)

    def take_events(self) -> list[tuple[str, dict]]:
        """The transitions since the last call, oldest first: (event name, fields)."""
        if not self._events:  # (the common case: asked for every state answered)
            return []
        out, self._events = self._events, []
        return out
