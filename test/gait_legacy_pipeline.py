# FROZEN COPY, for test/test_gait_refactor.py only: exo_gait_player/pipeline.py as it was at commit
# b870ccb (before issue #11 split `process` into named stages), with the package-relative imports
# made absolute. Nothing else is changed. The refactor test runs this and the live pipeline on the
# same inputs and requires bit-identical references and reports. Do not edit; delete this file
# (and that test) once the refactor has been reviewed and merged.
"""From a walking recording to a smooth periodic reference: :func:`process_recording`.

Steps (every setting is a keyword argument, recorded in ``GaitReference.settings``):

1. read (:func:`~exo_gait_player.readers.read_recording`); a time-normalised file (sidecar
   ``time_is_normalized``) needs ``period_s`` to put its time in seconds;
2. put the samples on a uniform time grid (rounding jitter is ignored, irregular samples are
   interpolated), check the sample rate against the filter;
3. fill NaN gaps up to ``max_gap_s`` (PCHIP), reject longer ones;
4. zero-phase Butterworth low-pass (``cutoff_hz``, ``filter_order``, edge extension ``edge``);
5. heel strikes: the file's right-heel-strike events when present (``events="auto"``), else
   detected from the kinematics (:mod:`~exo_gait_player.events`); detection always runs so that
   its agreement with the file's events is reported;
6. cycles between consecutive right heel strikes; partial strides at the ends are listed;
   cycles are rejected for their duration (more than ``max_duration_deviation`` from the median)
   or their shape (robust z-score of the RMS distance to the other cycles above
   ``shape_z_limit`` and above ``shape_min_rms_deg``; needs 3 or more cycles); the reason is
   listed for every rejected cycle;
7. time normalisation (``n_points`` samples, 0-100 %), ensemble mean and SD, period = mean
   duration of the accepted cycles;
8. the mean cycle is closed (the end-minus-start mismatch is removed by a linear ramp, and
   reported) and fitted by a truncated Fourier series of ``n_harmonics`` harmonics;
9. optionally the pelvis height about its mean, treated the same way.

The report (:class:`ProcessingReport`) lists the cycles with reasons, the file and detected events
and their agreement, the filter settings, the fit residual, and the peak |qdd_d| per joint next to
the peak of the unfiltered (and of the filtered) second finite difference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicSpline

from exo_dynamics.joints import JOINT_NAMES

from exo_gait_player.errors import GaitDataError, ParameterError, file_error
from exo_gait_player.events import DETECTORS, detect_heel_strikes, match_events, segment_lengths
from exo_gait_player.filtering import EDGE_MODES, check_filter_rate, fill_gaps, lowpass, uniform_grid
from exo_gait_player.fourier import fit_series
from exo_gait_player.readers import read_recording
from exo_gait_player.recording import GaitRecording
from exo_gait_player.reference import GaitReference

__all__ = ["process_recording", "process", "ProcessingReport", "DEFAULTS"]

#: Default processing settings (the paper's filter; the rest are this project's choices).
DEFAULTS = dict(
    cutoff_hz=8.0, filter_order=4, edge="auto", pad_s=1.0, max_gap_s=0.1,
    events="auto", detector="foot_pitch", use_pelvis_tilt=True,
    subject=None, thigh_length_m=None, shank_length_m=None, height_m=None, min_stride_s=0.5,
    n_points=101, n_harmonics=8, min_cycles=1, max_duration_deviation=0.2,
    shape_z_limit=3.5, shape_min_rms_deg=3.0, include_pelvis=True, period_s=None,
    event_tolerance_ms=20.0, one_cycle=False,
)

#: Largest start-to-end difference (deg) for which a one-cycle file counts as already closed
#: (its last sample is the next cycle's first).
ONE_CYCLE_CLOSED_DEG = 0.5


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
        from exo_gait_player.reference import _jsonable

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
              "shape_z_limit", "shape_min_rms_deg", "event_tolerance_ms"):
        pos(n)
    for n in ("filter_order", "n_points", "n_harmonics", "min_cycles"):
        pos(n, integer=True)
    for n in ("period_s", "thigh_length_m", "shank_length_m", "height_m"):
        pos(n, allow_none=True)
    if out["edge"] not in EDGE_MODES + ("auto",):
        raise ParameterError(f"edge: expected one of {EDGE_MODES + ('auto',)}, got {out['edge']!r}")
    if out["events"] not in ("auto", "file", "kinematic"):
        raise ParameterError(f"events: expected 'auto', 'file' or 'kinematic', got {out['events']!r}")
    if out["detector"] not in DETECTORS:
        raise ParameterError(f"detector: expected one of {DETECTORS}, got {out['detector']!r}")
    if out["n_points"] < 2 * out["n_harmonics"] + 2:
        raise ParameterError(f"n_points: expected at least 2 n_harmonics + 2 = {2 * out['n_harmonics'] + 2}, "
                             f"got {out['n_points']}")
    return out


def process_recording(path, *, reader_options: dict | None = None, **options):
    """Read a recording and turn it into a :class:`GaitReference` plus a report.

    Parameters
    ----------
    path : str or Path
        ``.csv`` (project format), ``.mot`` / ``.sto`` (OpenSim) or ``.c3d``.
    reader_options : dict, optional
        Passed to the reader (e.g. ``{"columns": ColumnSpec(...)}``, ``{"knee_sign": -1}``).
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
    rec = read_recording(path, **(reader_options or {}))
    return process(rec, **options)


