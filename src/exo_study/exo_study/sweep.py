"""Sweeps as one command (issue #12 item 3): ``exo-experiment --sweep FILE.yaml``.

A sweep file names the subjects, laws, trials and the **factors** to vary, and a design:

.. code-block:: yaml

    design: grid                 # grid (every combination) | random (seeded draws)
    subjects: [M01, P02]         # presets or subject files (each at its paper speed, or speeds:)
    speeds: [1.2]                # optional: normative-gait speeds, m/s
    controllers: [pd, pd_g, ct]  # default; also adaptive, sliding_mode
    law_settings:                # optional: the laws' own settings (config/controller.yaml's keys)
      adaptive_time_constant_cycles: 1.0
    trials: 20                   # Monte Carlo trials per subject and point
    cycles: 1                    # optional: gait cycles per trial (> 1: rows per trial and cycle)
    seed: 0                      # the initial offsets' seed
    noise_seed: 0                # the sensor noise's seed
    mismatch_seed: 0             # the controller's random model mismatch's seed
    factors:
      delay_periods: [0, 1, 2]
      position_noise_sd_rad: [0.0, 0.001]
      torque_bandwidth_hz: [.inf, 50, 20]
      armature: [none, quasi_direct_7]

With ``design: random``, ``samples: N`` and ``design_seed: S`` draw N points; each factor is then a
list (one level drawn uniformly) or ``{low: A, high: B}`` (uniform; whole numbers for
``delay_periods``; ``log: true`` for log-uniform). Factors (:data:`FACTORS`): ``delay_periods``,
``position_noise_sd_rad``, ``velocity_noise_sd_rad_s``, ``torque_bandwidth_hz`` (``.inf``: none),
``armature`` (a preset of ``config/actuators.yaml``, ``none``, or kg m^2 on every joint),
``control_rate_hz``, ``controller_mass_error``, ``controller_{mass,length,inertia}_scale`` (thigh,
shank and foot alike), ``controller_random_mismatch_percent`` (each trial its own factors, seeded
by ``mismatch_seed``), ``velocity_estimate_cutoff_hz`` (the law sees the rate estimated from the
angles; ``.inf``: the plain finite difference), ``torque_limit_nm`` (every joint; 0: none).

The whole file is checked before any simulation: a bad one gives one line naming the file, the
field, the expected form and what was found (:class:`SweepFileError`). Every point is one
:func:`exo_study.experiment.run_experiment` (all subjects, laws and trials in one compiled batch);
its rows (one per trial, the runner's columns plus ``point`` and ``factor_<name>``) are written as
soon as it completes, ``<out>/points/point_NNNN.parquet``, so a killed sweep keeps what it finished
and a rerun of the same file into the same folder resumes (``sweep.json`` holds the design). At the
end: ``results.parquet`` (the tidy table of every trial), ``summary.csv`` (per point, condition and
law) and the figures ``sweep_<factor>.png``: RMSE, torque RMS and the diverged fraction against
each factor's levels, one line per law, the band the Monte Carlo spread (+/- one SD across trials).

That is the serial path (:func:`run_sweep`, the reference). The command's default runs the same
sweep on Dask (:mod:`exo_study.sweep_dask`) in :class:`Chunk` s of a point's trials
(:func:`run_chunk`, written into ``<out>/chunks/``; :func:`chunk_plan` is what a resume still has
to compute); :func:`point_table` puts a point's chunks back in the serial order, so
:func:`finish_sweep` writes the same table from either.
"""

from __future__ import annotations

import enum
import hashlib
import itertools
import json
import math
import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

from exo_control.gains import Gains
from exo_control.laws import DISPLAY_NAMES, LAW_NAMES, LAW_SETTINGS, PAPER_LAWS, check_law_settings
from exo_dynamics import ExoModel, Subject
from exo_dynamics.errors import ExoError

from . import paper
from exo_sim.disturbances import Disturbances, drive_armature, drive_presets
from .experiment import Condition, ExperimentSpec, run_experiment
from exo_sim.fast import Engine
from exo_sim.mismatch import ModelMismatch
from exo_sim.simulate import SimSettings
from .trajectories import _one_line


class SweepFileError(ExoError, ValueError):
    """A sweep file that cannot be run: ``FILE: field: expected X, got Y``."""


class Design(enum.Enum):
    GRID = "grid"
    RANDOM = "random"


