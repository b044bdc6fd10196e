"""Readers of walking recordings: the project CSV, OpenSim ``.mot`` / ``.sto`` and C3D.

Every reader returns a :class:`~exo_gait_player.recording.GaitRecording` in the project's
conventions (seconds, clinical degrees in ``JOINT_NAMES`` order, metres) and records in
``metadata["conventions"]`` every column name, unit and sign it applied.

The project CSV format
----------------------
One header row, then one row per sample, comma-separated, ``.`` as decimal point, an empty field
(or ``nan``) for a missing value::

    time_s, l_hip, l_knee, l_ankle, r_hip, r_knee, r_ankle, pelvis_x_m, pelvis_y_m,
    [pelvis_tilt_deg], [any extra columns], [l_hs, r_hs, l_to, r_to]

- ``time_s`` in seconds, strictly increasing;
- joint angles in **degrees, clinical convention**: hip flexion +, knee flexion +, ankle
  dorsiflexion + (other names, units and signs: pass a :class:`ColumnSpec`);
- ``pelvis_x_m`` / ``pelvis_y_m``: pelvis position in the lab frame, m (x forward, y up), optional;
- ``pelvis_tilt_deg``: + = posterior tilt (OpenSim ``pelvis_tilt``), optional;
  ``pelvis_anterior_tilt_deg`` (+ = anterior, Plug-in Gait) is accepted instead, negated;
- event flags ``l_hs, r_hs, l_to, r_to``: 1 on the sample nearest a heel strike / toe off, else 0.

An optional JSON *sidecar* with the same stem (``trial.csv`` -> ``trial.json``) may give:
``events_s`` (a dict of event-time lists in seconds, preferred over the flags because it is not
rounded to a sample), ``time_is_normalized`` (true when ``time_s`` is a fraction of one gait cycle
rather than seconds), ``subject`` (``height_m``, ``mass_kg``), ``walking_speed_m_s``, ``source``,
``citation``, ``license`` and ``sign_conventions`` (free text). Everything read from it is kept in
``metadata["sidecar"]``.

OpenSim ``.mot`` / ``.sto``
---------------------------
Header up to ``endheader`` (``inDegrees=yes|no`` gives the unit), then a tab-separated row of
column labels and the data. The sagittal coordinates are read: ``hip_flexion_{l,r}``,
``knee_angle_{l,r}``, ``ankle_angle_{l,r}``, ``pelvis_tx``, ``pelvis_ty``, ``pelvis_tilt``
(OpenSim 4 state paths such as ``/jointset/hip_r/hip_flexion_r/value`` match too). **Knee sign:**
the gait2392 / gait10dof18musc family has knee flexion negative, the Rajagopal 2016 model
positive. ``knee_sign="auto"`` (default) flips the knee when its median is negative (walking knees
are flexed on average); pass ``+1`` or ``-1`` to force it. The choice is recorded.

C3D (Plug-in Gait outputs)
--------------------------
Read through ``ezc3d``. Angles from the model outputs ``LHipAngles``, ``LKneeAngles``,
``LAnkleAngles``, ``RHipAngles``, ``RKneeAngles``, ``RAnkleAngles`` (a ``Subject:`` prefix is
allowed), component 0 (X = sagittal: flexion / dorsiflexion +, degrees). Events from the
``EVENT`` group (``CONTEXTS`` Left/Right, ``LABELS`` Foot Strike/Foot Off, ``TIMES`` minutes and
seconds). Pelvis position, when the markers exist, is the mean of ``LASI, RASI, LPSI, RPSI``
(``POINT:UNITS`` mm or m; vertical axis z by default).
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from exo_dynamics.joints import JOINT_NAMES

from .errors import file_error, read_text
from .recording import EVENT_KEYS, GaitRecording

__all__ = [
    "ColumnSpec", "read_recording", "read_csv", "read_mot", "read_c3d", "write_csv",
    "check_time", "check_angle_units", "read_storage", "check_c3d_layout", "open_c3d", "NO_MOTION_DEG", "OPENSIM_COORDINATES",
    "PIG_ANGLE_LABELS",
]

#: OpenSim coordinate names of the six joints, in JOINT_NAMES order.
OPENSIM_COORDINATES = ("hip_flexion_l", "knee_angle_l", "ankle_angle_l",
                       "hip_flexion_r", "knee_angle_r", "ankle_angle_r")
#: Plug-in Gait angle outputs of the six joints, in JOINT_NAMES order.
PIG_ANGLE_LABELS = ("LHipAngles", "LKneeAngles", "LAnkleAngles",
                    "RHipAngles", "RKneeAngles", "RAnkleAngles")

_LENGTH_SCALE = {"m": 1.0, "mm": 1e-3, "cm": 1e-2}


@dataclass(frozen=True)
class ColumnSpec:
    """Column names, units and signs of a CSV file (defaults: the project's format).

    Attributes
    ----------
    time : str
        Time column (seconds).
    joints : tuple of 6 str
        Angle columns in ``JOINT_NAMES`` order.
    angle_unit : {"deg", "rad"}
        Unit of the angle columns as declared by the user.
    signs : tuple of 6 float
        Factor (+1 or -1) turning each file angle (after unit conversion) into the clinical angle.
    pelvis_x, pelvis_y : str or None
        Pelvis position columns; ``length_unit`` gives their unit.
    length_unit : {"m", "mm", "cm"}
    pelvis_tilt : str or None
        Pelvis tilt column (degrees); ``pelvis_tilt_sign`` turns it into + = posterior.
    pelvis_tilt_sign : float
    events : tuple of 4 str
        Event flag columns for ``l_hs, r_hs, l_to, r_to`` (absent columns are simply no events).
    """

    time: str = "time_s"
    joints: tuple = JOINT_NAMES
    angle_unit: str = "deg"
    signs: tuple = (1.0,) * 6
    pelvis_x: str | None = "pelvis_x_m"
    pelvis_y: str | None = "pelvis_y_m"
    length_unit: str = "m"
    pelvis_tilt: str | None = "pelvis_tilt_deg"
    pelvis_tilt_sign: float = 1.0
    events: tuple = EVENT_KEYS

    def validated(self, path) -> "ColumnSpec":
        """Check the spec itself; raise :class:`GaitDataError` naming ``path`` if it is wrong."""
        if len(self.joints) != 6:
            raise file_error(path, "columns.joints", "6 column names in JOINT_NAMES order",
                             f"{len(self.joints)} names")
        if self.angle_unit not in ("deg", "rad"):
            raise file_error(path, "columns.angle_unit", "'deg' or 'rad'", repr(self.angle_unit))
        if len(self.signs) != 6 or any(float(s) not in (1.0, -1.0) for s in self.signs):
            raise file_error(path, "columns.signs", "6 values, each +1 or -1", repr(self.signs))
        if self.length_unit not in _LENGTH_SCALE:
            raise file_error(path, "columns.length_unit", f"one of {sorted(_LENGTH_SCALE)}",
                             repr(self.length_unit))
        if float(self.pelvis_tilt_sign) not in (1.0, -1.0):
            raise file_error(path, "columns.pelvis_tilt_sign", "+1 or -1", repr(self.pelvis_tilt_sign))
        return self


# --------------------------------------------------------------------------------------------
# checks shared by every reader
# --------------------------------------------------------------------------------------------

def check_time(time_s, path, field_name: str = "time_s") -> np.ndarray:
    """Check that times are finite and strictly increasing; return them as a float array.

    Raises
    ------
    GaitDataError
        ``<file>: time_s: expected strictly increasing times, got ...``.
    """
    t = np.asarray(time_s, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise file_error(path, field_name, "at least 2 samples", f"{t.size}")
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise file_error(path, field_name, "finite times", f"a non-finite time at row {bad[0]}")
    d = np.diff(t)
    bad = np.flatnonzero(d <= 0)
    if bad.size:
        i = int(bad[0])
        raise file_error(path, field_name, "strictly increasing times",
                         f"t[{i + 1}] = {t[i + 1]:.6g} s after t[{i}] = {t[i]:.6g} s "
                         f"({bad.size} non-increasing step(s))")
    return t


#: Below this largest range of motion (deg, over every joint and the whole file) a recording is
#: rejected as "joints without motion".
NO_MOTION_DEG = 1.0


def check_angle_units(angles_deg, path, declared_unit: str) -> None:
    """Reject angles whose range of motion is implausible for walking in the declared unit.

    Walking knees move through tens of degrees. In order:

    - angles declared in degrees whose largest range of motion over all six joints is between
      0.5 and 10 with every value within +/- (pi + 0.2) are radians (a walking knee moves at
      least 0.5 rad);
    - a largest range of motion below :data:`NO_MOTION_DEG` (1 deg) is a recording without
      motion ("joints without motion");
    - any joint moving through more than 180 degrees is not walking data in the declared unit.

    Parameters
    ----------
    angles_deg : ndarray, shape (N, 6)
        The file's angles converted to degrees by the declared unit.
    path : str or Path
        For messages.
    declared_unit : {"deg", "rad"}
        What the file (or the user) declared.

    Raises
    ------
    GaitDataError
    """
    a = np.asarray(angles_deg, dtype=float)
    for j, name in enumerate(JOINT_NAMES):
        n_ok = int(np.count_nonzero(np.isfinite(a[:, j])))
        if n_ok < 2:
            raise file_error(path, f"angles[{name}]", "at least 2 finite samples",
                             f"{n_ok} of {a.shape[0]}")
    with np.errstate(all="ignore"):
        rom = np.nanmax(a, axis=0) - np.nanmin(a, axis=0)
        maxabs = float(np.nanmax(np.abs(a)))
    largest = float(np.nanmax(rom))
    if declared_unit == "deg" and 0.5 <= largest < 10.0 and maxabs <= math.pi + 0.2:
        raise file_error(path, "angles (declared degrees)",
                         "a walking range of motion of tens of degrees (the knee moves 40-75 deg)",
                         f"largest range of motion {largest:.3g} over all joints and every |value| "
                         f"<= {maxabs:.3g}: these look like radians; declare angle_unit='rad'")
    if largest < NO_MOTION_DEG:
        raise file_error(path, "angles", f"joints that move (a largest range of motion of at least "
                         f"{NO_MOTION_DEG:g} deg; walking knees move 40-75 deg)",
                         f"joints without motion (largest range of motion {largest:.3g} deg, "
                         f"{JOINT_NAMES[int(np.nanargmax(rom))]})")
    if largest > 180.0:
        j = int(np.nanargmax(rom))
        hint = " (declared radians: are these degrees?)" if declared_unit == "rad" else ""
        raise file_error(path, f"angles[{JOINT_NAMES[j]}]",
                         "a range of motion below 180 deg", f"{largest:.4g} deg{hint}")


# --------------------------------------------------------------------------------------------
# CSV
# --------------------------------------------------------------------------------------------

def _csv_form(spec: "ColumnSpec") -> str:
    return (f"a UTF-8 CSV with a header row ({', '.join((spec.time, *spec.joints))}, ...) "
            f"and one row of numbers per sample")


def _show_header(header, limit: int = 10) -> str:
    shown = [h[:40] for h in header[:limit]]
    return repr(shown) + (f" ... ({len(header)} columns)" if len(header) > limit else "")


def _read_table(path: Path, form: str, required=()):
    text = read_text(path, form)
    try:
        rows = list(csv.reader(io.StringIO(text, newline="")))
    except csv.Error as exc:
        raise file_error(path, "file", form, f"text that is not CSV ({exc})") from None
    rows = [r for r in rows if r and any(c.strip() for c in r)]
    if len(rows) < 2:
        raise file_error(path, "rows", "a header row and at least one data row", f"{len(rows)} row(s)")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in required if c not in header]
    if missing:
        raise file_error(path, "columns", f"columns {list(required)}",
                         f"missing {missing} (header: {_show_header(header)})")
    data = np.full((len(rows) - 1, len(header)), np.nan)
    for i, row in enumerate(rows[1:]):
        if len(row) != len(header):
            raise file_error(path, f"row {i + 2}", f"{len(header)} fields (as in the header)",
                             f"{len(row)} fields")
        for j, cell in enumerate(row):
            c = cell.strip()
            if c == "" or c.lower() == "nan":
                continue
            try:
                data[i, j] = float(c)
            except ValueError:
                raise file_error(path, f"row {i + 2}, column {header[j][:40]!r}", "a number",
                                 repr(cell[:40])) from None
    return header, data


def _load_sidecar(path: Path, sidecar) -> dict:
    if sidecar is False or sidecar is None:
        return {}
    sc = Path(path).with_suffix(".json") if sidecar is True else Path(sidecar)
    if not sc.exists():
        if sidecar is True:
            return {}
        raise file_error(sc, "file", "an existing JSON sidecar", "no such file")
    text = read_text(sc, "a UTF-8 JSON sidecar")
    try:
        obj = json.loads(text)
    except ValueError as exc:
        raise file_error(sc, "file", "valid JSON", f"{type(exc).__name__}: {exc}") from None
    if not isinstance(obj, dict):
        raise file_error(sc, "top level", "a JSON object", type(obj).__name__)
    obj["_path"] = str(sc)
    return obj


def _events_from_sidecar(sc: dict, path) -> dict | None:
    ev = sc.get("events_s")
    if ev is None:
        return None
    if not isinstance(ev, dict):
        raise file_error(sc.get("_path", path), "events_s", "an object of event-time lists",
                         type(ev).__name__)
    out = {}
    for k, v in ev.items():
        if k not in EVENT_KEYS:
            continue
        try:
            out[k] = np.asarray([float(x) for x in v], dtype=float)
        except (TypeError, ValueError):
            raise file_error(sc.get("_path", path), f"events_s.{k}", "a list of numbers (s)",
                             repr(v)) from None
    return out


def read_csv(path, *, columns: ColumnSpec | None = None, sidecar=True) -> GaitRecording:
    """Read a recording in the project CSV format (see the module docstring).

    Parameters
    ----------
    path : str or Path
    columns : ColumnSpec, optional
        Column names, units and signs; default: the project's format.
    sidecar : bool or path
        True: use ``<stem>.json`` next to the file if it exists; a path: that file (must exist);
        False: ignore sidecars.

    Returns
    -------
    GaitRecording

    Raises
    ------
    GaitDataError
        Missing joint or time columns, unparsable cells, non-increasing time, implausible units.
    """
    path = Path(path)
    spec = (columns or ColumnSpec()).validated(path)
    header, data = _read_table(path, _csv_form(spec), required=(spec.time, *spec.joints))
    col = {h: i for i, h in enumerate(header)}
    t = check_time(data[:, col[spec.time]], path, spec.time)
    scale = 1.0 if spec.angle_unit == "deg" else 180.0 / math.pi
    raw = np.column_stack([data[:, col[c]] for c in spec.joints])
    angles = raw * scale * np.asarray(spec.signs, dtype=float)
    check_angle_units(raw * scale, path, spec.angle_unit)

    lscale = _LENGTH_SCALE[spec.length_unit]
    px = data[:, col[spec.pelvis_x]] * lscale if spec.pelvis_x in col else None
    py = data[:, col[spec.pelvis_y]] * lscale if spec.pelvis_y in col else None
    tilt, tilt_col, tilt_sign = None, None, float(spec.pelvis_tilt_sign)
    if spec.pelvis_tilt in col:
        tilt_col = spec.pelvis_tilt
    elif spec.pelvis_tilt == "pelvis_tilt_deg" and "pelvis_anterior_tilt_deg" in col:
        tilt_col, tilt_sign = "pelvis_anterior_tilt_deg", -1.0
    if tilt_col is not None:
        tilt = data[:, col[tilt_col]] * tilt_sign

    sc = _load_sidecar(path, sidecar)
    events = _events_from_sidecar(sc, path)
    events_source = "sidecar events_s" if events is not None else "flag columns"
    if events is None:
        events = {}
        for key, name in zip(EVENT_KEYS, spec.events):
            if name in col:
                flags = data[:, col[name]]
                events[key] = t[np.flatnonzero(np.nan_to_num(flags) > 0.5)]
    events = {k: v for k, v in events.items() if v.size}

    used = {spec.time, *spec.joints, spec.pelvis_x, spec.pelvis_y, tilt_col, *spec.events}
    meta = {
        "reader": "csv",
        "file": str(path),
        "source": sc.get("source", str(path)),
        "conventions": {
            "columns": asdict(spec),
            "angle_unit_in_file": spec.angle_unit,
            "angle_signs": list(map(float, spec.signs)),
            "pelvis_tilt_column": tilt_col,
            "pelvis_tilt_sign_applied": tilt_sign if tilt_col else None,
            "length_unit_in_file": spec.length_unit,
            "events_from": events_source if events else "none",
        },
        "extra_columns": [h for h in header if h not in used],
        "time_is_normalized": bool(sc.get("time_is_normalized", False)),
        "sidecar": {k: v for k, v in sc.items() if k not in ("sanity_check",)},
    }
    return GaitRecording(t, angles, px, py, tilt, events, meta, str(path))


def write_csv(rec: GaitRecording, path, *, sidecar: bool = True, fmt: str = "%.6f") -> Path:
    """Write a recording in the project CSV format (and a JSON sidecar with exact event times).

    Parameters
    ----------
    rec : GaitRecording
    path : str or Path
    sidecar : bool
        Also write ``<stem>.json`` with ``events_s`` and ``time_is_normalized``.
    fmt : str
        printf format of the numbers.

    Returns
    -------
    Path
        The CSV written.
    """
    path = Path(path)
    n = rec.n_samples
    cols = {"time_s": rec.time_s}
    for j, name in enumerate(JOINT_NAMES):
        cols[name] = rec.angles_deg[:, j]
    nan = np.full(n, np.nan)
    cols["pelvis_x_m"] = rec.pelvis_x_m if rec.pelvis_x_m is not None else nan
    cols["pelvis_y_m"] = rec.pelvis_y_m if rec.pelvis_y_m is not None else nan
    if rec.pelvis_tilt_deg is not None:
        cols["pelvis_tilt_deg"] = rec.pelvis_tilt_deg
    for key in EVENT_KEYS:
        flags = np.zeros(n)
        for te in rec.events_s.get(key, ()):
            flags[int(np.argmin(np.abs(rec.time_s - te)))] = 1
        cols[key] = flags
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(list(cols))
        for i in range(n):
            w.writerow(["" if not np.isfinite(v[i]) else
                        (str(int(v[i])) if k in EVENT_KEYS else fmt % v[i]) for k, v in cols.items()])
    if sidecar:
        sc = {"events_s": {k: [float(x) for x in v] for k, v in rec.events_s.items()},
              "time_is_normalized": bool(rec.metadata.get("time_is_normalized", False)),
              "source": rec.metadata.get("source", "written by exo_gait_player.readers.write_csv")}
        path.with_suffix(".json").write_text(json.dumps(sc, indent=1))
    return path


# --------------------------------------------------------------------------------------------
# OpenSim .mot / .sto
# --------------------------------------------------------------------------------------------

def _match_column(labels, target):
    for i, lab in enumerate(labels):
        if lab == target or lab.endswith("/" + target + "/value") or lab.endswith("/" + target):
            return i
    return None


#: The expected form of an OpenSim storage file, for messages.
STORAGE_FORM = ("a UTF-8 OpenSim storage text (.mot / .sto: header lines closed by 'endheader', "
                "a tab-separated row of column labels, rows of numbers)")


def read_storage(path):
    """Header, column labels and numbers of an OpenSim ``.mot`` / ``.sto`` storage file.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    header : dict of str to str
        ``key=value`` lines before ``endheader``.
    labels : list of str
        Column labels, one per column.
    data : ndarray, shape (n_rows, n_columns)

    Raises
    ------
    GaitDataError
        Not UTF-8 text, no ``endheader``, fewer than 2 data rows, a row of the wrong length or
        a field that is not a number (the row is named).
    """
    path = Path(path)
    lines = read_text(path, STORAGE_FORM).splitlines()
    header_end = None
    header = {}
    for i, line in enumerate(lines):
        s = line.strip()
        if s.lower() == "endheader":
            header_end = i
            break
        if "=" in s:
            k, _, v = s.partition("=")
            header[k.strip()] = v.strip()
    if header_end is None:
        raise file_error(path, "header", "a header closed by 'endheader'", "no 'endheader' line")
    body = [(i + 1, ln) for i, ln in enumerate(lines) if i > header_end and ln.strip()]
    if len(body) < 3:
        raise file_error(path, "data", "a label row and at least 2 data rows", f"{len(body)} row(s)")
    labels = [c.strip() for c in re.split(r"\t", body[0][1].strip())]
    if len(labels) == 1:
        labels = body[0][1].split()
    data = np.empty((len(body) - 1, len(labels)))
    for k, (line_no, ln) in enumerate(body[1:]):
        fields = ln.split()
        if len(fields) != len(labels):
            raise file_error(path, f"line {line_no}", f"{len(labels)} numbers (as labelled)",
                             f"{len(fields)} fields")
        try:
            data[k] = [float(x) for x in fields]
        except ValueError:
            bad = next(x for x in fields if not _is_number(x))
            raise file_error(path, f"line {line_no}", "numbers", f"{bad[:40]!r}") from None
    return header, labels, data


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def read_mot(path, *, coordinates=OPENSIM_COORDINATES, knee_sign="auto",
             in_degrees: bool | None = None, pelvis=("pelvis_tx", "pelvis_ty", "pelvis_tilt"),
             sidecar=True) -> GaitRecording:
    """Read the sagittal coordinates of an OpenSim ``.mot`` / ``.sto`` file.

    Parameters
    ----------
    path : str or Path
    coordinates : tuple of 6 str
        Coordinate names in ``JOINT_NAMES`` order.
    knee_sign : {"auto", 1, -1}
        Factor applied to both knee coordinates to get knee flexion +. ``"auto"``: -1 when the
        median knee angle over both legs is negative (gait2392 family), else +1.
    in_degrees : bool, optional
        Override the header's ``inDegrees``.
    pelvis : tuple of 3 str
        Pelvis translation x, y (m) and tilt (degrees, OpenSim sign: + = posterior) coordinates.
    sidecar : bool or path
        As in :func:`read_csv` (events, time normalisation, subject).

    Returns
    -------
    GaitRecording
    """
    path = Path(path)
    header, labels, data = read_storage(path)
    if in_degrees is None:
        deg = header.get("inDegrees", "yes").strip().lower() in ("yes", "true", "1")
    else:
        deg = bool(in_degrees)
    if len(coordinates) != 6:
        raise file_error(path, "coordinates", "6 names in JOINT_NAMES order", repr(coordinates))
    ti = _match_column(labels, "time")
    if ti is None:
        raise file_error(path, "columns", "a 'time' column", f"labels {labels[:8]}...")
    idx = [_match_column(labels, c) for c in coordinates]
    missing = [c for c, i in zip(coordinates, idx) if i is None]
    if missing:
        raise file_error(path, "columns", f"coordinates {list(coordinates)}", f"missing {missing}")
    t = check_time(data[:, ti], path, "time")
    scale = 1.0 if deg else 180.0 / math.pi
    raw = data[:, idx] * scale
    check_angle_units(raw, path, "deg" if deg else "rad")
    if knee_sign == "auto":
        med = float(np.nanmedian(raw[:, [1, 4]]))
        ks = -1.0 if med < 0 else 1.0
        ks_note = f"auto: median knee coordinate {med:.3g} deg -> sign {ks:+.0f}"
    elif knee_sign in (1, -1, 1.0, -1.0):
        ks = float(knee_sign)
        ks_note = f"given: {ks:+.0f}"
    else:
        raise file_error(path, "knee_sign", "'auto', +1 or -1", repr(knee_sign))
    signs = np.array([1.0, ks, 1.0, 1.0, ks, 1.0])
    angles = raw * signs
    pi = [_match_column(labels, c) if c else None for c in pelvis]
    px = data[:, pi[0]] if pi[0] is not None else None
    py = data[:, pi[1]] if pi[1] is not None else None
    tilt = data[:, pi[2]] * scale if pi[2] is not None else None
    sc = _load_sidecar(path, sidecar)
    events = _events_from_sidecar(sc, path) or {}
    meta = {
        "reader": "opensim",
        "file": str(path),
        "source": sc.get("source", str(path)),
        "conventions": {
            "coordinates": list(coordinates),
            "in_degrees": deg,
            "knee_sign": ks,
            "knee_sign_rule": ks_note,
            "angle_signs": signs.tolist(),
            "pelvis_coordinates": list(pelvis),
            "pelvis_tilt_sign_applied": 1.0 if tilt is not None else None,
            "events_from": "sidecar events_s" if events else "none",
        },
        "header": header,
        "time_is_normalized": bool(sc.get("time_is_normalized", False)),
        "sidecar": {k: v for k, v in sc.items() if k not in ("sanity_check",)},
    }
    return GaitRecording(t, angles, px, py, tilt, {k: v for k, v in events.items() if v.size},
                         meta, str(path))


# --------------------------------------------------------------------------------------------
# C3D
# --------------------------------------------------------------------------------------------

#: The expected form of a C3D file, for messages.
C3D_FORM = "a C3D file (a 512-byte header whose second byte is 0x50, parameter and data sections)"
_C3D_PROCESSORS = {84: "Intel", 85: "DEC", 86: "MIPS"}


def _c3d_sign_negative(b: bytes, processor: int) -> bool:
    """Sign of a 4-byte float in the file's processor format (Intel/DEC: little-endian words)."""
    return bool((b[0] if processor == 86 else (b[1] if processor == 85 else b[3])) & 0x80)


def _c3d_parameter_records(raw: bytes, pstart: int, pend: int, e: str, path) -> dict:
    """{(GROUP, NAME): (type, dims, data bytes)} of a C3D parameter section, every record checked
    to lie inside the section."""
    import struct

    groups, records = {}, []
    pos = pstart + 4
    while pos + 2 <= pend:
        n_chars, group_id = struct.unpack_from("bb", raw, pos)
        if n_chars == 0:
            break
        name = raw[pos + 2:pos + 2 + abs(n_chars)].decode("latin-1").upper()
        ptr = pos + 2 + abs(n_chars)
        if ptr + 2 > pend:
            raise file_error(path, "parameter section", "records inside the section",
                             f"a record at byte {pos} running past its end (byte {pend})")
        offset = struct.unpack_from(e + "h", raw, ptr)[0]
        end = ptr + 2
        if group_id < 0:
            groups[-group_id] = name
        else:  # a parameter: type, dimensions, data, description
            if end + 2 > pend:
                raise file_error(path, "parameter section", "records inside the section",
                                 f"a parameter at byte {pos} running past its end (byte {pend})")
            ptype, n_dims = struct.unpack_from("bb", raw, end)
            if ptype not in (-1, 1, 2, 4):
                raise file_error(path, "parameter section", "parameter types -1, 1, 2 or 4",
                                 f"type {ptype} at byte {end}")
            if not 0 <= n_dims <= 7:
                raise file_error(path, "parameter section", "parameters of 0-7 dimensions",
                                 f"{n_dims} dimensions at byte {end + 1}")
            dims = tuple(raw[end + 2:end + 2 + n_dims])
            size = abs(ptype) * int(np.prod(dims, dtype=np.int64))
            data = raw[end + 2 + n_dims:end + 2 + n_dims + size]
            records.append((group_id, name, ptype, dims, data))
            end += 2 + n_dims + size
        if end + 1 > pend:
            raise file_error(path, "parameter section", "records inside the section",
                             f"a record at byte {pos} running past its end (byte {pend})")
        n_desc = struct.unpack_from("b", raw, end)[0]
        end += 1 + n_desc
        if n_desc < 0 or end > pend:
            raise file_error(path, "parameter section", "records inside the section",
                             f"a record at byte {pos} with a description of {n_desc} bytes")
        if offset == 0:
            break
        nxt = ptr + offset
        if nxt != end:  # as ezc3d requires: each record ends where its pointer says
            raise file_error(path, "parameter section", f"the record at byte {pos} to end where its pointer "
                             f"says (byte {nxt})", f"a record ending at byte {end}")
        pos = nxt
    return {(groups.get(g, f"#{g}"), name): (t, d, data) for g, name, t, d, data in records}


def _check_c3d_required(params: dict, has_analogs: bool, e: str, path) -> None:
    """The parameters ezc3d needs to read the data (it crashes without some of them)."""
    import struct

    def count(group, name, types):
        rec = params.get((group, name))
        if rec is None:
            raise file_error(path, f"{group}:{name}", "the parameter (needed to read the data)", "none")
        ptype, dims, data = rec
        if ptype not in types:
            raise file_error(path, f"{group}:{name}", "a number" + ("" if len(types) == 1 else "s"),
                             f"parameter type {ptype}")
        return int(np.prod(dims, dtype=np.int64)), ptype, data

    for name in ("USED", "SCALE", "RATE"):
        if count("POINT", name, (1, 2, 4))[0] < 1:
            raise file_error(path, f"POINT:{name}", "at least one value", "none")
    if not has_analogs:
        return
    n, ptype, data = count("ANALOG", "USED", (1, 2))
    if n < 1:
        raise file_error(path, "ANALOG:USED", "one value", "none")
    used = data[0] if ptype == 1 else struct.unpack_from(e + "H", data, 0)[0]
    for name, need in (("SCALE", used), ("OFFSET", used), ("GEN_SCALE", 1), ("RATE", 1)):
        have = count("ANALOG", name, (1, 2, 4))[0]
        if have < need:
            raise file_error(path, f"ANALOG:{name}", f"at least {need} value(s) (ANALOG:USED = {used})",
                             f"{have}")


def check_c3d_layout(path) -> dict:
    """Check a C3D file's structure before ``ezc3d`` reads it; return what the header declares.

    ``ezc3d`` crashes the process (segmentation fault) on some truncated files and silently
    returns fewer frames on others, so the header, the parameter section (every group and
    parameter record must lie inside it) and the data section's length are checked here.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    dict
        ``n_points``, ``analog_per_frame``, ``first_frame``, ``last_frame``, ``processor``,
        ``float_data``, ``data_bytes_needed`` (None when the header's frame count is not used).

    Raises
    ------
    GaitDataError
        Not a C3D file, or truncated / inconsistent (the message gives the byte counts).
    """
    import struct

    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise file_error(path, "file", C3D_FORM, f"{type(exc).__name__}: {exc.strerror or exc}") from None
    size = len(raw)
    if size == 0:
        raise file_error(path, "file", C3D_FORM, "an empty file (0 bytes)")
    if size < 512 or raw[1] != 0x50:
        got = f"{size} bytes" if size < 512 else f"second byte 0x{raw[1]:02x}: not a C3D file"
        raise file_error(path, "header", C3D_FORM, got)
    pstart = (raw[0] - 1) * 512
    if raw[0] < 2 or size < pstart + 4:
        raise file_error(path, "header", C3D_FORM + " whose parameter section is inside the file",
                         f"parameter block {raw[0]} in a file of {size} bytes (truncated?)")
    n_blocks, processor = raw[pstart + 2], raw[pstart + 3]
    if processor not in _C3D_PROCESSORS:
        raise file_error(path, "parameter section", "processor type 84 (Intel), 85 (DEC) or 86 (MIPS)",
                         f"{processor}")
    pend = pstart + n_blocks * 512
    if n_blocks == 0 or size < pend:
        raise file_error(path, "parameter section", f"{n_blocks} block(s) of 512 bytes from byte {pstart}",
                         f"a file of {size} bytes: truncated")
    e = ">" if processor == 86 else "<"
    params = _c3d_parameter_records(raw, pstart, pend, e, path)
    h = struct.unpack_from(e + "BBHHHHH", raw, 0)
    _check_c3d_required(params, h[3] > 0, e, path)
    n_points, analog_per_frame, first, last = h[2], h[3], h[4], h[5]
    float_data = _c3d_sign_negative(raw[12:16], processor)
    data_block = struct.unpack_from(e + "H", raw, 16)[0]
    info = {"n_points": n_points, "analog_per_frame": analog_per_frame, "first_frame": first,
            "last_frame": last, "processor": _C3D_PROCESSORS[processor], "float_data": float_data,
            "data_bytes_needed": None}
    if last >= first and last < 65535:  # 65535: the frame count is kept elsewhere (long files)
        if data_block < 2:
            raise file_error(path, "header", "a data section after the header", f"data block {data_block}")
        frame_bytes = (4 if float_data else 2) * (4 * n_points + analog_per_frame)
        need = (data_block - 1) * 512 + (last - first + 1) * frame_bytes
        info["data_bytes_needed"] = need
        if size < need:
            raise file_error(path, "data", f"{last - first + 1} frames of {frame_bytes} bytes from byte "
                             f"{(data_block - 1) * 512} ({need} bytes in all, as the header declares)",
                             f"a file of {size} bytes: truncated")
    return info


def _param(c3d, group, name, default=None):
    try:
        return c3d["parameters"][group][name]["value"]
    except KeyError:
        return default


def open_c3d(path, *, force_platforms: bool = False):
    """``ezc3d.c3d`` of a file whose layout :func:`check_c3d_layout` accepted.

    Parameters
    ----------
    path : str or Path
    force_platforms : bool
        Let ezc3d compute the force platforms' forces (``c["data"]["platform"]``).

    Raises
    ------
    GaitDataError
        Not a readable C3D file, truncated, or ezc3d read fewer frames than the header declares.
    """
    try:
        import ezc3d
    except ImportError:  # pragma: no cover - ezc3d is a declared dependency
        raise file_error(path, "reader", "the ezc3d package installed", "ImportError") from None
    path = Path(path)
    if not path.exists():
        raise file_error(path, "file", "an existing C3D file", "no such file")
    layout = check_c3d_layout(path)
    try:
        c = ezc3d.c3d(str(path), extract_forceplat_data=force_platforms)
    except Exception as exc:  # ezc3d raises plain RuntimeError / OSError / ValueError
        raise file_error(path, "file", C3D_FORM, f"{type(exc).__name__}: {exc}") from None
    n_declared = layout["last_frame"] - layout["first_frame"] + 1
    n_read = int(np.asarray(c["data"]["points"]).shape[2]) if layout["n_points"] else n_declared
    if layout["data_bytes_needed"] is not None and n_read != n_declared:
        raise file_error(path, "data", f"{n_declared} frames (as the header declares)", f"{n_read} frames read")
    return c


def read_c3d(path, *, labels=PIG_ANGLE_LABELS, component: int = 0, signs=(1.0,) * 6,
             pelvis_markers=("LASI", "RASI", "LPSI", "RPSI"), vertical_axis: int = 2,
             forward_axis: int = 0) -> GaitRecording:
    """Read Plug-in Gait joint angles and gait events from a C3D file (through ``ezc3d``).

    Parameters
    ----------
    path : str or Path
    labels : tuple of 6 str
        Angle point labels in ``JOINT_NAMES`` order (a ``Subject:`` prefix in the file is allowed).
    component : int
        Which of the point's x/y/z holds the sagittal angle (0 for Plug-in Gait).
    signs : tuple of 6 float
        Factors turning the file angles into clinical angles (Plug-in Gait: all +1).
    pelvis_markers : tuple of str
        Markers averaged for the pelvis position (skipped if any is missing).
    vertical_axis, forward_axis : int
        Lab axes (0, 1, 2) of "up" and "forward" for the pelvis position.

    Returns
    -------
    GaitRecording
    """
    path = Path(path)
    c = open_c3d(path)
    rate = float(np.ravel(_param(c, "POINT", "RATE", [0.0]))[0] or c["header"]["points"]["frame_rate"])
    if not rate > 0:
        raise file_error(path, "POINT:RATE", "a positive frame rate (Hz)", repr(rate))
    names = list(_param(c, "POINT", "LABELS", []))
    pts = np.asarray(c["data"]["points"], dtype=float)  # (4, n_points, n_frames)

    def find(label):
        want = label.lower()
        for i, nm in enumerate(names):
            base = nm.strip().split(":")[-1].lower()
            if base == want:
                return i
        return None

    idx = [find(lb) for lb in labels]
    missing = [lb for lb, i in zip(labels, idx) if i is None]
    if missing:
        raise file_error(path, "POINT:LABELS", f"angle outputs {list(labels)}",
                         f"missing {missing} (file has {len(names)} points)")
    nf = pts.shape[2]
    first = int(c["header"]["points"]["first_frame"])
    t = check_time((first + np.arange(nf)) / rate, path, "frames")
    raw = np.column_stack([pts[component, i, :] for i in idx])
    # ezc3d gives NaN for invalid (residual < 0) samples already
    check_angle_units(raw, path, "deg")
    angles = raw * np.asarray(signs, dtype=float)

    px = py = None
    pm = [find(m) for m in pelvis_markers] if pelvis_markers else []
    units = list(_param(c, "POINT", "UNITS", ["mm"])) or ["mm"]
    lscale = _LENGTH_SCALE.get(str(units[0]).strip().lower(), 1e-3)
    if pm and all(i is not None for i in pm):
        xyz = np.mean([pts[:3, i, :] for i in pm], axis=0) * lscale
        px, py = xyz[forward_axis], xyz[vertical_axis]

    events = {k: [] for k in EVENT_KEYS}
    ctx = list(_param(c, "EVENT", "CONTEXTS", []))
    lab = list(_param(c, "EVENT", "LABELS", []))
    times = _param(c, "EVENT", "TIMES", None)
    ignored = []
    if times is not None and len(lab):
        tarr = np.asarray(times, dtype=float)
        if tarr.ndim == 1:
            tarr = tarr.reshape(2, -1)
        for k in range(min(len(lab), tarr.shape[1])):
            side = str(ctx[k]).strip().lower() if k < len(ctx) else ""
            kind = str(lab[k]).strip().lower()
            te = float(tarr[0, k] * 60.0 + tarr[1, k])
            s = "l" if side.startswith("l") else "r" if side.startswith("r") else None
            e = "hs" if "strike" in kind or "contact" in kind else "to" if "off" in kind else None
            if s is None or e is None:
                ignored.append(f"{ctx[k] if k < len(ctx) else '?'}/{lab[k]} at {te:.4f} s")
                continue
            events[f"{s}_{e}"].append(te)
    events = {k: np.asarray(v) for k, v in events.items() if v}
    meta = {
        "reader": "c3d",
        "file": str(path),
        "source": str(path),
        "conventions": {
            "labels": list(labels), "component": component, "angle_signs": list(map(float, signs)),
            "angle_unit_in_file": "deg", "pelvis_markers": list(pelvis_markers) if px is not None else None,
            "length_unit_in_file": str(units[0]), "vertical_axis": vertical_axis,
            "forward_axis": forward_axis, "events_from": "EVENT group" if events else "none",
        },
        "frame_rate_hz": rate,
        "first_frame": first,
        "force_platforms": int(np.ravel(_param(c, "FORCE_PLATFORM", "USED", [0]))[0]) if np.size(
            _param(c, "FORCE_PLATFORM", "USED", [0])) else 0,
        "ignored_events": ignored,
        "time_is_normalized": False,
        "sidecar": {},
    }
    return GaitRecording(t, angles, px, py, None, events, meta, str(path))


def read_recording(path, **options) -> GaitRecording:
    """Read any supported recording, by file suffix (``.csv``, ``.mot``, ``.sto``, ``.c3d``).

    ``options`` are passed to the reader (:func:`read_csv`, :func:`read_mot`, :func:`read_c3d`).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if not path.exists():
        raise file_error(path, "file", "an existing file", "no such file")
    readers = {".csv": read_csv, ".mot": read_mot, ".sto": read_mot, ".c3d": read_c3d}
    if suffix not in readers:
        raise file_error(path, "suffix", f"one of {sorted(readers)}", repr(suffix))
    return readers[suffix](path, **options)