def process(rec: GaitRecording, **options):
    """Process an in-memory :class:`GaitRecording` (see :func:`process_recording`).

    Keyword options (defaults in :data:`DEFAULTS`):

    cutoff_hz, filter_order, edge, pad_s
        Low-pass cut-off (Hz), design order, edge extension (``"auto"``: ``"periodic"`` for a
        time-normalised single cycle, else ``"odd"``), extension length (s).
    max_gap_s
        Longest NaN gap filled, s.
    events
        ``"auto"`` (file right heel strikes if any, else detected), ``"file"`` (required),
        ``"kinematic"``.
    detector, use_pelvis_tilt, subject, thigh_length_m, shank_length_m, height_m, min_stride_s
        Kinematic detector settings: segment lengths of ``subject`` (preset name, YAML path or
        ``exo_dynamics.Subject``), else Winter's fractions of ``height_m`` (default: the sidecar's
        subject height, else 1.75 m); ``thigh_length_m`` / ``shank_length_m`` override.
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
    """
    S = _check_settings(options)
    if S["one_cycle"]:
        rec = as_one_cycle(rec)
        if S["edge"] == "auto":
            S["edge"] = "periodic"
    path = rec.path
    warnings = []
    meta = rec.metadata or {}
    t = rec.time_s.copy()
    events = {k: v.copy() for k, v in rec.events_s.items()}

    # 1. time in seconds
    normalized = bool(meta.get("time_is_normalized", False))
    if normalized:
        if S["period_s"] is None:
            raise file_error(path, "time_s", "time in seconds",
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

    # 2. uniform grid and sample rate
    grid, fs, ginfo = uniform_grid(t, path)
    check_filter_rate(fs, S["cutoff_hz"], path)
    channels = {"angles": rec.angles_deg, "pelvis_y": rec.pelvis_y_m, "pelvis_tilt": rec.pelvis_tilt_deg}
    if ginfo["mode"] == "resampled":
        warnings.append(f"irregular sample times (max deviation {1000 * ginfo['max_jitter_s']:.1f} ms from "
                        f"a uniform grid): resampled linearly at {fs:.4g} Hz")

        def rs(x):
            if x is None:
                return None
            x = np.asarray(x, float)
            if x.ndim == 1:
                return np.interp(grid, t, x)
            return np.column_stack([np.interp(grid, t, x[:, j]) for j in range(x.shape[1])])

        channels = {k: rs(v) for k, v in channels.items()}

    # 3. gaps
    gaps = {}
    ang = np.empty((grid.size, 6))
    for j, name in enumerate(JOINT_NAMES):
        ang[:, j], gaps[name] = fill_gaps(channels["angles"][:, j], fs, S["max_gap_s"], path, name)
    optional = {}
    for key in ("pelvis_y", "pelvis_tilt"):
        x = channels[key]
        if x is None:
            optional[key] = None
            continue
        try:
            optional[key], gaps[key] = fill_gaps(x, fs, S["max_gap_s"], path, key)
        except GaitDataError as exc:
            optional[key] = None
            warnings.append(f"{key} not used: {exc}")
    raw_angles = ang.copy()

    # 4. filter
    filt = lambda x: lowpass(x, fs, S["cutoff_hz"], S["filter_order"], edge, S["pad_s"], path)
    ang_f = filt(ang)
    pel_f = filt(optional["pelvis_y"]) if optional["pelvis_y"] is not None else None
    tilt_f = filt(optional["pelvis_tilt"]) if optional["pelvis_tilt"] is not None else None

    # 5. events
    sc_subject = (meta.get("sidecar") or {}).get("subject") or {}
    height = S["height_m"] if S["height_m"] is not None else sc_subject.get("height_m")
    lengths, len_note = segment_lengths(S["subject"], thigh_length_m=S["thigh_length_m"],
                                        shank_length_m=S["shank_length_m"], height_m=height)
    thigh, shank = lengths[4], lengths[5]
    detected, det_notes = {}, []
    for side in ("l", "r"):
        times, notes = detect_heel_strikes(
            grid, ang_f, side, method=S["detector"], segment_lengths_m=lengths,
            pelvis_tilt_deg=tilt_f if S["use_pelvis_tilt"] else None, min_stride_s=S["min_stride_s"])
        detected[f"{side}_hs"] = times
        det_notes += notes
    file_hs = {k: events[k] for k in ("l_hs", "r_hs") if k in events}
    agreement = {}
    for k, ref in file_hs.items():
        ref_in = ref[(ref >= grid[0]) & (ref <= grid[-1])]
        pairs, _ = match_events(ref_in, detected[k], tolerance_s=0.2)
        agreement[k] = pairs
    diffs = [abs(p["difference_ms"]) for v in agreement.values() for p in v if p["difference_ms"] is not None]
    missed = sum(p["difference_ms"] is None for v in agreement.values() for p in v)
    max_diff = max(diffs) if diffs else None
    sc = meta.get("sidecar") or {}
    file_kind = sc.get("events_method") or meta.get("conventions", {}).get("events_from", "file")

    use_file = S["events"] == "file" or (S["events"] == "auto" and "r_hs" in events and events["r_hs"].size >= 2)
    if S["events"] == "file" and ("r_hs" not in events or events["r_hs"].size < 2):
        raise file_error(path, "events r_hs", "at least 2 right heel strikes in the file (events='file')",
                         f"{0 if 'r_hs' not in events else events['r_hs'].size}")
    if use_file:
        hs = events["r_hs"]
        used, used_detail = "file", file_kind
    else:
        hs = detected["r_hs"]
        used = "kinematic"
        used_detail = (f"{S['detector']} detector; segment lengths {thigh:.3f} / {shank:.3f} m ({len_note})"
                       + ("" if "r_hs" not in events else "; file has fewer than 2 right heel strikes"))
    hs = np.sort(hs[(hs >= grid[0] - 1e-9) & (hs <= grid[-1] + 1e-9)])

    # 6. cycles
    cycles = []
    if hs.size and hs[0] - grid[0] > 1.5 / fs:
        cycles.append(dict(start_s=float(grid[0]), end_s=float(hs[0]), duration_s=float(hs[0] - grid[0]),
                           status="partial", reason="before the first right heel strike (incomplete cycle)"))
    complete = [(float(a), float(b)) for a, b in zip(hs[:-1], hs[1:])]
    tail = None
    if hs.size and grid[-1] - hs[-1] > 1.5 / fs:
        tail = dict(start_s=float(hs[-1]), end_s=float(grid[-1]), duration_s=float(grid[-1] - hs[-1]),
                    status="partial", reason="after the last right heel strike (incomplete cycle)")
    durations = np.array([b - a for a, b in complete])
    entries = [dict(start_s=a, end_s=b, duration_s=b - a, status="accepted", reason=None) for a, b in complete]
    if durations.size:
        med = float(np.median(durations))
        for e in entries:
            dev = (e["duration_s"] - med) / med
            if abs(dev) > S["max_duration_deviation"]:
                e["status"] = "rejected"
                e["reason"] = (f"duration {e['duration_s']:.3f} s deviates {100 * dev:+.0f}% from the median "
                               f"{med:.3f} s (limit {100 * S['max_duration_deviation']:.0f}%)")
            elif e["duration_s"] < S["min_stride_s"]:
                e["status"] = "rejected"
                e["reason"] = f"duration {e['duration_s']:.3f} s below min_stride_s {S['min_stride_s']:g} s"
    splines = CubicSpline(grid, ang_f, axis=0)
    pel_spline = CubicSpline(grid, pel_f) if pel_f is not None else None
    pct = np.linspace(0.0, 100.0, S["n_points"])
    for e in entries:
        tt = e["start_s"] + pct / 100.0 * e["duration_s"]
        e["_cycle"] = splines(tt)
        e["_pelvis"] = pel_spline(tt) if pel_spline is not None else None
    ok = [e for e in entries if e["status"] == "accepted"]
    shape_note = None
    if len(ok) >= 3:
        stack = np.array([e["_cycle"] for e in ok])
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
                e["status"] = "rejected"
                e["reason"] = "shape outlier: " + ", ".join(
                    f"{JOINT_NAMES[j]} RMS {dist[i, j]:.1f} deg from the other cycles (z {z[i, j]:.1f} > "
                    f"{S['shape_z_limit']:g})" for j in bad)
        ok = [e for e in ok if e["status"] == "accepted"]
    else:
        shape_note = f"shape test not applied: {len(ok)} cycle(s) (needs 3)"
        warnings.append(shape_note)
    for e in entries:
        cycles.append({k: v for k, v in e.items() if not k.startswith("_")})
    if tail:
        cycles.append(tail)
    cycles.sort(key=lambda c: c["start_s"])
    if len(ok) < S["min_cycles"]:
        listed = "; ".join(f"{c['start_s']:.3f}-{c['end_s']:.3f} s {c['status']}"
                           + (f" ({c['reason']})" if c["reason"] else "") for c in cycles) or "none"
        raise file_error(path, "cycles", f"at least {S['min_cycles']} complete accepted cycle(s) "
                         f"between right heel strikes ({used} events)",
                         f"{len(ok)} (right heel strikes {_fmt_times(hs)}; cycles: {listed})")

    # 7. ensemble
    stack = np.array([e["_cycle"] for e in ok])
    mean = stack.mean(axis=0)
    sd = stack.std(axis=0, ddof=1) if len(ok) >= 2 else None
    period = float(np.mean([e["duration_s"] for e in ok]))

    # 8. close and fit
    gap = mean[-1] - mean[0]
    closed = mean - gap[None, :] * (pct[:, None] / 100.0 - 0.5)
    phase = pct[:-1] / 100.0
    coef_deg = fit_series(phase, closed[:-1], S["n_harmonics"])
    residual = closed[:-1] - _series_deg(coef_deg, phase)
    ref_settings = {k: v for k, v in S.items()}
    if S["subject"] is not None:
        ref_settings["subject"] = getattr(S["subject"], "name", str(S["subject"]))
    ref_settings.update(edge_applied=edge, filter_passes=2, filter_design="scipy.signal.butter(output='sos') + sosfiltfilt",
                        segment_lengths_m=list(lengths), segment_lengths_note=len_note,
                        events_used=used, closure="linear ramp removing the end-minus-start gap",
                        sample_rate_hz=fs, grid_mode=ginfo["mode"])
    if S["n_harmonics"] / period > S["cutoff_hz"]:
        warnings.append(f"highest harmonic {S['n_harmonics'] / period:.1f} Hz is above the filter cut-off "
                        f"{S['cutoff_hz']:g} Hz: fewer harmonics would be as accurate and smoother")

    # 9. pelvis
    pel_coef = None
    pel_note = "no pelvis vertical position in the recording"
    if not S["include_pelvis"]:
        pel_note = "include_pelvis = False"
    elif pel_f is not None:
        pm = np.array([e["_pelvis"] for e in ok]).mean(axis=0)
        pm = pm - pm.mean()
        pgap = pm[-1] - pm[0]
        pclosed = pm - pgap * (pct / 100.0 - 0.5)
        pel_coef = fit_series(phase, pclosed[:-1] - pclosed[:-1].mean(), S["n_harmonics"])
        pel_coef[0] = 0.0
        pel_note = (f"range {1000 * np.ptp(pm):.1f} mm over the mean cycle, closure gap {1000 * pgap:+.1f} mm")
    elif rec.pelvis_y_m is not None:
        pel_note = "pelvis vertical position present but not usable (see warnings)"

    source = meta.get("source") or (str(path) if path else "<memory>")
    md = {
        "reader": meta.get("reader"), "file": path, "conventions": meta.get("conventions", {}),
        "cycles": cycles, "events_used": used,
        "event_agreement_ms": {k: [p["difference_ms"] for p in v] for k, v in agreement.items()},
        "citation": sc.get("citation"), "license": sc.get("license"),
        "walking_speed_m_s": sc.get("walking_speed_m_s"),
    }
    coef_model = GaitReference.from_clinical_coefficients(coef_deg, period, source=source).coefficients
    ref = GaitReference(coef_model, period, source=source, settings=ref_settings, cycle_percent=pct,
                        mean_cycle_deg=mean, sd_cycle_deg=sd, n_cycles=len(ok),
                        pelvis_y_coefficients=pel_coef, metadata=md)

    # peak accelerations: reference vs finite differences over the accepted cycles
    tt = np.linspace(0.0, period, 2000, endpoint=False)
    _, _, qdd_deg = ref.evaluate_clinical_deg(tt)
    _, _, qdd_rad = ref.evaluate(tt)
    mask = np.zeros(grid.size, bool)
    for e in ok:
        mask |= (grid >= e["start_s"]) & (grid <= e["end_s"])
    fd_raw = _second_difference(raw_angles, fs)
    fd_f = _second_difference(ang_f, fs)
    peak = {
        "reference_rad_s2": dict(zip(JOINT_NAMES, np.max(np.abs(qdd_rad), axis=0).tolist())),
        "reference_deg_s2": dict(zip(JOINT_NAMES, np.max(np.abs(qdd_deg), axis=0).tolist())),
        "raw_fd_deg_s2": dict(zip(JOINT_NAMES, np.max(np.abs(fd_raw[mask]), axis=0).tolist())),
        "filtered_fd_deg_s2": dict(zip(JOINT_NAMES, np.max(np.abs(fd_f[mask]), axis=0).tolist())),
        "note": "finite differences: central second difference at the sample rate over the accepted cycles",
    }
    fit = {
        "n_harmonics": S["n_harmonics"],
        "closure_gap_deg": dict(zip(JOINT_NAMES, gap.tolist())),
        "residual_rms_deg": dict(zip(JOINT_NAMES, np.sqrt(np.mean(residual ** 2, axis=0)).tolist())),
        "residual_max_deg": dict(zip(JOINT_NAMES, np.max(np.abs(residual), axis=0).tolist())),
    }
    ev = {
        "used": used, "used_detail": used_detail,
        "file": {k: v.tolist() for k, v in events.items()},
        "detected": {k: v.tolist() for k, v in detected.items()},
        "file_events_kind": file_kind,
        "agreement": agreement,
        "max_abs_difference_ms": max_diff,
        "missed": missed,
        "within_tolerance": None if max_diff is None else bool(max_diff <= S["event_tolerance_ms"] and missed == 0),
        "detector_notes": det_notes,
        "segment_lengths_m": list(lengths),
    }
    report = ProcessingReport(
        source=source, file=path, settings=ref_settings,
        sampling={"sample_rate_hz": fs, "n_samples": int(grid.size), "duration_s": float(grid[-1] - grid[0]),
                  "grid_mode": ginfo["mode"], "max_jitter_s": ginfo["max_jitter_s"],
                  "time_normalized_input": normalized},
        gaps_filled=gaps, events=ev, cycles=cycles, n_accepted=len(ok), period_s=period, fit=fit,
        peak_qdd=peak, pelvis={"included": pel_coef is not None, "note": pel_note},
        conventions=meta.get("conventions", {}), warnings=warnings + det_notes, cycles_deg=stack)
    return ref, report


def _series_deg(coef, phase):
    from exo_gait_player.fourier import design_matrix

    return design_matrix(phase, (coef.shape[1] - 1) // 2) @ coef.T


def _second_difference(x, fs):
    d = np.full_like(x, np.nan)
    d[1:-1] = (x[2:] - 2 * x[1:-1] + x[:-2]) * fs * fs
    d[0], d[-1] = d[1], d[-2]
    return d
