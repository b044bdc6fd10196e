"""Heel strikes from the kinematics, and their agreement with reference events.

Detector (``method="ankle_anterior"``, default):

1. **Stride candidates** -- the ankle's most anterior position relative to the hip (Zeni et al.
   2008 use heel minus sacrum marker; here the ankle, through the model's forward kinematics):
   the model angles of :func:`exo_dynamics.joints.clinical_deg_to_model` (hip = absolute thigh
   angle when the pelvis tilt is known) go through :func:`exo_dynamics.kinematics.joint_positions`
   with the subject's segment lengths; each local maximum of the ankle's forward position
   relative to the hip (at most one per ``min_stride_s``, prominent) is one heel strike. The
   signal is padded with its minimum, so that a stride cut by an end of the file counts.
2. ``method="foot_pitch"`` refines each candidate to the maximum of the foot segment's pitch
   (ankle-to-toe angle, toes highest) within -60 / +100 ms of it.

Both are located to a fraction of a sample by a parabola through the three samples around the
maximum, and then shifted by a constant (:data:`HS_OFFSET_S`): uncorrected, both fire early
against the 20 N force-plate heel strikes of the shared trials (by 22.5 / 22.7 ms on average).
The offset is minus that mean error with each of the two trials weighted equally, so the
corrected errors (:data:`HS_ERROR_MS`) are in-sample; docs/gait_pipeline.md gives every event,
the leave-one-trial-out check and the caveat (the bias is mostly the time those force records
take to rise to 20 N).
"""

from __future__ import annotations

import numpy as np
from scipy.signal import find_peaks

from exo_dynamics.joints import clinical_deg_to_model

from .errors import ParameterError

__all__ = ["DETECTORS", "DEFAULT_HEIGHT_M", "HS_OFFSET_S", "HS_ERROR_MS", "leg_kinematics", "detect_heel_strikes",
           "ankle_posterior_times", "match_events", "segment_lengths"]

DETECTORS = ("ankle_anterior", "foot_pitch")
#: Default body height when neither a subject nor a height is known, m.
DEFAULT_HEIGHT_M = 1.75
#: Constant added to each detector's landmark time, s: minus its mean error against the
#: force-plate heel strikes of the two shared trials, each trial weighted equally (module
#: docstring), rounded to 1 ms.
HS_OFFSET_S = {"foot_pitch": 0.019, "ankle_anterior": 0.021}
#: Error (detected minus force plate, ms) of each detector with its HS_OFFSET_S, on the events
#: the offset was chosen on: 11 measurements of 7 force-plate heel strikes (the subject01 trial
#: through two IK models, the Rajagopal trial), docs/gait_pipeline.md. Checked against the
#: shared data by test/test_gait_grf.py.
HS_ERROR_MS = {
    "foot_pitch": {"mean": -3.74, "sd": 8.01, "max_abs": 15.37, "n": 11, "events": 7, "trials": 2},
    "ankle_anterior": {"mean": -1.52, "sd": 5.05, "max_abs": 10.23, "n": 11, "events": 7, "trials": 2},
}


def segment_lengths(subject=None, *, thigh_length_m=None, shank_length_m=None, height_m=None):
    """The seven model segment lengths (m, ``exo_dynamics.subject.SEGMENT_NAMES`` order).

    Parameters
    ----------
    subject : str, Path or exo_dynamics.Subject, optional
        A preset name (``"M01"``), a subject YAML file, or a Subject: its segment lengths.
    thigh_length_m, shank_length_m : float, optional
        Override both sides' thigh / shank.
    height_m : float, optional
        Without a subject: Winter's length fractions of this height (default 1.75 m).

    Returns
    -------
    lengths : tuple of 7 float
    note : str
        Where the lengths come from.
    """
    from exo_dynamics.subject import WINTER_LENGTH_FRACTION, Subject

    if subject is not None:
        s = subject if isinstance(subject, Subject) else Subject.load(subject)
        lengths = list(s.lengths)
        note = f"subject {s.name}"
    else:
        h = DEFAULT_HEIGHT_M if height_m is None else float(height_m)
        if not (np.isfinite(h) and 0.5 < h < 2.5):
            raise ParameterError(f"height_m: expected a body height in (0.5, 2.5) m, got {height_m!r}")
        f = WINTER_LENGTH_FRACTION
        lengths = [f["trunk"] * h] + [f["thigh"] * h, f["shank"] * h, f["foot"] * h] * 2
        note = (f"Winter (2009) length fractions of height {h:g} m"
                + (" (default height)" if height_m is None else ""))
    for value, idx, name in ((thigh_length_m, (1, 4), "thigh_length_m"),
                             (shank_length_m, (2, 5), "shank_length_m")):
        if value is None:
            continue
        v = float(value)
        if not (np.isfinite(v) and 0.1 < v < 1.0):
            raise ParameterError(f"{name}: expected a segment length in (0.1, 1.0) m, got {value!r}")
        for i in idx:
            lengths[i] = v
        note += f"; {name} = {v:g} m given"
    return tuple(float(x) for x in lengths), note


