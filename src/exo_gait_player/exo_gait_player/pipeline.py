"""From a walking recording to a smooth periodic reference: :func:`process_recording`.

:func:`process` is the sequence of named stages below; each takes and returns small dataclasses
(every setting is a keyword argument, recorded in ``GaitReference.settings``):

1. :func:`time_in_seconds` -- a time-normalised file (sidecar ``time_is_normalized``) needs
   ``period_s`` to put its time in seconds;
2. :func:`to_uniform_grid` -- samples on a uniform time grid (rounding jitter is ignored,
   irregular samples are interpolated), sample rate checked against the filter;
3. :func:`fill_channel_gaps` -- NaN gaps up to ``max_gap_s`` filled (PCHIP), longer ones rejected;
4. :func:`lowpass_channels` -- zero-phase Butterworth low-pass (``cutoff_hz``, ``filter_order``,
   edge extension ``edge``);
5. :func:`find_heel_strikes` -- the file's right heel strikes when present (``events="auto"``),
   else detected from the kinematics (:mod:`~exo_gait_player.events`); detection always runs so
   that its agreement with the file's events is reported;
6. :func:`segment_cycles` -- cycles between consecutive right heel strikes; partial strides at
   the ends are listed; cycles are rejected for their duration (more than
   ``max_duration_deviation`` from the median) or their shape (robust z-score of the RMS distance
   to the other cycles above ``shape_z_limit`` and above ``shape_min_rms_deg``; needs 3 or more
   cycles); the reason is listed for every rejected cycle;
7. :func:`ensemble_average` -- time-normalised cycles (``n_points`` samples, 0-100 %), ensemble
   mean and SD, period = mean duration of the accepted cycles;
8. :func:`fit_mean_cycle` -- the mean cycle is closed (the end-minus-start mismatch is removed by
   a linear ramp, and reported) and fitted by a truncated Fourier series of ``n_harmonics``
   harmonics; :func:`fit_pelvis` does the same for the pelvis height about its mean;
9. :func:`build_report` -- the :class:`ProcessingReport`: the cycles with reasons, the file and
   detected events and their agreement, the filter settings, the fit residual, and the peak
   |qdd_d| per joint next to the peak of the unfiltered (and of the filtered) second finite
   difference (:func:`peak_accelerations`).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicSpline

from exo_dynamics.joints import JOINT_NAMES

from .errors import GaitDataError, ParameterError, TooFewCyclesError, file_error
from .events import (DETECTORS, HS_ERROR_MS, HS_OFFSET_S, ankle_posterior_times, detect_heel_strikes,
                     match_events, segment_lengths)
from .filtering import EDGE_MODES, check_filter_rate, fill_gaps, lowpass, uniform_grid
from .fourier import fit_series
from .grf import ForcePlateEvents, GroundReactionForces, force_plate_events, read_grf, read_grf_c3d
from .readers import NO_MOTION_DEG, read_recording
from .recording import GaitRecording
from .reference import PERIOD_RANGE_S, GaitReference, check_period

__all__ = [
    "process_recording", "process", "ProcessingReport", "DEFAULTS", "EVENT_CHOICES", "CycleStatus", "EventSource",
    "Cycle", "TimeBase", "UniformSamples", "Channels", "HeelStrikes", "Segmentation", "Ensemble",
    "FourierFit", "PelvisFit", "time_in_seconds", "to_uniform_grid", "fill_channel_gaps",
    "lowpass_channels", "find_heel_strikes", "segment_cycles", "ensemble_average", "fit_mean_cycle",
    "fit_pelvis", "peak_accelerations", "build_report",
]

#: Default processing settings (the paper's filter; the rest are this project's choices).
DEFAULTS = dict(
    cutoff_hz=8.0, filter_order=4, edge="auto", pad_s=1.0, max_gap_s=0.1,
    events="auto", detector="ankle_anterior", detector_offset_ms=None, use_pelvis_tilt=True,
    subject=None, thigh_length_m=None, shank_length_m=None, height_m=None, min_stride_s=0.5,
    n_points=101, n_harmonics=8, min_cycles=1, max_duration_deviation=0.2,
    shape_z_limit=3.5, shape_min_rms_deg=3.0, include_pelvis=True, period_s=None,
    event_tolerance_ms=20.0, one_cycle=False,
    grf_threshold_n=20.0, grf_min_contact_s=0.05, grf_min_swing_s=0.1,
)

#: Values of the ``events`` option.
EVENT_CHOICES = ("auto", "force_plates", "file", "kinematic")

#: Largest start-to-end difference (deg) for which a one-cycle file counts as already closed
#: (its last sample is the next cycle's first).
ONE_CYCLE_CLOSED_DEG = 0.5


class CycleStatus(str, enum.Enum):
    """What became of one stride (the JSON value is the lower-case name)."""

    ACCEPTED = "accepted"
    REJECTED = "rejected"
    PARTIAL = "partial"


class EventSource(str, enum.Enum):
    """Where the right heel strikes that cut the cycles came from."""

    FILE = "file"
    KINEMATIC = "kinematic"
    FORCE_PLATES = "force_plates"
    FORCE_PLATES_AND_KINEMATIC = "force_plates+kinematic"


# ------------------------------------------------------------------------------------------------
# the stage results
# ------------------------------------------------------------------------------------------------

@dataclass
class Cycle:
    """One stride between two right heel strikes (or a partial one at an end of the file).

    Attributes
    ----------
    start_s, end_s : float
        Its bounds, s.
    status : CycleStatus
    reason : str or None
        Why it was rejected, or why it is partial.
    cycle_deg : ndarray, shape (n_points, 6), or None
        Filtered clinical angles at 0-100 % of the stride, deg (complete strides only).
    pelvis_m : ndarray, shape (n_points,), or None
        Filtered pelvis height at 0-100 % of the stride, m.
    """

    start_s: float
    end_s: float
    status: CycleStatus
    reason: str | None = None
    cycle_deg: np.ndarray | None = None
    pelvis_m: np.ndarray | None = None

    @property
    def duration_s(self) -> float:
        """end_s - start_s, s."""
        return self.end_s - self.start_s

    def to_dict(self) -> dict:
        """The report's JSON form: start_s, end_s, duration_s, status, reason."""
        return dict(start_s=self.start_s, end_s=self.end_s, duration_s=self.duration_s,
                    status=self.status.value, reason=self.reason)


@dataclass(frozen=True)
class TimeBase:
    """Stage 1: the recording's time in seconds.

    Attributes
    ----------
    time_s : ndarray, shape (N,)
        Sample times, s (scaled by ``period_s`` for a time-normalised file).
    events_s : dict of str to ndarray
        The file's events on the same time base, s.
    normalized : bool
        The file's time was a fraction of one cycle.
    edge : str
        The filter edge extension that applies (``"auto"`` resolved).
    """

    time_s: np.ndarray
    events_s: dict
    normalized: bool
    edge: str


@dataclass(frozen=True)
class Channels:
    """The signals the pipeline filters, on one time base.

    Attributes
    ----------
    angles_deg : ndarray, shape (M, 6)
        Clinical angles, deg, ``JOINT_NAMES`` order.
    pelvis_y_m : ndarray, shape (M,), or None
        Pelvis height, m.
    pelvis_tilt_deg : ndarray, shape (M,), or None
        Pelvis tilt, deg, + = posterior.
    """

    angles_deg: np.ndarray
    pelvis_y_m: np.ndarray | None = None
    pelvis_tilt_deg: np.ndarray | None = None


@dataclass(frozen=True)
class UniformSamples:
    """Stage 2: the channels on a uniform grid.

    Attributes
    ----------
    grid_s : ndarray, shape (M,)
        Uniform sample times, s.
    fs_hz : float
        Sample rate, Hz.
    grid_mode : str
        ``"uniform"`` (samples kept) or ``"resampled"`` (linearly interpolated).
    max_jitter_s : float
        Largest deviation of the file's times from a uniform grid, s.
    channels : Channels
        Still with NaN gaps.
    """

    grid_s: np.ndarray
    fs_hz: float
    grid_mode: str
    max_jitter_s: float
    channels: Channels