#: factor name -> (kind, what a level must be). Kinds: "int", "float", "armature".
FACTORS: dict[str, tuple[str, str]] = {
    "delay_periods": ("int", "whole numbers of control periods >= 0"),
    "position_noise_sd_rad": ("float", "standard deviations >= 0, rad"),
    "velocity_noise_sd_rad_s": ("float", "standard deviations >= 0, rad/s"),
    "torque_bandwidth_hz": ("float", "cutoffs > 0 Hz (.inf: none)"),
    "armature": ("armature", "a preset of config/actuators.yaml, none, or kg m^2 >= 0"),
    "control_rate_hz": ("float", "rates in 100..2000 Hz whose period divides 0.01 s"),
    "controller_mass_error": ("float", "relative errors > -1"),
    "controller_mass_scale": ("float", "factors > 0 (thigh, shank and foot alike)"),
    "controller_length_scale": ("float", "factors > 0 (thigh, shank and foot alike)"),
    "controller_inertia_scale": ("float", "factors > 0 (thigh, shank and foot alike)"),
    "controller_random_mismatch_percent": ("float", "percentages >= 0 and < 100 (each trial its own factors)"),
    "velocity_estimate_cutoff_hz": ("float", "cutoffs > 0 Hz of the rate estimated from the angles "
                                    "(.inf: the plain finite difference)"),
    "torque_limit_nm": ("float", "limits >= 0 N m on every joint (0: none)"),
}
TOP_KEYS = {"design", "samples", "design_seed", "subjects", "speeds", "controllers", "trials", "seed",
            "noise_seed", "mismatch_seed", "factors", "engine", "law_settings", "cycles"}


@dataclass(frozen=True)
class Point:
    """One design point: a level of every factor (name -> value), and its index."""

    index: int
    levels: tuple[tuple[str, Any], ...]

    def get(self, name: str, default=None):
        return dict(self.levels).get(name, default)


@dataclass(frozen=True)
class SweepSpec:
    """A checked sweep file (:func:`load_sweep`)."""

    path: str
    design: Design
    subjects: tuple[str, ...]
    speeds: tuple[float, ...] | None
    controllers: tuple[str, ...]
    trials: int
    seed: int
    noise_seed: int
    factors: dict
    points: tuple[Point, ...]
    engine: Engine = Engine.COMPILED
    text: str = field(default="", repr=False)
    mismatch_seed: int = 0
    #: Every other input file the results depend on, (path, sha256 of its content): the subject
    #: files (a preset's too), the exoskeleton masses, the actuator presets a level names.
    inputs: tuple[tuple[str, str], ...] = ()
    #: the laws' own settings (:data:`exo_control.laws.LAW_SETTINGS`), the file's ``law_settings``
    law_settings: dict = field(default_factory=dict)
    #: gait cycles per trial (the file's ``cycles``, default 1): > 1 gives one row per trial and
    #: cycle (:attr:`exo_study.experiment.ExperimentSpec.cycles`)
    cycles: int = 1

    @property
    def digest(self) -> str:
        """Hash of the content of every input (the sweep file and :attr:`inputs`): a resume only
        continues the same sweep on the same inputs."""
        h = hashlib.sha256(self.text.encode())
        for path, sha in self.inputs:
            h.update(f"\0{path}\0{sha}".encode())
        return h.hexdigest()[:16]