def leg_kinematics(angles_deg, side: str, segment_lengths_m, pelvis_tilt_deg=None):
    """Ankle position relative to the hip and foot pitch, by the model's forward kinematics.

    The six clinical angles are mapped with :func:`exo_dynamics.joints.clinical_deg_to_model`
    (trunk upright, pelvis at the origin) and the points come from
    :func:`exo_dynamics.kinematics.joint_positions`.

    Parameters
    ----------
    angles_deg : ndarray, shape (N, 6)
        Clinical angles, degrees, ``JOINT_NAMES`` order.
    side : {"l", "r"}
    segment_lengths_m : sequence of 7 float
        Model segment lengths, m (:func:`segment_lengths`).
    pelvis_tilt_deg : ndarray, shape (N,), optional
        + = posterior; added to the hip flexion to get the absolute thigh angle.

    Returns
    -------
    ankle_x_m : ndarray, shape (N,)
        Forward position of the ankle relative to the hip, m.
    foot_pitch_rad : ndarray, shape (N,)
        Angle of the foot segment (ankle to toe) from the x axis, rad (+ = toes up).
    """
    from exo_dynamics.joints import TRUNK_UPRIGHT
    from exo_dynamics.kinematics import joint_positions

    a = np.array(angles_deg, dtype=float)
    if pelvis_tilt_deg is not None:
        a[:, [0, 3]] += np.asarray(pelvis_tilt_deg, dtype=float)[:, None]
    q = np.zeros((a.shape[0], 9))
    q[:, 0] = TRUNK_UPRIGHT
    q[:, 1:7] = clinical_deg_to_model(a)
    p = joint_positions(np.asarray(segment_lengths_m, dtype=float), q)
    ankle = p[f"{side}_ankle"]
    ankle_x = ankle[:, 0] - p["pelvis"][:, 0]
    foot = p[f"{side}_toe"] - ankle
    return ankle_x, np.unwrap(np.arctan2(foot[:, 1], foot[:, 0]))


def _parabolic_peak(y, i):
    """Sub-sample offset (in samples) of the maximum at index i."""
    if i <= 0 or i >= len(y) - 1:
        return 0.0
    a, b, c = y[i - 1], y[i], y[i + 1]
    den = a - 2 * b + c
    if den >= 0:
        return 0.0
    return float(np.clip(0.5 * (a - c) / den, -0.5, 0.5))


def _stride_extrema(x, dt: float, min_stride_s: float, prominence_fraction: float = 0.25):
    """Indices of the prominent maxima of ``x``, at most one per ``min_stride_s``.

    ``x`` is padded with its minimum at both ends, so that a maximum near an end of the file
    (a stride cut by the recording) counts with the rise on its one complete side; the first
    and last samples themselves are never maxima (nothing shows that ``x`` turns there).
    """
    span = float(np.ptp(x))
    lo = float(np.min(x))
    padded = np.concatenate([[lo], x, [lo]])
    peaks, _ = find_peaks(padded, distance=max(1, int(min_stride_s / dt)),
                          prominence=prominence_fraction * span)
    peaks = peaks - 1
    return peaks[(peaks > 0) & (peaks < x.size - 1)]