@dataclass
class HeelStrikes:
    """Stage 5: the right heel strikes that cut the cycles, and how they compare.

    Attributes
    ----------
    times_s : ndarray, shape (n,)
        Right heel strikes used, sorted, within the recording, s.
    source : EventSource
    detail : str
        Where exactly they came from (the file's event method, or the detector settings).
    file_events_s : dict of str to ndarray
        The file's events, s.
    detected_s : dict of str to ndarray
        Kinematically detected heel strikes ``l_hs`` / ``r_hs``, s.
    file_events_kind : str
        The file's event method (sidecar ``events_method``) or where they were read from.
    agreement : dict of str to list of dict
        Per file heel-strike side: :func:`~exo_gait_player.events.match_events` pairs
        (detected minus file, ms).
    detector_notes : list of str
    segment_lengths_m : tuple of 7 float
        Model segment lengths used by the detector, m.
    segment_lengths_note : str
    force_plates : ForcePlateEvents or None
        The contacts and events of the force file, when one was given.
    sources : tuple of EventSource
        Where each of ``times_s`` came from.
    expected_error : dict of str to str
        What is known of the error of the events used, per source.
    recording_range_s : (float, float)
        First and last sample of the kinematics, s.
    """

    times_s: np.ndarray
    source: EventSource
    detail: str
    file_events_s: dict
    detected_s: dict
    file_events_kind: str
    agreement: dict
    detector_notes: list
    segment_lengths_m: tuple
    segment_lengths_note: str
    force_plates: ForcePlateEvents | None = None
    sources: tuple = ()
    expected_error: dict = field(default_factory=dict)
    recording_range_s: tuple = (-np.inf, np.inf)

    @property
    def differences_ms(self) -> list:
        """|detected - file| of every matched pair, ms."""
        return [abs(p["difference_ms"]) for v in self.agreement.values() for p in v
                if p["difference_ms"] is not None]

    @property
    def missed(self) -> int:
        """File heel strikes with no detected one within 0.2 s."""
        return sum(p["difference_ms"] is None for v in self.agreement.values() for p in v)

    @property
    def max_abs_difference_ms(self) -> float | None:
        """Largest |detected - file|, ms, or None without file heel strikes."""
        d = self.differences_ms
        return max(d) if d else None

    def to_dict(self, tolerance_ms: float) -> dict:
        """The report's ``events`` entry (JSON-able)."""
        mx = self.max_abs_difference_ms
        return {
            "used": self.source.value, "used_detail": self.detail,
            "file": {k: v.tolist() for k, v in self.file_events_s.items()},
            "detected": {k: v.tolist() for k, v in self.detected_s.items()},
            "file_events_kind": self.file_events_kind,
            "agreement": self.agreement,
            "max_abs_difference_ms": mx,
            "missed": self.missed,
            "within_tolerance": None if mx is None else bool(mx <= tolerance_ms and self.missed == 0),
            "detector_notes": self.detector_notes,
            "segment_lengths_m": list(self.segment_lengths_m),
            "expected_error": self.expected_error,
            "force_plates": None if self.force_plates is None else self._plates_dict(),
        }

    def _plates_dict(self) -> dict:
        d = self.force_plates.to_dict()
        d["used_s"] = [float(t) for t, s in zip(self.times_s, self.sources) if s is EventSource.FORCE_PLATES]
        d["kinematic_filled_s"] = [float(t) for t, s in zip(self.times_s, self.sources)
                                   if s is EventSource.KINEMATIC]
        lo, hi = self.recording_range_s

        def plate(side):
            t = self.force_plates.times(side, "hs")
            return t[(t >= lo) & (t <= hi)]

        d["detected_minus_plates"] = {f"{s}_hs": match_events(plate(s), self.detected_s[f"{s}_hs"], 0.2)[0]
                                      for s in ("r", "l")}
        d["file_minus_plates"] = {k: match_events(plate(k[0]), v, 0.2)[0]
                                  for k, v in self.file_events_s.items() if k in ("r_hs", "l_hs")}
        return d


@dataclass
class Segmentation:
    """Stage 6: every stride with its status.

    Attributes
    ----------
    cycles : list of Cycle
        All strides, partial ones included, sorted by start time.
    accepted : list of Cycle
        The accepted complete cycles, in time order.
    percent : ndarray, shape (n_points,)
        The 0-100 % grid of the time-normalised cycles.
    shape_note : str or None
        Why the shape test was not applied, if it was not.
    """

    cycles: list
    accepted: list
    percent: np.ndarray
    shape_note: str | None = None


@dataclass(frozen=True)
class Ensemble:
    """Stage 7: the ensemble of the accepted cycles.

    Attributes
    ----------
    percent : ndarray, shape (P,)
        0-100 % grid.
    stack_deg : ndarray, shape (n, P, 6)
        The accepted cycles, clinical deg.
    mean_deg : ndarray, shape (P, 6)
        Ensemble mean, deg.
    sd_deg : ndarray, shape (P, 6), or None
        Ensemble SD (ddof 1), deg; None with a single cycle.
    period_s : float
        Mean duration of the accepted cycles, s.
    """

    percent: np.ndarray
    stack_deg: np.ndarray
    mean_deg: np.ndarray
    sd_deg: np.ndarray | None
    period_s: float


@dataclass(frozen=True)
class FourierFit:
    """Stage 8: the closed mean cycle's Fourier series.

    Attributes
    ----------
    coefficients_deg : ndarray, shape (6, 2H + 1)
        Clinical degrees, layout of :mod:`~exo_gait_player.fourier`.
    closure_gap_deg : ndarray, shape (6,)
        End-minus-start mismatch of the mean cycle, removed by a linear ramp, deg.
    residual_deg : ndarray, shape (P - 1, 6)
        Closed mean minus series at the cycle's samples (last one excluded), deg.
    """

    coefficients_deg: np.ndarray
    closure_gap_deg: np.ndarray
    residual_deg: np.ndarray

    def to_dict(self) -> dict:
        """The report's ``fit`` entry."""
        return {
            "n_harmonics": (self.coefficients_deg.shape[1] - 1) // 2,
            "closure_gap_deg": dict(zip(JOINT_NAMES, self.closure_gap_deg.tolist())),
            "residual_rms_deg": dict(zip(JOINT_NAMES, np.sqrt(np.mean(self.residual_deg ** 2, axis=0)).tolist())),
            "residual_max_deg": dict(zip(JOINT_NAMES, np.max(np.abs(self.residual_deg), axis=0).tolist())),
        }


@dataclass(frozen=True)
class PelvisFit:
    """Stage 8 for the pelvis height.

    Attributes
    ----------
    coefficients_m : ndarray, shape (2H + 1,), or None
        Fourier series of the pelvis height about its cycle mean, m (a0 = 0).
    note : str
        What was done, or why there is no series.
    """

    coefficients_m: np.ndarray | None
    note: str