def _file_sha(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def sweep_inputs(subjects, factors: dict) -> tuple[tuple[str, str], ...]:
    """(path, content hash) of every file a sweep's results depend on besides the sweep file."""
    from exo_dynamics.config import config_path
    from exo_dynamics.subject import PRESETS

    paths = [config_path("subjects", f"{s}.yaml") if s in PRESETS else Path(s) for s in subjects]
    paths.append(config_path("exoskeleton.yaml"))
    levels = factors.get("armature")
    levels = levels if isinstance(levels, list) else []
    if any(isinstance(v, str) and v != "none" for v in levels):
        paths.append(config_path("actuators.yaml"))
    out = []
    for p in dict.fromkeys(Path(p).resolve() for p in paths):
        try:
            out.append((str(p), _file_sha(p)))
        except OSError as exc:
            raise SweepFileError(f"{p}: expected a readable input of the sweep, got {exc.strerror or exc}") from None
    return tuple(out)


def _err(path, fld: str, expected: str, got) -> SweepFileError:
    return SweepFileError(f"{path}: {fld}: expected {expected}, got {got!r}")


def _number(path, fld, v, kind: str, expected: str = "a number"):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise _err(path, fld, expected, v)
    if kind == "int":
        if float(v) != int(v):
            raise _err(path, fld, "a whole number", v)
        return int(v)
    return float(v)


def _check_level(path, name: str, fld: str, v):
    """A level of factor ``name``, normalised, or SweepFileError (checked by the real constructors)."""
    kind, expected = FACTORS[name]
    if kind == "armature":
        if v is None or (isinstance(v, str) and v.lower() == "none"):
            return "none"
        if isinstance(v, str):
            if v not in drive_presets():
                raise _err(path, fld, f"{expected} ({', '.join(sorted(drive_presets()))})", v)
            return v
        x = _number(path, fld, v, "float", expected)
        if not (math.isfinite(x) and x >= 0):
            raise _err(path, fld, expected, v)
        return x
    x = _number(path, fld, v, kind, expected)
    try:
        _apply(Point(0, ((name, x),)), _Base())
    except ExoError:
        raise _err(path, fld, expected, v) from None
    if name == "control_rate_hz":
        if not 100 <= x <= 2000:
            raise _err(path, fld, expected, v)
    return x


@dataclass(frozen=True)
class _Base:
    """What every point shares: the sensor noise's seed and the gains (None: config/controller.yaml).
    A point's factors change the rest from no disturbance, 1 kHz and the exact model."""

    noise_seed: int = 0
    gains: Gains | None = None
    mismatch_seed: int = 0


def _armature(level) -> tuple[float, ...]:
    if level in (None, "none"):
        return (0.0,) * 6
    if isinstance(level, str):
        return drive_armature(level)
    return (float(level),) * 6


def _apply(point: Point, base: _Base) -> tuple[Disturbances, SimSettings, ModelMismatch, Gains]:
    """The runner's settings of a point (raises ExoError on a bad level)."""
    g = base.gains or Gains.default()
    limit = point.get("torque_limit_nm")
    gains = g if limit is None else Gains(g.kp, g.kd, [float(limit)] * 6, source=f"{g.source} + sweep")
    dist = Disturbances(point.get("delay_periods", 0), point.get("position_noise_sd_rad", 0.0),
                        point.get("velocity_noise_sd_rad_s", 0.0), base.noise_seed,
                        point.get("torque_bandwidth_hz", math.inf), _armature(point.get("armature")))
    cutoff = point.get("velocity_estimate_cutoff_hz")
    if cutoff is not None:
        dist = replace(dist, velocity_estimate=True, velocity_estimate_cutoff_hz=float(cutoff))
    mode = SimSettings("sampled", float(point.get("control_rate_hz", 1000.0)))
    scales = [(float(point.get(f"controller_{q}_scale", 1.0)),) * 3 for q in ("mass", "length", "inertia")]
    mismatch = ModelMismatch(point.get("controller_mass_error", 0.0), True, *scales,
                             point.get("controller_random_mismatch_percent", 0.0), base.mismatch_seed)
    return dist, mode, mismatch, gains


def _int(path, fld, v, lo: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise _err(path, fld, f"an integer >= {lo}", v)
    return v


def load_sweep(path: str | Path) -> SweepSpec:
    """Read and check a sweep file completely (every level through the runner's own checks)."""
    from exo_dynamics.errors import ConfigFileError
    from exo_dynamics.yamlio import parse_yaml

    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise SweepFileError(f"{path}: expected a readable sweep file, got {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise SweepFileError(f"{path}: expected a UTF-8 sweep file, got a byte it cannot decode at offset "
                             f"{exc.start}") from None
    try:
        data = parse_yaml(text, str(path))
    except ConfigFileError as exc:
        raise SweepFileError(str(exc)) from None
    if not isinstance(data, dict):
        raise _err(path, "(top level)", "a mapping of design, subjects, controllers, trials, factors", data)
    unknown = sorted(set(data) - TOP_KEYS)
    if unknown:
        raise _err(path, unknown[0], f"one of the keys {sorted(TOP_KEYS)}", unknown[0])
    try:
        design = Design(data.get("design", "grid"))
    except ValueError:
        raise _err(path, "design", "grid or random", data.get("design")) from None
    subjects = data.get("subjects", ["M01"])
    if isinstance(subjects, str):
        subjects = [subjects]
    if not isinstance(subjects, list) or not subjects or not all(isinstance(s, str) for s in subjects):
        raise _err(path, "subjects", "a list of presets or subject files", subjects)
    for i, s in enumerate(subjects):
        try:
            Subject.load(s)
        except ExoError as exc:
            raise _err(path, f"subjects[{i}]", "a preset (M01 M02 P01 P02 P03) or a subject file",
                       f"{s} ({_one_line(exc)})") from None
    speeds = data.get("speeds")
    if speeds is not None:
        if (not isinstance(speeds, list) or not speeds
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and 0.1 <= v <= 3 for v in speeds)):
            raise _err(path, "speeds", "a list of walking speeds in 0.1..3 m/s", speeds)
        speeds = tuple(float(v) for v in speeds)
    controllers = data.get("controllers", list(PAPER_LAWS))
    if (not isinstance(controllers, list) or not controllers
            or not all(c in LAW_NAMES for c in controllers)):
        raise _err(path, "controllers", f"a list of {list(LAW_NAMES)}", controllers)
    trials = _int(path, "trials", data.get("trials", 20), 1)
    cycles = _int(path, "cycles", data.get("cycles", 1), 1)
    seed = _int(path, "seed", data.get("seed", 0), 0)
    noise_seed = _int(path, "noise_seed", data.get("noise_seed", 0), 0)
    mismatch_seed = _int(path, "mismatch_seed", data.get("mismatch_seed", 0), 0)
    try:
        engine = Engine.parse(data.get("engine", "compiled"))
    except ExoError:
        raise _err(path, "engine", "compiled or numpy", data.get("engine")) from None
    law_settings = data.get("law_settings", {})
    if not isinstance(law_settings, dict):
        raise _err(path, "law_settings", f"a mapping of some of {sorted(LAW_SETTINGS)} to values", law_settings)
    try:
        law_settings = check_law_settings(law_settings, "law_settings")
    except ExoError as exc:
        raise SweepFileError(f"{path}: {exc}") from None
    factors = data.get("factors")
    if not isinstance(factors, dict) or not factors:
        raise _err(path, "factors", f"a mapping of one or more of {sorted(FACTORS)} to their levels", factors)
    checked: dict[str, Any] = {}
    for name, levels in factors.items():
        if name not in FACTORS:
            raise _err(path, f"factors.{name}", f"a factor name, one of {sorted(FACTORS)}", name)
        if design is Design.GRID or isinstance(levels, list):
            if not isinstance(levels, list) or not levels:
                raise _err(path, f"factors.{name}", f"a list of levels ({FACTORS[name][1]})", levels)
            checked[name] = [_check_level(path, name, f"factors.{name}[{i}]", v) for i, v in enumerate(levels)]
        else:
            if not isinstance(levels, dict) or set(levels) - {"low", "high", "log"} or not {"low", "high"} <= set(levels):
                raise _err(path, f"factors.{name}", "a list of levels or {low: A, high: B[, log: true]}", levels)
            if FACTORS[name][0] == "armature" and not isinstance(levels["low"], (int, float)):
                raise _err(path, f"factors.{name}.low", "kg m^2 >= 0 (a range of presets is a list)", levels["low"])
            lo = _check_level(path, name, f"factors.{name}.low", levels["low"])
            hi = _check_level(path, name, f"factors.{name}.high", levels["high"])
            log = levels.get("log", False)
            if not isinstance(log, bool) or not hi >= lo or not math.isfinite(hi) or (log and lo <= 0):
                raise _err(path, f"factors.{name}", "finite low <= high (> 0 with log: true)", levels)
            checked[name] = {"low": lo, "high": hi, "log": log}
    if design is Design.GRID:
        if "samples" in data or "design_seed" in data:
            raise _err(path, "samples", "no samples / design_seed with design: grid (every combination)",
                       data.get("samples", data.get("design_seed")))
        names = list(checked)
        combos = itertools.product(*(checked[n] for n in names))
        points = tuple(Point(i, tuple(zip(names, c))) for i, c in enumerate(combos))
    else:
        samples = _int(path, "samples", data.get("samples"), 1) if "samples" in data else None
        if samples is None:
            raise _err(path, "samples", "the number of random points (design: random)", None)
        rng = np.random.default_rng(_int(path, "design_seed", data.get("design_seed", 0), 0))
        points = []
        for i in range(samples):
            lv = []
            for name, spec in checked.items():
                if isinstance(spec, list):
                    lv.append((name, spec[int(rng.integers(len(spec)))]))
                    continue
                lo, hi = spec["low"], spec["high"]
                u = rng.uniform()
                x = math.exp(math.log(lo) + u * (math.log(hi) - math.log(lo))) if spec["log"] else lo + u * (hi - lo)
                if FACTORS[name][0] == "int":
                    x = int(min(hi, math.floor(x + 0.5)))
                lv.append((name, x))
            points.append(Point(i, tuple(lv)))
        points = tuple(points)
    spec = SweepSpec(str(path), design, tuple(subjects), speeds, tuple(controllers), trials, seed,
                     noise_seed, checked, points, engine, text=text, mismatch_seed=mismatch_seed,
                     inputs=sweep_inputs(subjects, checked), law_settings=law_settings, cycles=cycles)
    for p in spec.points:  # every point through the runner's own checks, before any simulation
        try:
            point_spec(spec, p)
        except ExoError as exc:
            raise SweepFileError(f"{path}: point {p.index} {dict(p.levels)}: {str(exc)}") from None
    return spec


def _conditions(spec: SweepSpec) -> tuple[Condition, ...]:
    from exo_gait_player.default import default_reference

    conds = []
    for s in spec.subjects:
        subj = Subject.load(s)
        speeds = spec.speeds or tuple(paper.paper_speed(subj.name)) or (1.2,)
        for v in speeds:
            conds.append(Condition(f"{subj.name} ({v:g} m/s)", ExoModel.from_subject(subj),
                                   default_reference(v, extrapolate=True), speed_m_s=v,
                                   trajectory=f"normative@{v:g}"))
    return tuple(conds)


_COND_CACHE: dict = {}


def point_spec(spec: SweepSpec, point: Point) -> ExperimentSpec:
    """The :class:`ExperimentSpec` of one design point."""
    key = (spec.path, spec.subjects, spec.speeds)
    if key not in _COND_CACHE:
        _COND_CACHE.clear()
        _COND_CACHE[key] = _conditions(spec)
    dist, mode, mismatch, gains = _apply(point, _Base(spec.noise_seed, mismatch_seed=spec.mismatch_seed))
    return ExperimentSpec(conditions=_COND_CACHE[key], controllers=spec.controllers, trials=spec.trials,
                          seed=spec.seed, modes=(mode,), gains=gains, disturbances=dist,
                          model_mismatch=mismatch, engine=spec.engine, law_settings=spec.law_settings,
                          cycles=spec.cycles)


def _level_label(v) -> str:
    if isinstance(v, float) and math.isinf(v):
        return "none"
    return f"{v:g}" if isinstance(v, (int, float)) else str(v)


def point_rows(spec: SweepSpec, point: Point, result) -> list[dict]:
    """The tidy rows of one point: the runner's columns, ``point`` and ``factor_<name>``."""
    extra = {"point": point.index}
    for name, v in point.levels:
        if FACTORS[name][0] == "armature":
            v = _level_label(v)     # one type for the column: "none", a preset name, or "0.05"
        elif isinstance(v, float) and math.isinf(v):
            v = None                # no bandwidth limit
        extra[f"factor_{name}"] = v
    rows = []
    for r in result.rows:
        d = dict(extra)
        d.update(r.to_dict())
        rows.append(d)
    return rows


def _table(rows: list[dict]):
    """A pyarrow Table with stable column types (an all-None column is float64)."""
    import pyarrow as pa

    cols = list(rows[0])
    arrays, fields = [], []
    for c in cols:
        vals = [r.get(c) for r in rows]
        present = [v for v in vals if v is not None]
        if not present or any(isinstance(v, float) for v in present):
            typ = pa.float64()
        elif all(isinstance(v, bool) for v in present):
            typ = pa.bool_()
        elif all(isinstance(v, int) and not isinstance(v, bool) for v in present):
            typ = pa.int64()
        else:
            typ = pa.string()
            vals = [None if v is None else str(v) for v in vals]
        arrays.append(pa.array(vals, type=typ))
        fields.append(pa.field(c, typ))
    return pa.Table.from_arrays(arrays, schema=pa.schema(fields))


@dataclass(frozen=True, order=True)
class Chunk:
    """One task of a sweep: trials ``start`` .. ``stop - 1`` of every condition and law of a point.

    Its rows are the whole point's rows of those trials (:func:`exo_study.experiment.run_experiment`
    with ``trials=``: offsets and sensor noise are seeded per (condition, trial)), so a point's
    chunks, put back in the runner's row order (:func:`point_table`), are the point.
    """

    point: int
    start: int
    stop: int

    @property
    def trials(self) -> range:
        return range(self.start, self.stop)

    @property
    def file_name(self) -> str:
        """``point_NNNN_trials_SSSSS-EEEEE.parquet`` (trials [S, E))."""
        return f"point_{self.point:04d}_trials_{self.start:05d}-{self.stop:05d}.parquet"

    @classmethod
    def from_file_name(cls, name: str) -> "Chunk | None":
        m = _CHUNK_FILE.fullmatch(name)
        return None if m is None else cls(int(m[1]), int(m[2]), int(m[3]))

    @property
    def label(self) -> str:
        return f"point {self.point} trials {self.start}-{self.stop - 1}"


_CHUNK_FILE = re.compile(r"point_(\d{4})_trials_(\d{5})-(\d{5})\.parquet")
#: Where the serial path writes whole points and the chunked path writes chunks, below ``--out``.
POINTS_DIR, CHUNKS_DIR = "points", "chunks"


@dataclass(frozen=True)
class SweepRun:
    """What a sweep did: counts (points, and chunks for the chunked path) and the files written.

    Attributes
    ----------
    points : int
        Points of the design.
    resumed, ran : int
        Points already complete in ``--out`` / points this run completed (a point whose chunks
        were partly there counts as ran).
    rows : int
        Rows of ``results.parquet`` (one per trial, condition and law).
    files : list of Path
        ``results.parquet``, ``summary.csv``, then the figures.
    chunks_resumed, chunks_ran : int
        Chunks found in ``--out`` / computed by this run (0 on the serial path).
    """

    points: int
    resumed: int
    ran: int
    rows: int
    files: list
    chunks_resumed: int = 0
    chunks_ran: int = 0


def write_table_atomic(table, path: Path) -> Path:
    """Write a Parquet file that appears whole or not at all (a temporary file, then a rename)."""
    import pyarrow.parquet as pq

    tmp = path.with_name(path.name + ".tmp")
    pq.write_table(table, tmp)
    tmp.replace(path)
    return path


def prepare_out(spec: SweepSpec, out: Path) -> Path:
    """``out`` made ready for ``spec``: new, or holding this very sweep (to resume); writes
    ``sweep.json``. Another sweep's folder raises :class:`SweepFileError`."""
    out = Path(out)
    (out / POINTS_DIR).mkdir(parents=True, exist_ok=True)
    meta = out / "sweep.json"
    if meta.exists():
        try:
            old = json.loads(meta.read_text())
        except (OSError, ValueError):
            old = {}
        if old.get("digest") != spec.digest:
            before = old.get("inputs") or {}
            changed = [p for p, sha in spec.inputs if p in before and before[p] != sha]
            if changed:
                raise SweepFileError(f"{spec.path}: --out: expected the inputs of the results in {str(out)!r} "
                                     f"(to resume), got {changed[0]} changed since they were computed; "
                                     f"use a new --out (or remove the old results)")
            raise SweepFileError(f"{spec.path}: --out: expected a new folder or one holding this very sweep "
                                 f"on the same inputs (to resume), got {str(out)!r} with another sweep's "
                                 f"results ({old.get('file', '?')})")
    meta.write_text(json.dumps({"file": spec.path, "digest": spec.digest, "inputs": dict(spec.inputs),
                                "design": spec.design.value,
                                "points": [dict(p.levels) for p in spec.points]}, default=str, indent=1))
    return out


def run_sweep(spec: SweepSpec, out: Path, figures: bool = True,
              progress: Callable[[float], None] | None = None,
              log: Callable[[str], None] | None = None) -> SweepRun:
    """The serial path (the reference): every point not yet in ``out`` (resume), one after
    another in this process, each written as it completes (``points/point_NNNN.parquet``), then
    the table, the summary and the figures (:func:`finish_sweep`)."""
    out = prepare_out(spec, out)
    pending = chunk_plan(spec, out, spec.trials)  # a point whose chunks are all there is done too
    done = ran = 0
    for k, p in enumerate(spec.points):
        path = out / POINTS_DIR / f"point_{p.index:04d}.parquet"
        if not pending[p.index]:
            done += 1
        else:
            result = run_experiment(point_spec(spec, p))
            write_table_atomic(_table(point_rows(spec, p, result)), path)
            ran += 1
            if log:
                log(f"point {p.index + 1}/{len(spec.points)} {dict(p.levels)}: {len(result.rows)} trials in "
                    f"{result.wall_time_s:.1f} s")
        if progress:
            progress((k + 1) / len(spec.points))
    rows, files = finish_sweep(spec, out, figures)
    return SweepRun(len(spec.points), done, ran, rows, files)


def existing_chunks(spec: SweepSpec, out: Path) -> dict[int, list[Chunk]]:
    """Point index -> the chunk files in ``out/chunks`` (sorted by trial), checked: within the
    point's trials and not overlapping (:class:`SweepFileError` otherwise)."""
    found: dict[int, list[Chunk]] = {p.index: [] for p in spec.points}
    folder = Path(out) / CHUNKS_DIR
    for f in sorted(folder.glob("*.parquet")) if folder.is_dir() else ():
        c = Chunk.from_file_name(f.name)
        if c is None or c.point not in found or not 0 <= c.start < c.stop <= spec.trials:
            raise SweepFileError(f"{spec.path}: --out: expected chunk files point_NNNN_trials_S-E.parquet of "
                                 f"this sweep's {len(spec.points)} points and {spec.trials} trials in {folder}, "
                                 f"got {f.name!r}")
        found[c.point].append(c)
    for chunks in found.values():
        chunks.sort()
        for a, b in zip(chunks, chunks[1:]):
            if b.start < a.stop:
                raise SweepFileError(f"{spec.path}: --out: expected chunks of disjoint trials, got "
                                     f"{a.file_name} and {b.file_name} in {folder}")
    return found


def chunk_plan(spec: SweepSpec, out: Path, chunk_trials: int) -> dict[int, list[Chunk]]:
    """Point index -> the chunks still to compute: none for a point whose file exists
    (``points/``), else the trials no chunk file covers, cut into chunks of at most
    ``chunk_trials`` trials (so a resume with another chunk size computes only what is missing)."""
    if isinstance(chunk_trials, bool) or not isinstance(chunk_trials, int) or chunk_trials < 1:
        raise SweepFileError(f"--chunk-trials: expected an integer >= 1, got {chunk_trials!r}")
    have = existing_chunks(spec, out)
    plan: dict[int, list[Chunk]] = {}
    for p in spec.points:
        plan[p.index] = []
        if (Path(out) / POINTS_DIR / f"point_{p.index:04d}.parquet").exists():
            continue
        edges = [(0, 0)] + [(c.start, c.stop) for c in have[p.index]] + [(spec.trials, spec.trials)]
        for (_, gap_lo), (gap_hi, _) in zip(edges, edges[1:]):
            plan[p.index] += [Chunk(p.index, a, min(a + chunk_trials, gap_hi))
                              for a in range(gap_lo, gap_hi, chunk_trials)]
    return plan


def run_chunk(spec: SweepSpec, chunk: Chunk):
    """The rows of one chunk as a pyarrow Table (the point's columns, trials ``chunk.trials``)."""
    point = spec.points[chunk.point]
    result = run_experiment(point_spec(spec, point), trials=chunk.trials)
    return _table(point_rows(spec, point, result))


def point_table(spec: SweepSpec, out: Path, point: Point):
    """One point's rows in the serial runner's order: its ``points/`` file, or its chunks put
    back in that order (law, condition, trial: :func:`exo_study.experiment.run_experiment`)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    whole = Path(out) / POINTS_DIR / f"point_{point.index:04d}.parquet"
    if whole.exists():
        return pq.read_table(whole)
    chunks = existing_chunks(spec, out)[point.index]
    covered = sum(c.stop - c.start for c in chunks)
    if covered != spec.trials:
        raise SweepFileError(f"{spec.path}: --out: expected every trial of point {point.index} in "
                             f"{Path(out) / CHUNKS_DIR}, got {covered} of {spec.trials}")
    table = pa.concat_tables([pq.read_table(Path(out) / CHUNKS_DIR / c.file_name) for c in chunks],
                             promote_options="permissive")
    cols = table.select(["controller", "condition", "trial"]).to_pydict()
    law_rank = {law: i for i, law in enumerate(spec.controllers)}
    cond_rank = {c: i for i, c in enumerate(dict.fromkeys(cols["condition"]))}
    order = np.lexsort((np.asarray(cols["trial"]), [cond_rank[c] for c in cols["condition"]],
                        [law_rank[c] for c in cols["controller"]]))
    return table.take(pa.array(order))


def finish_sweep(spec: SweepSpec, out: Path, figures: bool = True) -> tuple[int, list[Path]]:
    """``results.parquet`` (every point in design order), ``summary.csv`` and the figures from
    what ``out`` holds; returns (rows, files)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.concat_tables([point_table(spec, out, p) for p in spec.points], promote_options="permissive")
    pq.write_table(table, out / "results.parquet")
    summary = summarize_table(table, spec)
    _write_summary_csv(summary, out / "summary.csv")
    files = [out / "results.parquet", out / "summary.csv"]
    if figures:
        files += figures_by_factor(summary, spec, out)
    return table.num_rows, files


def summarize_table(table, spec: SweepSpec) -> list[dict]:
    """Per (point, condition, law and, with ``cycles`` > 1, cycle): completed / diverged trials,
    mean and SD of RMSE and torque RMS."""
    cols = table.to_pydict()
    cycle = cols.get("cycle") if spec.cycles > 1 else None
    groups: dict[tuple, list[int]] = {}
    for i in range(table.num_rows):
        groups.setdefault((cols["point"][i], cols["condition"][i], cols["controller"][i],
                           None if cycle is None else cycle[i]), []).append(i)
    out = []
    for (pt, cond, law, cyc), idx in groups.items():
        rm = np.array([cols["rmse_deg"][i] for i in idx if cols["rmse_deg"][i] is not None], dtype=float)
        tq = np.array([cols["torque_rms_nm"][i] for i in idx if cols["torque_rms_nm"][i] is not None], dtype=float)
        row = {"point": pt, "condition": cond, "controller": law, "trials": len(idx),
               "diverged": int(sum(bool(cols["diverged"][i]) for i in idx))}
        if cycle is not None:
            row["cycle"] = cyc
        for name in spec.factors:
            row[f"factor_{name}"] = cols[f"factor_{name}"][idx[0]]
        row.update(rmse_deg=float(rm.mean()) if rm.size else None,
                   rmse_sd_deg=float(rm.std(ddof=1)) if rm.size > 1 else None,
                   torque_rms_nm=float(tq.mean()) if tq.size else None,
                   torque_rms_sd_nm=float(tq.std(ddof=1)) if tq.size > 1 else None)
        out.append(row)
    return out


def _write_summary_csv(summary: list[dict], path: Path) -> None:
    import csv

    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(summary[0]))
        w.writeheader()
        for r in summary:
            w.writerow({k: ("" if v is None else v) for k, v in r.items()})