def detect_heel_strikes(time_s, angles_deg, side: str, *, method: str = "ankle_anterior",
                        segment_lengths_m, pelvis_tilt_deg=None,
                        min_stride_s: float = 0.5, window_s=(-0.06, 0.10), offset_s=None):
    """Heel-strike times of one leg, from (filtered) joint angles.

    Parameters
    ----------
    time_s : ndarray, shape (N,)
        Uniform sample times, s.
    angles_deg : ndarray, shape (N, 6)
        Filtered clinical angles, degrees.
    side : {"l", "r"}
    method : {"ankle_anterior", "foot_pitch"}
        See the module docstring.
    segment_lengths_m : sequence of 7 float
        Model segment lengths, m (:func:`segment_lengths`).
    pelvis_tilt_deg : ndarray, shape (N,), optional
    min_stride_s : float
        Shortest time between two heel strikes of one leg, s.
    window_s : (float, float)
        Search window of the refinement around each candidate, s.
    offset_s : float, optional
        Added to every detected time, s. None: :data:`HS_OFFSET_S` of the method (the bias
        measured against force plates, see the module docstring); 0 for the uncorrected
        landmark.

    Returns
    -------
    times : ndarray, shape (n,)
        Heel strikes, s.
    notes : list of str
        Anything worth reporting (a refinement that fell back to the candidate).
    """
    if method not in DETECTORS:
        raise ParameterError(f"method: expected one of {DETECTORS}, got {method!r}")
    if side not in ("l", "r"):
        raise ParameterError(f"side: expected 'l' or 'r', got {side!r}")
    offset = HS_OFFSET_S[method] if offset_s is None else float(offset_s)
    if not (np.isfinite(offset) and abs(offset) <= 0.1):
        raise ParameterError(f"offset_s: expected a correction within +/- 0.1 s, got {offset_s!r}")
    t = np.asarray(time_s, dtype=float)
    dt = (t[-1] - t[0]) / (t.size - 1)
    ax, pitch = leg_kinematics(angles_deg, side, segment_lengths_m, pelvis_tilt_deg)
    if float(np.ptp(ax)) <= 0:
        return np.array([]), ["ankle does not move"]
    peaks = _stride_extrema(ax, dt, min_stride_s)
    notes = []
    out = []
    for i in peaks:
        if method == "ankle_anterior":
            out.append(t[i] + _parabolic_peak(ax, i) * dt)
            continue
        lo = max(0, i + int(np.floor(window_s[0] / dt)))
        hi = min(t.size - 1, i + int(np.ceil(window_s[1] / dt)))
        k = lo + int(np.argmax(pitch[lo:hi + 1]))
        if k in (lo, hi) and not (k == 0 or k == t.size - 1):
            notes.append(f"{side}_hs near {t[i]:.3f} s: no foot-pitch maximum within the window, "
                         f"ankle-anterior time kept")
            out.append(t[i] + _parabolic_peak(ax, i) * dt)
        elif k in (0, t.size - 1):
            notes.append(f"{side}_hs near {t[i]:.3f} s: foot-pitch maximum at the edge of the data, "
                         f"ankle-anterior time kept")
            out.append(t[i] + _parabolic_peak(ax, i) * dt)
        else:
            out.append(t[k] + _parabolic_peak(pitch, k) * dt)
    return np.asarray(out, dtype=float) + offset, notes


def ankle_posterior_times(time_s, angles_deg, side: str, *, segment_lengths_m, pelvis_tilt_deg=None,
                          min_stride_s: float = 0.5):
    """Times of the ankle's most posterior position relative to the hip (just before toe-off).

    Used to pair force-plate contacts with the feet (:func:`exo_gait_player.grf.pair_contacts`),
    not as a toe-off detector (it is not measured against force plates).

    Parameters
    ----------
    time_s : ndarray, shape (N,)
        Uniform sample times, s.
    angles_deg : ndarray, shape (N, 6)
        Filtered clinical angles, deg.
    side : {"l", "r"}
    segment_lengths_m : sequence of 7 float
    pelvis_tilt_deg : ndarray, shape (N,), optional
    min_stride_s : float

    Returns
    -------
    ndarray, shape (n,)
        s, located to a fraction of a sample.
    """
    t = np.asarray(time_s, dtype=float)
    dt = (t[-1] - t[0]) / (t.size - 1)
    ax, _ = leg_kinematics(angles_deg, side, segment_lengths_m, pelvis_tilt_deg)
    if float(np.ptp(ax)) <= 0:
        return np.array([])
    return np.array([t[i] + _parabolic_peak(-ax, i) * dt for i in _stride_extrema(-ax, dt, min_stride_s)])


def match_events(reference_s, detected_s, tolerance_s: float = 0.2):
    """Pair each reference event with the nearest detected one.

    Parameters
    ----------
    reference_s, detected_s : array_like
        Event times, s.
    tolerance_s : float
        Pairs further apart than this are not pairs (the event was missed).

    Returns
    -------
    pairs : list of dict
        ``{"reference_s", "detected_s", "difference_ms"}`` (detected - reference) for every
        reference event; ``detected_s`` and ``difference_ms`` are None where nothing matched.
    unmatched_detected : list of float
        Detected events paired with no reference event.
    """
    ref = np.asarray(reference_s, dtype=float).ravel()
    det = np.asarray(detected_s, dtype=float).ravel()
    used = set()
    pairs = []
    for r in ref:
        if det.size:
            k = int(np.argmin(np.abs(det - r)))
            if abs(det[k] - r) <= tolerance_s:
                used.add(k)
                pairs.append({"reference_s": float(r), "detected_s": float(det[k]),
                              "difference_ms": float(1000.0 * (det[k] - r))})
                continue
        pairs.append({"reference_s": float(r), "detected_s": None, "difference_ms": None})
    return pairs, [float(d) for i, d in enumerate(det) if i not in used]