@dataclass
class ProcessingReport:
    """What :func:`process_recording` did, in numbers (``to_dict`` is JSON-able)."""

    source: str
    file: str | None
    settings: dict
    sampling: dict
    gaps_filled: dict
    events: dict
    cycles: list
    n_accepted: int
    period_s: float
    fit: dict
    peak_qdd: dict
    pelvis: dict
    conventions: dict
    warnings: list = field(default_factory=list)
    #: accepted cycles, time-normalised: (n_accepted, n_points, 6) clinical degrees (not in to_dict)
    cycles_deg: np.ndarray | None = None

    def to_dict(self) -> dict:
        """Everything but the per-cycle arrays, as plain JSON-able values."""
        from .reference import _jsonable

        d = {k: getattr(self, k) for k in (
            "source", "file", "settings", "sampling", "gaps_filled", "events", "cycles",
            "n_accepted", "period_s", "fit", "peak_qdd", "pelvis", "conventions", "warnings")}
        return _jsonable(d)

    def format_text(self) -> str:
        """A human-readable summary (what the CLI prints)."""
        L = []
        L.append(f"source: {self.source}")
        s = self.sampling
        L.append(f"sampling: {s['sample_rate_hz']:.4g} Hz, {s['n_samples']} samples, "
                 f"{s['duration_s']:.3f} s, grid {s['grid_mode']} (max jitter {1000 * s['max_jitter_s']:.2f} ms)")
        st = self.settings
        L.append(f"filter: Butterworth low-pass, design order {st['filter_order']} run forward-backward "
                 f"(zero phase, sos), cut-off {st['cutoff_hz']:g} Hz, edge extension '{st['edge_applied']}' ({st['pad_s']:g} s)")
        if any(self.gaps_filled.values()):
            L.append("gaps filled (samples): " + ", ".join(f"{k} {v}" for k, v in self.gaps_filled.items() if v))
        ev = self.events
        L.append(f"heel strikes used: {ev['used']} ({ev['used_detail']})")
        for side in ("r_hs", "l_hs"):
            L.append(f"  {side}: file {_fmt_times(ev['file'].get(side))}; "
                     f"detected ({st['detector']}) {_fmt_times(ev['detected'].get(side))}")
        if ev["agreement"]:
            L.append(f"  agreement detected - file ({ev['file_events_kind']}):")
            for side, pairs in ev["agreement"].items():
                for p in pairs:
                    dm = "missed" if p["difference_ms"] is None else f"{p['difference_ms']:+.1f} ms"
                    L.append(f"    {side} {p['reference_s']:.4f} s: {dm}")
            mx = ev["max_abs_difference_ms"]
            if mx is not None:
                L.append(f"  max |difference| {mx:.1f} ms (tolerance {st['event_tolerance_ms']:g} ms): "
                         f"{'within' if ev['within_tolerance'] else 'NOT within'}")
        fp = ev.get("force_plates")
        if fp:
            L.append(f"  force plates ({fp['assignment']}, {fp['threshold_n']:g} N): "
                     + "; ".join(f"{k} {_fmt_times(v)}" for k, v in fp["events_s"].items()))
            for c in fp["contacts"]:
                if c["pairing"] and c["pairing"].startswith("not paired"):
                    L.append(f"    contact on {c['channel']} {_fmt_times([c['on_s'] or c['off_s']])} s {c['pairing']}")
            for side, pairs in fp["detected_minus_plates"].items():
                for p in pairs:
                    dm = "missed" if p["difference_ms"] is None else f"{p['difference_ms']:+.1f} ms"
                    L.append(f"    detected - plate {side} {p['reference_s']:.4f} s: {dm}")
        for k, v in (ev.get("expected_error") or {}).items():
            L.append(f"  expected error ({k}): {v}")
        L.append(f"cycles: {self.n_accepted} accepted of {sum(c['status'] != 'partial' for c in self.cycles)} complete")
        for c in self.cycles:
            extra = f" -- {c['reason']}" if c.get("reason") else ""
            L.append(f"  [{c['status']}] {c['start_s']:.3f}-{c['end_s']:.3f} s ({c['duration_s']:.3f} s){extra}")
        L.append(f"period: {self.period_s:.4f} s; Fourier harmonics {self.fit['n_harmonics']}")
        L.append("per joint: closure gap (deg) / fit residual RMS (deg) / peak |qdd_d| (deg/s^2) / "
                 "raw FD peak / filtered FD peak")
        for j in JOINT_NAMES:
            L.append(f"  {j:8s} {self.fit['closure_gap_deg'][j]:+7.2f} {self.fit['residual_rms_deg'][j]:7.3f} "
                     f"{self.peak_qdd['reference_deg_s2'][j]:9.0f} {self.peak_qdd['raw_fd_deg_s2'][j]:11.0f} "
                     f"{self.peak_qdd['filtered_fd_deg_s2'][j]:11.0f}")
        L.append(f"pelvis y: {'included' if self.pelvis['included'] else 'not included'} ({self.pelvis['note']})")
        for w in self.warnings:
            L.append(f"warning: {w}")
        return "\n".join(L)


def _fmt_times(v):
    if v is None or len(v) == 0:
        return "none"
    return "[" + ", ".join(f"{x:.4f}" for x in v) + "]"


def _check_settings(s: dict) -> dict:
    unknown = set(s) - set(DEFAULTS)
    if unknown:
        raise ParameterError(f"options: expected names among {sorted(DEFAULTS)}, got {sorted(unknown)}")
    out = dict(DEFAULTS)
    out.update(s)

    def pos(name, integer=False, allow_none=False):
        v = out[name]
        if v is None and allow_none:
            return
        ok = isinstance(v, (int, np.integer)) if integer else isinstance(v, (int, float, np.number))
        if not ok or isinstance(v, bool) or not (math.isfinite(float(v)) and float(v) > 0):
            kind = "a positive integer" if integer else "a positive number"
            raise ParameterError(f"{name}: expected {kind}, got {v!r}")

    for n in ("cutoff_hz", "pad_s", "max_gap_s", "min_stride_s", "max_duration_deviation",
              "shape_z_limit", "shape_min_rms_deg", "event_tolerance_ms", "grf_threshold_n",
              "grf_min_contact_s", "grf_min_swing_s"):
        pos(n)
    off = out["detector_offset_ms"]
    if off is not None and (isinstance(off, bool) or not isinstance(off, (int, float, np.number))
                            or not (math.isfinite(float(off)) and abs(float(off)) <= 100.0)):
        raise ParameterError(f"detector_offset_ms: expected None (the calibrated correction) or a number "
                             f"within +/- 100 ms, got {off!r}")
    for n in ("filter_order", "n_points", "n_harmonics", "min_cycles"):
        pos(n, integer=True)
    for n in ("period_s", "thigh_length_m", "shank_length_m", "height_m"):
        pos(n, allow_none=True)
    if out["period_s"] is not None:
        check_period(out["period_s"], "period_s")
    if out["edge"] not in EDGE_MODES + ("auto",):
        raise ParameterError(f"edge: expected one of {EDGE_MODES + ('auto',)}, got {out['edge']!r}")
    if out["events"] not in EVENT_CHOICES:
        raise ParameterError(f"events: expected one of {EVENT_CHOICES}, got {out['events']!r}")
    if out["detector"] not in DETECTORS:
        raise ParameterError(f"detector: expected one of {DETECTORS}, got {out['detector']!r}")
    if out["n_points"] < 2 * out["n_harmonics"] + 2:
        raise ParameterError(f"n_points: expected at least 2 n_harmonics + 2 = {2 * out['n_harmonics'] + 2}, "
                             f"got {out['n_points']}")
    return out


# ------------------------------------------------------------------------------------------------
# entry points
# ------------------------------------------------------------------------------------------------

def process_recording(path, *, reader_options: dict | None = None, grf=None, grf_xml=None, **options):
    """Read a recording and turn it into a :class:`GaitReference` plus a report.

    Parameters
    ----------
    path : str or Path
        ``.csv`` (project format), ``.mot`` / ``.sto`` (OpenSim) or ``.c3d``.
    reader_options : dict, optional
        Passed to the reader (e.g. ``{"columns": ColumnSpec(...)}``, ``{"knee_sign": -1}``).
    grf : str, Path or GroundReactionForces, optional
        Force-plate recording of the same trial on the same time base (``.mot`` / ``.sto`` with
        an ExternalLoads xml, or ``.c3d``; :mod:`~exo_gait_player.grf`). A ``.c3d`` recording
        with force platforms uses its own when none is given (and ``events`` allows plates).
    grf_xml : str or Path, optional
        The ExternalLoads xml of a ``.mot`` force file (default: ``<stem>.xml`` beside it).
    **options
        Processing settings, see :data:`DEFAULTS` and :func:`process`.

    Returns
    -------
    reference : GaitReference
    report : ProcessingReport

    Raises
    ------
    GaitDataError
        Bad input (the message names the file and the problem).
    ParameterError
        Bad options.
    """
    if grf is None and grf_xml is not None:
        raise ParameterError(f"grf_xml: expected a force file (grf) with it, got only {grf_xml}")
    rec = read_recording(path, **(reader_options or {}))
    if grf is not None and not isinstance(grf, GroundReactionForces):
        grf = read_grf(grf, xml=grf_xml)
    elif (grf is None and rec.metadata.get("reader") == "c3d" and rec.metadata.get("force_platforms", 0)
          and options.get("events", DEFAULTS["events"]) in ("auto", "force_plates")):
        grf = read_grf_c3d(path, require_contact=False)  # plates nobody stepped on give no events
    return process(rec, grf=grf, **options)