def figures_by_factor(summary: list[dict], spec: SweepSpec, out: Path) -> list[Path]:
    """``sweep_<factor>.png`` for every factor with more than one level: RMSE, torque RMS and the
    diverged fraction against the level (every other factor pooled), one line per law, the band
    +/- one SD across the Monte Carlo trials (pooled over the points at that level)."""
    from .report import COLOURS, _plt

    plt = _plt()
    files = []
    if spec.cycles > 1:  # multi-cycle trials: the figures show the last cycle (summary.csv has every one)
        summary = [r for r in summary if r.get("cycle") == spec.cycles - 1]
    laws = [l for l in LAW_NAMES if l in spec.controllers]
    for name in spec.factors:
        key = f"factor_{name}"
        raw = [r[key] for r in summary]
        levels = list(dict.fromkeys(raw))
        if len(levels) < 2:
            continue
        numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in levels)
        random_numeric = spec.design is Design.RANDOM and numeric
        if not random_numeric and numeric or None in levels:
            finite = sorted(v for v in levels if v is not None)
            # no bandwidth limit (None) is the widest: first, then decreasing cutoffs
            levels = ([None] + finite[::-1]) if name == "torque_bandwidth_hz" else finite + [None] * (None in levels)
        fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
        for law in laws:
            rows = [r for r in summary if r["controller"] == law]
            xs, m_r, s_r, m_t, s_t, div = [], [], [], [], [], []
            for lv in (sorted(set(r[key] for r in rows)) if random_numeric else levels):
                at = [r for r in rows if r[key] == lv]
                ok = [r for r in at if r["rmse_deg"] is not None]
                xs.append(lv)
                m_r.append(np.mean([r["rmse_deg"] for r in ok]) if ok else np.nan)
                s_r.append(np.sqrt(np.mean([(r["rmse_sd_deg"] or 0.0) ** 2 for r in ok])) if ok else np.nan)
                m_t.append(np.mean([r["torque_rms_nm"] for r in ok]) if ok else np.nan)
                s_t.append(np.sqrt(np.mean([(r["torque_rms_sd_nm"] or 0.0) ** 2 for r in ok])) if ok else np.nan)
                div.append(sum(r["diverged"] for r in at) / max(1, sum(r["trials"] for r in at)))
            x = np.array(xs, dtype=float) if random_numeric else np.arange(len(xs))
            c = COLOURS.get(law)
            style = dict(color=c, marker="o", ms=4, label=DISPLAY_NAMES[law])
            if random_numeric:
                style["ls"] = "none"
            for ax, m, s in ((axes[0], m_r, s_r), (axes[1], m_t, s_t)):
                m, s = np.array(m), np.array(s)
                if random_numeric:
                    ax.errorbar(x, m, yerr=s, capsize=2, **style)
                else:
                    ax.plot(x, m, **style)
                    ax.fill_between(x, m - s, m + s, color=c, alpha=0.15, lw=0)
            axes[2].plot(x, div, **style)
        for ax, yl in zip(axes, ("RMSE (deg)", "torque RMS (N m)", "diverged fraction")):
            ax.set_ylabel(yl)
            ax.set_xlabel(name)
            ax.grid(alpha=0.3)
            if not random_numeric:
                ax.set_xticks(np.arange(len(levels)), [_level_label(v) if v is not None else "none" for v in levels])
        axes[2].set_ylim(-0.05, 1.05)
        axes[0].legend(fontsize=8)
        fig.suptitle(f"{Path(spec.path).name}: against {name} (other factors pooled; band: +/- 1 SD "
                     f"across {spec.trials} trials)", fontsize=10)
        fig.tight_layout()
        path = out / f"sweep_{name}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        files.append(path)
    return files