def process(rec: GaitRecording, *, grf: GroundReactionForces | None = None, **options):
    """Process an in-memory :class:`GaitRecording` (see :func:`process_recording`).

    ``grf`` (:class:`~exo_gait_player.grf.GroundReactionForces`, on the recording's time base)
    gives force-plate heel strikes. Keyword options (defaults in :data:`DEFAULTS`):

    cutoff_hz, filter_order, edge, pad_s
        Low-pass cut-off (Hz), design order, edge extension (``"auto"``: ``"periodic"`` for a
        time-normalised single cycle, else ``"odd"``), extension length (s).
    max_gap_s
        Longest NaN gap filled, s.
    events
        ``"auto"`` (force plates where a right heel strike landed on one, the kinematic detector
        for the other strides; else the file's right heel strikes if 2 or more; else detected),
        ``"force_plates"``, ``"file"``, ``"kinematic"`` (that source only).
    detector, detector_offset_ms, use_pelvis_tilt, subject, thigh_length_m, shank_length_m,
    height_m, min_stride_s
        Kinematic detector settings: the constant correction added to its times (None: the
        one calibrated on force plates, ``events.HS_OFFSET_S``); segment lengths of ``subject``
        (preset name, YAML path or ``exo_dynamics.Subject``), else Winter's fractions of
        ``height_m`` (default: the sidecar's subject height, else 1.75 m); ``thigh_length_m`` /
        ``shank_length_m`` override.
    grf_threshold_n, grf_min_contact_s, grf_min_swing_s
        Force-plate events: vertical force threshold (N), shortest contact and swing (s).
    n_points, n_harmonics
        Samples per normalised cycle; Fourier harmonics.
    min_cycles, max_duration_deviation, shape_z_limit, shape_min_rms_deg
        Acceptance of cycles.
    include_pelvis
        Add the pelvis vertical motion when the recording has it.
    period_s
        Cycle duration for a time-normalised recording, s.
    event_tolerance_ms
        The agreement required between detected and file events (reported, not enforced).

    Returns
    -------
    reference : GaitReference
    report : ProcessingReport
    """
    S = _check_settings(options)
    if grf is not None and not isinstance(grf, GroundReactionForces):
        raise ParameterError(f"grf: expected a GroundReactionForces (exo_gait_player.grf.read_grf), "
                             f"got {type(grf).__name__}")
    if grf is not None and (S["one_cycle"] or (rec.metadata or {}).get("time_is_normalized")):
        raise ParameterError("grf: expected no force plates with a one-cycle or time-normalised recording "
                             "(its ends are the heel strikes), got a force file")
    if S["one_cycle"]:
        rec = as_one_cycle(rec)
        if S["edge"] == "auto":
            S["edge"] = "periodic"
    warnings = []
    base = time_in_seconds(rec, S, warnings)
    samples = to_uniform_grid(rec, base.time_s, S, warnings)
    raw = fill_channel_gaps(samples, S, rec.path, warnings)
    filtered = lowpass_channels(raw.channels, samples.fs_hz, S, base.edge, rec.path)
    hs = find_heel_strikes(rec, samples.grid_s, filtered, base.events_s, S, grf)
    seg = segment_cycles(samples.grid_s, samples.fs_hz, filtered, hs, S, rec.path, warnings)
    ens = ensemble_average(seg, rec.path)
    fit = fit_mean_cycle(ens, S["n_harmonics"])
    pelvis = fit_pelvis(seg, rec, filtered, S)
    settings = _reference_settings(S, base.edge, hs, samples)
    if S["n_harmonics"] / ens.period_s > S["cutoff_hz"]:
        warnings.append(f"highest harmonic {S['n_harmonics'] / ens.period_s:.1f} Hz is above the filter cut-off "
                        f"{S['cutoff_hz']:g} Hz: fewer harmonics would be as accurate and smoother")
    ref = build_reference(rec, settings, hs, seg, ens, fit, pelvis)
    peak = peak_accelerations(ref, samples, raw.channels.angles_deg, filtered.angles_deg, seg.accepted)
    report = build_report(rec, ref, settings, samples, raw.gaps, hs, seg, ens, fit, pelvis, peak,
                          base.normalized, warnings, S)
    return ref, report


def as_one_cycle(rec: GaitRecording) -> GaitRecording:
    """The recording read as exactly one gait cycle, right heel strike to right heel strike.

    If the last sample does not repeat the first (within :data:`ONE_CYCLE_CLOSED_DEG`), the
    cycle is closed by appending the first sample one sample period after the last, so the
    period is the number of samples times the sample period. The right heel strikes are set at
    the two ends; the file's own events are kept in the metadata.
    """
    t = np.asarray(rec.time_s, float)
    if t.size < 3:
        raise file_error(rec.path, "time_s", "at least 3 samples of one gait cycle", f"{t.size}")
    dt = float(np.median(np.diff(t)))
    closed = np.nanmax(np.abs(rec.angles_deg[-1] - rec.angles_deg[0])) <= ONE_CYCLE_CLOSED_DEG
    changes = {"events_s": {"r_hs": np.array([t[0], t[-1] if closed else t[-1] + dt])},
               "metadata": {**(rec.metadata or {}), "one_cycle": {"closed_in_file": bool(closed),
                                                                  "file_events": {k: v.tolist() for k, v in
                                                                                  rec.events_s.items()}}}}
    if not closed:
        changes["time_s"] = np.append(t, t[-1] + dt)
        changes["angles_deg"] = np.vstack([rec.angles_deg, rec.angles_deg[:1]])
        for key in ("pelvis_x_m", "pelvis_y_m", "pelvis_tilt_deg"):
            x = getattr(rec, key)
            if x is not None:
                changes[key] = np.append(x, x[0] if key != "pelvis_x_m" else np.nan)
    return rec.with_changes(**changes)


# ------------------------------------------------------------------------------------------------
# stages
# ------------------------------------------------------------------------------------------------

def time_in_seconds(rec: GaitRecording, S: dict, warnings: list) -> TimeBase:
    """Stage 1: the time base in seconds.

    Parameters
    ----------
    rec : GaitRecording
        ``time_s`` shape (N,), s or (``metadata["time_is_normalized"]``) a fraction of a cycle.
    S : dict
        Checked settings (``period_s``, ``edge``, ``events``, ``one_cycle``).
    warnings : list of str
        Appended to (``period_s`` given for a recording in seconds).

    Returns
    -------
    TimeBase

    Raises
    ------
    GaitDataError
        Time normalised and no ``period_s``.
    ParameterError
        ``one_cycle`` with ``events="kinematic"``.
    """
    meta = rec.metadata or {}
    t = rec.time_s.copy()
    events = {k: v.copy() for k, v in rec.events_s.items()}
    normalized = bool(meta.get("time_is_normalized", False))
    if normalized:
        if S["period_s"] is None:
            raise file_error(rec.path, "time_s", "time in seconds",
                             "time normalised to one gait cycle (sidecar time_is_normalized = true); "
                             "pass period_s (the stride time in s) to process it")
        scale = S["period_s"] / (t[-1] - t[0])
        t = t[0] + (t - t[0]) * scale
        events = {k: t[0] + (v - rec.time_s[0]) * scale for k, v in events.items()}
    elif S["period_s"] is not None:
        warnings.append("period_s is only used for time-normalised recordings; ignored "
                        "(use GaitReference.with_period to change the cycle duration)")
    edge = S["edge"] if S["edge"] != "auto" else ("periodic" if normalized else "odd")
    if S["one_cycle"] and S["events"] == "kinematic":
        raise ParameterError("events: expected 'auto' or 'file' with one_cycle (the ends are the heel "
                             "strikes), got 'kinematic'")
    return TimeBase(t, events, normalized, edge)


def to_uniform_grid(rec: GaitRecording, time_s: np.ndarray, S: dict, warnings: list) -> UniformSamples:
    """Stage 2: the angles, pelvis height and tilt on a uniform time grid.

    Times within half a sample of a uniform grid (rounding jitter) are taken as that grid;
    irregular times are linearly interpolated onto one (with a warning).

    Parameters
    ----------
    rec : GaitRecording
        Angles (N, 6) deg, pelvis height (N,) m and tilt (N,) deg, or None.
    time_s : ndarray, shape (N,)
        The sample times in seconds (:func:`time_in_seconds`).
    S : dict
        Checked settings (``cutoff_hz``).
    warnings : list of str

    Returns
    -------
    UniformSamples

    Raises
    ------
    GaitDataError
        Sample rate not above twice the cut-off.
    """
    grid, fs, ginfo = uniform_grid(time_s, rec.path)
    check_filter_rate(fs, S["cutoff_hz"], rec.path)
    ch = Channels(rec.angles_deg, rec.pelvis_y_m, rec.pelvis_tilt_deg)
    if ginfo["mode"] == "resampled":
        warnings.append(f"irregular sample times (max deviation {1000 * ginfo['max_jitter_s']:.1f} ms from "
                        f"a uniform grid): resampled linearly at {fs:.4g} Hz")

        def rs(x):
            if x is None:
                return None
            x = np.asarray(x, float)
            if x.ndim == 1:
                return np.interp(grid, time_s, x)
            return np.column_stack([np.interp(grid, time_s, x[:, j]) for j in range(x.shape[1])])

        ch = Channels(rs(ch.angles_deg), rs(ch.pelvis_y_m), rs(ch.pelvis_tilt_deg))
    return UniformSamples(grid, fs, ginfo["mode"], ginfo["max_jitter_s"], ch)


@dataclass(frozen=True)
class GapFilled:
    """Stage 3: channels without NaN, and how many samples of each were filled.

    Attributes
    ----------
    channels : Channels
        Gap-filled (pelvis channels None when unusable, with a warning).
    gaps : dict of str to int
        Samples filled per joint (and ``pelvis_y`` / ``pelvis_tilt`` when present).
    """

    channels: Channels
    gaps: dict


def fill_channel_gaps(samples: UniformSamples, S: dict, path, warnings: list) -> GapFilled:
    """Stage 3: fill NaN gaps up to ``max_gap_s`` (PCHIP); longer gaps reject the file.

    A pelvis channel with a gap that is too long is dropped with a warning instead. A joint whose
    range of motion over the recording is below ``readers.NO_MOTION_DEG`` (1 deg) gets a warning
    (all joints without motion are rejected by the readers).

    Parameters
    ----------
    samples : UniformSamples
    S : dict
        Checked settings (``max_gap_s``).
    path : str or None
        For messages.
    warnings : list of str

    Returns
    -------
    GapFilled

    Raises
    ------
    GaitDataError
        A joint angle gap longer than ``max_gap_s``.
    """
    fs, ch = samples.fs_hz, samples.channels
    gaps = {}
    ang = np.empty((samples.grid_s.size, 6))
    for j, name in enumerate(JOINT_NAMES):
        ang[:, j], gaps[name] = fill_gaps(ch.angles_deg[:, j], fs, S["max_gap_s"], path, name)
        rom = float(np.ptp(ang[:, j]))
        if rom < NO_MOTION_DEG:
            warnings.append(f"{name}: range of motion {rom:.3g} deg over the recording: a joint without "
                            f"motion (a constant or placeholder column?)")
    optional = {}
    for key, x in (("pelvis_y", ch.pelvis_y_m), ("pelvis_tilt", ch.pelvis_tilt_deg)):
        if x is None:
            optional[key] = None
            continue
        try:
            optional[key], gaps[key] = fill_gaps(x, fs, S["max_gap_s"], path, key)
        except GaitDataError as exc:
            optional[key] = None
            warnings.append(f"{key} not used: {exc}")
    return GapFilled(Channels(ang, optional["pelvis_y"], optional["pelvis_tilt"]), gaps)


def lowpass_channels(channels: Channels, fs: float, S: dict, edge: str, path) -> Channels:
    """Stage 4: zero-phase Butterworth low-pass of every channel.

    Parameters
    ----------
    channels : Channels
        Gap-filled, uniformly sampled at ``fs``.
    fs : float
        Sample rate, Hz.
    S : dict
        Checked settings (``cutoff_hz``, ``filter_order``, ``pad_s``).
    edge : str
        Edge extension (:mod:`~exo_gait_player.filtering`).
    path : str or None

    Returns
    -------
    Channels
        Filtered; same shapes and units.
    """
    def filt(x):
        return None if x is None else lowpass(x, fs, S["cutoff_hz"], S["filter_order"], edge, S["pad_s"], path)

    return Channels(filt(channels.angles_deg), filt(channels.pelvis_y_m), filt(channels.pelvis_tilt_deg))


def find_heel_strikes(rec: GaitRecording, grid: np.ndarray, filtered: Channels, events: dict,
                      S: dict, grf: GroundReactionForces | None = None) -> HeelStrikes:
    """Stage 5: the right heel strikes that cut the cycles.

    Priority with ``events="auto"``: force plates (when ``grf`` is given and a right heel strike
    landed on a plate; kinematic heel strikes fill the strides that did not land on one), else
    the file's events (2 or more right heel strikes), else the kinematic detector.
    ``"force_plates"``, ``"file"`` and ``"kinematic"`` use that source only. The kinematic
    detector always runs on both legs, so that its agreement with the file's and the plates'
    heel strikes is reported.

    Parameters
    ----------
    rec : GaitRecording
        For the sidecar (subject height, event method) and the file name.
    grid : ndarray, shape (M,)
        Uniform sample times, s.
    filtered : Channels
        Filtered angles (M, 6) deg and pelvis tilt (M,) deg.
    events : dict of str to ndarray
        The file's events on the grid's time base, s.
    S : dict
        Checked settings (``events``, detector and ``grf_*`` settings).
    grf : GroundReactionForces, optional
        Vertical forces on the recording's time base.

    Returns
    -------
    HeelStrikes

    Raises
    ------
    GaitDataError
        ``events="file"`` / ``"force_plates"`` and fewer than 2 right heel strikes from that
        source; forces that do not overlap the recording in time.
    """
    path = rec.path
    meta = rec.metadata or {}
    sc = meta.get("sidecar") or {}
    sc_subject = sc.get("subject") or {}
    height = S["height_m"] if S["height_m"] is not None else sc_subject.get("height_m")
    lengths, len_note = segment_lengths(S["subject"], thigh_length_m=S["thigh_length_m"],
                                        shank_length_m=S["shank_length_m"], height_m=height)
    tilt = filtered.pelvis_tilt_deg if S["use_pelvis_tilt"] else None
    offset_s = None if S["detector_offset_ms"] is None else S["detector_offset_ms"] / 1000.0
    detected, det_notes = {}, []
    for side in ("l", "r"):
        times, notes = detect_heel_strikes(
            grid, filtered.angles_deg, side, method=S["detector"], segment_lengths_m=lengths,
            pelvis_tilt_deg=tilt, min_stride_s=S["min_stride_s"], offset_s=offset_s)
        detected[f"{side}_hs"] = times
        det_notes += notes
    file_hs = {k: events[k] for k in ("l_hs", "r_hs") if k in events}
    agreement = {}
    for k, ref in file_hs.items():
        agreement[k] = _agreement(ref, detected[k], grid)
    file_kind = sc.get("events_method") or meta.get("conventions", {}).get("events_from", "file")

    plates = None
    if grf is not None and S["events"] in ("auto", "force_plates"):
        plates = _plate_events(grf, grid, filtered, detected, lengths, tilt, S, path)
    kin_detail = f"{S['detector']} detector; segment lengths {lengths[4]:.3f} / {lengths[5]:.3f} m ({len_note})"
    n_file_r = 0 if "r_hs" not in events else events["r_hs"].size
    n_plate_r = 0 if plates is None else _inside(plates.times("r", "hs"), grid).size
    if S["events"] == "file" and n_file_r < 2:
        raise file_error(path, "events r_hs", "at least 2 right heel strikes in the file (events='file')",
                         f"{n_file_r}")
    if S["events"] == "force_plates" and n_plate_r < 2:
        raise file_error(grf.path if grf is not None else path, "force plates",
                         "at least 2 right heel strikes on the force plates within the recording "
                         "(events='force_plates')",
                         "no force file" if grf is None else f"{n_plate_r}")
    if S["events"] == "force_plates" or (S["events"] == "auto" and n_plate_r >= 1):
        hs, sources = _merge_with_plates(plates, detected["r_hs"], grid, S, kinematic=S["events"] == "auto")
        source = (EventSource.FORCE_PLATES if all(x is EventSource.FORCE_PLATES for x in sources)
                  else EventSource.FORCE_PLATES_AND_KINEMATIC)
        detail = (f"{sum(x is EventSource.FORCE_PLATES for x in sources)} of {len(sources)} right heel "
                  f"strikes from the force plates ({plates.path}, {plates.assignment.value}, "
                  f"{plates.threshold_n:g} N threshold)"
                  + ("" if source is EventSource.FORCE_PLATES else f", the others from the {kin_detail}"))
    elif S["events"] == "file" or (S["events"] == "auto" and n_file_r >= 2):
        hs, source, detail = events["r_hs"], EventSource.FILE, file_kind
        if plates is not None:
            detail += "; no right heel strike on the force plates"
        hs = np.sort(hs[(hs >= grid[0] - 1e-9) & (hs <= grid[-1] + 1e-9)])
        sources = [source] * hs.size
    else:
        hs, source = detected["r_hs"], EventSource.KINEMATIC
        detail = kin_detail + ("" if "r_hs" not in events else "; file has fewer than 2 right heel strikes")
        if plates is not None:
            detail += "; no right heel strike on the force plates"
        hs = np.sort(hs[(hs >= grid[0] - 1e-9) & (hs <= grid[-1] + 1e-9)])
        sources = [source] * hs.size
    expected = _expected_error(source, S, plates, file_kind, meta, grid)
    return HeelStrikes(hs, source, detail, events, detected, file_kind, agreement, det_notes,
                       lengths, len_note, plates, tuple(sources), expected, (float(grid[0]), float(grid[-1])))


def _inside(t: np.ndarray, grid: np.ndarray) -> np.ndarray:
    return t[(t >= grid[0] - 1e-9) & (t <= grid[-1] + 1e-9)]


def _agreement(reference: np.ndarray, detected: np.ndarray, grid: np.ndarray) -> list:
    ref_in = reference[(reference >= grid[0]) & (reference <= grid[-1])]
    pairs, _ = match_events(ref_in, detected, tolerance_s=0.2)
    return pairs


def _plate_events(grf, grid, filtered, detected, lengths, tilt, S, path) -> ForcePlateEvents:
    lo, hi = float(grf.time_s[0]), float(grf.time_s[-1])
    if hi <= grid[0] or lo >= grid[-1]:
        raise file_error(grf.path, "time", f"forces on the recording's time base ({path or '<memory>'}: "
                         f"{grid[0]:.3f}-{grid[-1]:.3f} s)", f"{lo:.3f}-{hi:.3f} s: no overlap")
    posterior = None
    if any(ch.side is None for ch in grf.channels):
        posterior = {side: ankle_posterior_times(grid, filtered.angles_deg, side, segment_lengths_m=lengths,
                                                 pelvis_tilt_deg=tilt, min_stride_s=S["min_stride_s"])
                     for side in ("l", "r")}
    return force_plate_events(grf, threshold_n=S["grf_threshold_n"], min_contact_s=S["grf_min_contact_s"],
                              min_swing_s=S["grf_min_swing_s"],
                              heel_strikes_s={k[0]: v for k, v in detected.items()}, posterior_s=posterior)


def _merge_with_plates(plates: ForcePlateEvents, kinematic_r: np.ndarray, grid: np.ndarray, S: dict,
                       kinematic: bool):
    """Right heel strikes: every plate one within the recording, and (``kinematic``) every
    kinematic one that is not within min_stride_s / 2 of a plate heel strike and does not fall
    while the right foot is loaded on a plate."""
    plate = _inside(plates.times("r", "hs"), grid)
    out = [(float(t), EventSource.FORCE_PLATES) for t in plate]
    if kinematic:
        for t in _inside(kinematic_r, grid):
            if plate.size and np.min(np.abs(plate - t)) <= S["min_stride_s"] / 2:
                continue
            if plates.loaded("r", t):
                continue
            out.append((float(t), EventSource.KINEMATIC))
    out.sort(key=lambda x: x[0])
    return np.array([t for t, _ in out]), [s for _, s in out]


def _expected_error(source: EventSource, S: dict, plates, file_kind: str, meta: dict, grid) -> dict:
    """What is known of the error of the heel strikes used, by source."""
    out = {}
    if plates is not None and source in (EventSource.FORCE_PLATES, EventSource.FORCE_PLATES_AND_KINEMATIC):
        lat = plates.rise_to_threshold_ms()
        out["force_plates"] = (
            f"{plates.threshold_n:g} N threshold crossing interpolated between force samples at "
            f"{plates.sample_rate_hz:.4g} Hz ({1000 / plates.sample_rate_hz:.2f} ms apart); it comes a median "
            f"{'(unknown)' if lat is None else f'{lat:.1f}'} ms after the force starts to rise "
            f"(from {0.1 * plates.threshold_n:g} N), i.e. after first contact")
    if source in (EventSource.KINEMATIC, EventSource.FORCE_PLATES_AND_KINEMATIC):
        err = HS_ERROR_MS[S["detector"]]
        if S["detector_offset_ms"] is None:
            out["kinematic"] = (
                f"{S['detector']} detector with its {1000 * HS_OFFSET_S[S['detector']]:+.0f} ms correction: "
                f"{err['mean']:+.2f} +/- {err['sd']:.2f} ms (mean +/- SD), max |error| {err['max_abs']:.2f} ms "
                f"against {err['n']} force-plate heel strikes of {err['trials']} trials, the events the "
                f"correction was chosen on (docs/gait_pipeline.md)")
        else:
            out["kinematic"] = (f"{S['detector']} detector with a correction of {S['detector_offset_ms']:+g} ms "
                                f"given by the user: error not measured")
    if source is EventSource.FILE:
        conv = meta.get("conventions", {}).get("events_from", "")
        rounding = ""
        if conv == "flag columns" and grid.size > 1:
            rounding = f"; flags on the nearest sample add up to +/- {500 * (grid[-1] - grid[0]) / (grid.size - 1):.1f} ms"
        if "one_cycle" in meta:
            out["file"] = ("one-cycle file (one_cycle=True): its two ends are taken as the right heel strikes; "
                           "their error is not known here")
        else:
            out["file"] = f"the file's own events ({file_kind}): their error is not known here{rounding}"
    return out


def segment_cycles(grid: np.ndarray, fs: float, filtered: Channels, hs: HeelStrikes, S: dict,
                   path, warnings: list) -> Segmentation:
    """Stage 6: strides between consecutive right heel strikes, time-normalised, with outliers
    rejected.

    A complete stride is rejected if its duration deviates more than ``max_duration_deviation``
    from the median or is below ``min_stride_s``, or (3 or more cycles) if it is a shape outlier:
    robust z-score (median / 1.4826 MAD, 0.25 deg floor) of its RMS distance to the mean of the
    others above ``shape_z_limit`` and that distance above ``shape_min_rms_deg``, per joint.

    Parameters
    ----------
    grid : ndarray, shape (M,)
        Uniform sample times, s.
    fs : float
        Sample rate, Hz.
    filtered : Channels
        Filtered angles (M, 6) deg and pelvis height (M,) m.
    hs : HeelStrikes
    S : dict
        Checked settings (``n_points``, rejection rules, ``min_cycles``).
    path : str or None
    warnings : list of str

    Returns
    -------
    Segmentation

    Raises
    ------
    TooFewCyclesError
        Fewer than ``min_cycles`` accepted cycles (every stride listed with its status).
    """
    times = hs.times_s
    cycles = []
    if times.size and times[0] - grid[0] > 1.5 / fs:
        cycles.append(Cycle(float(grid[0]), float(times[0]), CycleStatus.PARTIAL,
                            "before the first right heel strike (incomplete cycle)"))
    tail = None
    if times.size and grid[-1] - times[-1] > 1.5 / fs:
        tail = Cycle(float(times[-1]), float(grid[-1]), CycleStatus.PARTIAL,
                     "after the last right heel strike (incomplete cycle)")
    entries = [Cycle(float(a), float(b), CycleStatus.ACCEPTED) for a, b in zip(times[:-1], times[1:])]
    _reject_by_duration(entries, S)
    pct = np.linspace(0.0, 100.0, S["n_points"])
    splines = CubicSpline(grid, filtered.angles_deg, axis=0)
    pel_spline = CubicSpline(grid, filtered.pelvis_y_m) if filtered.pelvis_y_m is not None else None
    for e in entries:
        tt = e.start_s + pct / 100.0 * e.duration_s
        e.cycle_deg = splines(tt)
        e.pelvis_m = pel_spline(tt) if pel_spline is not None else None
    ok = [e for e in entries if e.status is CycleStatus.ACCEPTED]
    shape_note = None
    if len(ok) >= 3:
        _reject_by_shape(ok, S)
        ok = [e for e in ok if e.status is CycleStatus.ACCEPTED]
    else:
        shape_note = f"shape test not applied: {len(ok)} cycle(s) (needs 3)"
        warnings.append(shape_note)
    cycles += entries
    if tail:
        cycles.append(tail)
    cycles.sort(key=lambda c: c.start_s)
    if len(ok) < S["min_cycles"]:
        listed = "; ".join(f"{c.start_s:.3f}-{c.end_s:.3f} s {c.status.value}"
                           + (f" ({c.reason})" if c.reason else "") for c in cycles) or "none"
        raise file_error(path, "cycles", f"at least {S['min_cycles']} complete accepted cycle(s) "
                         f"between right heel strikes ({hs.source.value} events)",
                         f"{len(ok)} (right heel strikes {_fmt_times(times)}; cycles: {listed})",
                         cls=TooFewCyclesError)
    return Segmentation(cycles, ok, pct, shape_note)


def _reject_by_duration(entries: list, S: dict) -> None:
    if not entries:
        return
    med = float(np.median(np.array([e.duration_s for e in entries])))
    for e in entries:
        dev = (e.duration_s - med) / med
        if abs(dev) > S["max_duration_deviation"]:
            e.status = CycleStatus.REJECTED
            e.reason = (f"duration {e.duration_s:.3f} s deviates {100 * dev:+.0f}% from the median "
                        f"{med:.3f} s (limit {100 * S['max_duration_deviation']:.0f}%)")
        elif e.duration_s < S["min_stride_s"]:
            e.status = CycleStatus.REJECTED
            e.reason = f"duration {e.duration_s:.3f} s below min_stride_s {S['min_stride_s']:g} s"


def _reject_by_shape(ok: list, S: dict) -> None:
    stack = np.array([e.cycle_deg for e in ok])
    dist = np.empty((len(ok), 6))
    for i in range(len(ok)):
        others = np.delete(stack, i, axis=0).mean(axis=0)
        dist[i] = np.sqrt(np.mean((stack[i] - others) ** 2, axis=0))
    med = np.median(dist, axis=0)
    mad = 1.4826 * np.median(np.abs(dist - med), axis=0)
    z = (dist - med) / np.maximum(mad, 0.25)  # 0.25 deg floor: no division by ~0
    for i, e in enumerate(ok):
        bad = np.flatnonzero((z[i] > S["shape_z_limit"]) & (dist[i] > S["shape_min_rms_deg"]))
        if bad.size:
            e.status = CycleStatus.REJECTED
            e.reason = "shape outlier: " + ", ".join(
                f"{JOINT_NAMES[j]} RMS {dist[i, j]:.1f} deg from the other cycles (z {z[i, j]:.1f} > "
                f"{S['shape_z_limit']:g})" for j in bad)


def ensemble_average(seg: Segmentation, path=None) -> Ensemble:
    """Stage 7: ensemble mean and SD of the accepted cycles.

    Parameters
    ----------
    seg : Segmentation
        At least one accepted cycle.
    path : str or None
        For messages.

    Returns
    -------
    Ensemble
        Mean and SD (n, P, 6 -> P, 6) in clinical deg; period = mean accepted duration, s.

    Raises
    ------
    GaitDataError
        The period is outside :data:`~exo_gait_player.reference.PERIOD_RANGE_S`.
    """
    ok = seg.accepted
    stack = np.array([e.cycle_deg for e in ok])
    sd = stack.std(axis=0, ddof=1) if len(ok) >= 2 else None
    period = float(np.mean([e.duration_s for e in ok]))
    lo, hi = PERIOD_RANGE_S
    if not lo <= period <= hi:
        raise file_error(path, "period", f"a mean cycle duration of {lo:g}-{hi:g} s (walking strides last "
                         f"about 0.8-2 s)", f"{period:.4g} s over {len(ok)} cycle(s): is the time column "
                         f"in seconds, is it walking?")
    return Ensemble(seg.percent, stack, stack.mean(axis=0), sd, period)


def _closing_ramp(percent: np.ndarray) -> np.ndarray:
    """(P,) ramp from -1/2 to +1/2 over the cycle: ``x - gap * ramp`` has equal ends."""
    return percent / 100.0 - 0.5


def fit_mean_cycle(ens: Ensemble, n_harmonics: int) -> FourierFit:
    """Stage 8: close the mean cycle (linear ramp) and fit a truncated Fourier series.

    Parameters
    ----------
    ens : Ensemble
        Mean (P, 6) deg on the 0-100 % grid (both ends included).
    n_harmonics : int

    Returns
    -------
    FourierFit
        Coefficients (6, 2H + 1) in clinical deg, fitted on the first P - 1 samples.
    """
    pct, mean = ens.percent, ens.mean_deg
    gap = mean[-1] - mean[0]
    closed = mean - gap[None, :] * _closing_ramp(pct)[:, None]
    phase = pct[:-1] / 100.0
    coef_deg = fit_series(phase, closed[:-1], n_harmonics)
    residual = closed[:-1] - _series_deg(coef_deg, phase)
    return FourierFit(coef_deg, gap, residual)


def fit_pelvis(seg: Segmentation, rec: GaitRecording, filtered: Channels, S: dict) -> PelvisFit:
    """Stage 8 for the pelvis height: mean over the accepted cycles about its mean, closed and
    fitted like the angles.

    Parameters
    ----------
    seg : Segmentation
        Accepted cycles with ``pelvis_m`` (n_points,) m.
    rec : GaitRecording
        To tell "no pelvis data" from "pelvis data not usable".
    filtered : Channels
    S : dict
        Checked settings (``include_pelvis``, ``n_harmonics``).

    Returns
    -------
    PelvisFit
    """
    if not S["include_pelvis"]:
        return PelvisFit(None, "include_pelvis = False")
    if filtered.pelvis_y_m is None:
        note = ("pelvis vertical position present but not usable (see warnings)" if rec.pelvis_y_m is not None
                else "no pelvis vertical position in the recording")
        return PelvisFit(None, note)
    pct = seg.percent
    pm = np.array([e.pelvis_m for e in seg.accepted]).mean(axis=0)
    pm = pm - pm.mean()
    pgap = pm[-1] - pm[0]
    pclosed = pm - pgap * _closing_ramp(pct)
    coef = fit_series(pct[:-1] / 100.0, pclosed[:-1] - pclosed[:-1].mean(), S["n_harmonics"])
    coef[0] = 0.0
    return PelvisFit(coef, f"range {1000 * np.ptp(pm):.1f} mm over the mean cycle, closure gap {1000 * pgap:+.1f} mm")


def _reference_settings(S: dict, edge: str, hs: HeelStrikes, samples: UniformSamples) -> dict:
    out = {k: v for k, v in S.items()}
    if S["subject"] is not None:
        out["subject"] = getattr(S["subject"], "name", str(S["subject"]))
    out.update(edge_applied=edge, filter_passes=2, filter_design="scipy.signal.butter(output='sos') + sosfiltfilt",
               segment_lengths_m=list(hs.segment_lengths_m), segment_lengths_note=hs.segment_lengths_note,
               events_used=hs.source.value, closure="linear ramp removing the end-minus-start gap",
               sample_rate_hz=samples.fs_hz, grid_mode=samples.grid_mode,
               events_detail=hs.detail, events_expected_error=hs.expected_error,
               force_plates_file=None if hs.force_plates is None else hs.force_plates.path)
    return out


def build_reference(rec: GaitRecording, settings: dict, hs: HeelStrikes, seg: Segmentation,
                    ens: Ensemble, fit: FourierFit, pelvis: PelvisFit) -> GaitReference:
    """The :class:`GaitReference` of the fitted cycle, with its provenance in ``metadata``.

    Parameters
    ----------
    rec : GaitRecording
    settings : dict
        Every processing setting (JSON-able).
    hs, seg, ens, fit, pelvis
        The stage results.

    Returns
    -------
    GaitReference
        Coefficients in model rad, period ``ens.period_s``.
    """
    meta = rec.metadata or {}
    sc = meta.get("sidecar") or {}
    source = _source(rec)
    md = {
        "reader": meta.get("reader"), "file": rec.path, "conventions": meta.get("conventions", {}),
        "cycles": [c.to_dict() for c in seg.cycles], "events_used": hs.source.value,
        "event_agreement_ms": {k: [p["difference_ms"] for p in v] for k, v in hs.agreement.items()},
        "citation": sc.get("citation"), "license": sc.get("license"),
        "walking_speed_m_s": sc.get("walking_speed_m_s"),
    }
    coef_model = GaitReference.from_clinical_coefficients(fit.coefficients_deg, ens.period_s,
                                                          source=source).coefficients
    return GaitReference(coef_model, ens.period_s, source=source, settings=settings,
                         cycle_percent=ens.percent, mean_cycle_deg=ens.mean_deg, sd_cycle_deg=ens.sd_deg,
                         n_cycles=len(seg.accepted), pelvis_y_coefficients=pelvis.coefficients_m, metadata=md)


def _source(rec: GaitRecording) -> str:
    return (rec.metadata or {}).get("source") or (str(rec.path) if rec.path else "<memory>")


def peak_accelerations(ref: GaitReference, samples: UniformSamples, raw_deg: np.ndarray,
                       filtered_deg: np.ndarray, accepted: list) -> dict:
    """Peak |qdd| per joint: the reference next to second finite differences of the data.

    Parameters
    ----------
    ref : GaitReference
        Evaluated at 2000 points over one period.
    samples : UniformSamples
        The grid (M,) s and its rate, Hz.
    raw_deg, filtered_deg : ndarray, shape (M, 6)
        Gap-filled unfiltered and filtered angles, deg.
    accepted : list of Cycle
        The finite differences are taken over these cycles only.

    Returns
    -------
    dict
        ``reference_rad_s2``, ``reference_deg_s2``, ``raw_fd_deg_s2``, ``filtered_fd_deg_s2``
        (per joint name), and a ``note``.
    """
    grid, fs = samples.grid_s, samples.fs_hz
    tt = np.linspace(0.0, ref.period, 2000, endpoint=False)
    _, _, qdd_deg = ref.evaluate_clinical_deg(tt)
    _, _, qdd_rad = ref.evaluate(tt)
    mask = np.zeros(grid.size, bool)
    for e in accepted:
        mask |= (grid >= e.start_s) & (grid <= e.end_s)
    fd_raw = _second_difference(raw_deg, fs)
    fd_f = _second_difference(filtered_deg, fs)
    return {
        "reference_rad_s2": dict(zip(JOINT_NAMES, np.max(np.abs(qdd_rad), axis=0).tolist())),
        "reference_deg_s2": dict(zip(JOINT_NAMES, np.max(np.abs(qdd_deg), axis=0).tolist())),
        "raw_fd_deg_s2": dict(zip(JOINT_NAMES, np.max(np.abs(fd_raw[mask]), axis=0).tolist())),
        "filtered_fd_deg_s2": dict(zip(JOINT_NAMES, np.max(np.abs(fd_f[mask]), axis=0).tolist())),
        "note": "finite differences: central second difference at the sample rate over the accepted cycles",
    }


def build_report(rec: GaitRecording, ref: GaitReference, settings: dict, samples: UniformSamples,
                 gaps: dict, hs: HeelStrikes, seg: Segmentation, ens: Ensemble, fit: FourierFit,
                 pelvis: PelvisFit, peak: dict, normalized: bool, warnings: list, S: dict) -> ProcessingReport:
    """Stage 9: the :class:`ProcessingReport` from the stage results.

    Parameters
    ----------
    rec, ref, settings
        The recording, the reference built and its settings.
    samples, gaps, hs, seg, ens, fit, pelvis, peak
        The stage results (``gaps``: samples filled per channel; ``peak``:
        :func:`peak_accelerations`).
    normalized : bool
        The input's time was normalised to one cycle.
    warnings : list of str
    S : dict
        Checked settings (``event_tolerance_ms``).

    Returns
    -------
    ProcessingReport
    """
    meta = rec.metadata or {}
    return ProcessingReport(
        source=_source(rec), file=rec.path, settings=settings,
        sampling={"sample_rate_hz": samples.fs_hz, "n_samples": int(samples.grid_s.size),
                  "duration_s": float(samples.grid_s[-1] - samples.grid_s[0]),
                  "grid_mode": samples.grid_mode, "max_jitter_s": samples.max_jitter_s,
                  "time_normalized_input": normalized},
        gaps_filled=gaps, events=hs.to_dict(S["event_tolerance_ms"]),
        cycles=[c.to_dict() for c in seg.cycles], n_accepted=len(seg.accepted), period_s=ens.period_s,
        fit=fit.to_dict(), peak_qdd=peak,
        pelvis={"included": pelvis.coefficients_m is not None, "note": pelvis.note},
        conventions=meta.get("conventions", {}), warnings=warnings + hs.detector_notes,
        cycles_deg=ens.stack_deg)


def _series_deg(coef, phase):
    from .fourier import design_matrix

    return design_matrix(phase, (coef.shape[1] - 1) // 2) @ coef.T


def _second_difference(x, fs):
    d = np.full_like(x, np.nan)
    d[1:-1] = (x[2:] - 2 * x[1:-1] + x[:-2]) * fs * fs
    d[0], d[-1] = d[1], d[-2]
    return d
