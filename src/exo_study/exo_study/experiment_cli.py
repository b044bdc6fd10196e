"""``exo-experiment``: run the paper's simulation study (or any grid of it) offline.

With no arguments it reproduces the study on the embedded normative trajectory: the paper's
seven subject-speed conditions (M01 at 0.4, 0.8, 1.2 m/s; M02 0.7; P01 1.45; P02 1.40; P03 1.30),
PD, PD + G and CT, 100 Monte Carlo trials each, in two modes (sampled torque at 1 kHz, and
continuous evaluation inside the integrator), and writes into ``--out`` (default
``out/experiment``): ``results.csv`` / ``results.json`` (one row per trial), ``summary.json``,
``table6.md``, ``table7.md``, ``report.md`` (the tables beside the paper's, and the differences
explained) and the figures (PNG).

Examples::

    exo-experiment                                   # the default study
    exo-experiment --subject M01 --speed 1.2 --trials 20 --json
    exo-experiment --trajectory ref.json --subject P02 --controller ct pd
    exo-experiment --trajectory walk.csv --subject my_subject.yaml --hold continuous
    exo-experiment --control-rate 100 --controller pd   # PD at 100 Hz (diverged trials are counted)
    exo-experiment --initial-offset-deg 5 -5 2 0 0 0 --trials 1
    exo-experiment --reference hold --metrics-from 0.3 --subject M01 --speed 1.2
    exo-experiment --pd-g-gravity-sign -1 --controller pd pd_g   # audit of the paper's PD+G only
    exo-experiment --audit --trials 20 --out out/fidelity --trajectory normative walk.csv

Readings of the protocol (each recorded in every result): ``--reference`` is what the
controller sees (exact: the analytic reference; hermite: the 100 Hz stream interpolated, as the
node graph's controller; hold: q_d, qd_d, qdd_d sampled and held; fd: q_d sampled, derivatives by
finite differences), at ``--reference-rate``; the metrics' error is always against the exact
reference. ``--metrics-from`` starts RMSE, max error, SSE and torque RMS at X seconds (0.3) or X
percent of the cycle (10%). ``--pd-g-gravity-sign -1`` subtracts PD+G's gravity term (a test of
the paper's PD+G result, never a law to use). ``--audit`` runs the fidelity study of these
readings (docs/fidelity.md).

Every size-like option has a documented range (docs/input_ranges.md; the same for every command
of the stack), and a run whose memory estimate exceeds what this machine has available is refused
before it starts, with the estimate.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from exo_control.desired import ReferenceMode
from exo_control.controller_params import gains_from_file
from exo_control.gains import Gains
from exo_control.gains import read_ros_parameters
from exo_control.laws import LAW_NAMES, LAW_SETTINGS, PAPER_LAWS
from exo_dynamics import ExoModel, Subject
from exo_dynamics.boundary import error_boundary
from exo_dynamics.errors import ExoError, ParameterError
from exo_dynamics.ranges import RANGES, OneLineParser, Range, option, shared

from . import paper, protocol
from exo_sim.disturbances import ARMATURE_HELP, Disturbances, armature_from_words
from exo_sim.mismatch import ModelMismatch
from .experiment import Condition, ExperimentSpec, run_experiment, summarize
from .protocol import MetricWindow
from exo_sim.simulate import SimSettings
from .sweep_dask import DEFAULT_CHUNK_TRIALS, WorkerKind, parse_scheduler_address
from .trajectories import _one_line, load_trajectory

DEFAULT_OUT = Path("out/experiment")
#: ``--torque-bandwidth``: a cutoff in Hz, inf for none (the default).
TORQUE_BANDWIDTH = Range(0.0, 1e6, lo_open=True, unit="Hz", inf_ok=True)


_Parser = OneLineParser  # one-line argparse errors, as every CLI of the stack


def _arg(parse):
    """An argparse ``type`` from a parser raising ExoError: the message becomes the error."""
    def convert(text):
        try:
            return parse(text)
        except ExoError as exc:
            raise argparse.ArgumentTypeError(str(exc).split(": ", 1)[-1]) from None
    convert.__name__ = getattr(parse, "__name__", "value")
    return convert


def _rate(text: str) -> float:
    v = RANGES["reference-rate"].parse(text, "--reference-rate")
    if abs(1e9 / v - round(1e9 / v)) > 1e-6:
        raise ParameterError(f"--reference-rate: expected a rate whose period is a whole number of "
                             f"nanoseconds (e.g. 100, 200, 1000), got {text!r}")
    return v


def _sign(text: str) -> float:
    if text.strip() in ("+1", "1", "1.0", "+1.0"):
        return 1.0
    if text.strip() in ("-1", "-1.0"):
        return -1.0
    raise ParameterError(f"--pd-g-gravity-sign: expected +1 or -1, got {text!r}")


def _reference(text: str) -> ReferenceMode:
    return ReferenceMode.parse(text, "--reference")


def _window(text: str) -> MetricWindow:
    return MetricWindow.parse(text, "--metrics-from")


def _period(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ParameterError(f"--period: expected seconds ({protocol.PERIOD_RANGE_S[0]:g} to "
                             f"{protocol.PERIOD_RANGE_S[1]:g}), got {text!r}") from None
    return protocol.check_period(v, "--period")


def _number(text: str, option: str, expected: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ParameterError(f"{option}: expected {expected}, got {text!r}") from None


def _velocity_cutoff(text: str) -> float:
    v = _number(text, "--velocity-estimate", "a low-pass cutoff > 0 Hz or inf (none)")
    if not (v > 0):
        raise ParameterError(f"--velocity-estimate: expected a low-pass cutoff > 0 Hz or inf (none), got {text!r}")
    return v


def _parser() -> argparse.ArgumentParser:
    doc = __doc__.split("\n\n")
    p = _Parser(prog="exo-experiment", description="\n\n".join(doc[:2]),
                                epilog="\n\n".join(doc[2:]),
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--subject", nargs="+", metavar="NAME|FILE",
                   help="presets (M01 M02 P01 P02 P03) or subject YAML files (default: the paper's)")
    p.add_argument("--trajectory", nargs="+", metavar="FILE|NAME",
                   help="a processed reference (.json from exo-gait), a recording (.csv in the "
                        "../shared/gait format, .mot, .sto, .c3d; processed on the fly; a file "
                        "holding exactly one gait cycle is taken as one), or "
                        "'normative' / 'normative@SPEED' (the embedded model; default)")
    p.add_argument("--speed", nargs="+", type=shared("speed"), metavar="M_S",
                   help="walking speeds of the normative trajectory (default: the paper's speed of "
                        "each preset, else 1.2)")
    p.add_argument("--period", type=_arg(_period), metavar="S",
                   help="cycle duration of a time-normalised recording (e.g. the Schwartz files)")
    p.add_argument("--controller", nargs="+", choices=LAW_NAMES, default=list(PAPER_LAWS),
                   help="laws (default: the paper's pd pd_g ct; adaptive and sliding_mode: issue #22)")
    for key, (law, _, default) in LAW_SETTINGS.items():
        n = len(default) if isinstance(default, (list, tuple)) else None
        p.add_argument("--" + key.replace("_", "-"), dest=key, type=float, nargs=n, metavar="X",
                       help=f"{law}: overrides the --gains file's {key} (default {default}; "
                            f"config/controller.yaml documents it)")
    p.add_argument("--trials", type=shared("trials"), default=100, help="Monte Carlo trials (default 100)")
    p.add_argument("--cycles", type=shared("cycles"), default=1, metavar="N",
                   help="gait cycles per trial (default 1, the paper's protocol); with more, one result row "
                        "per trial and cycle (column cycle, 0 = the first), as exo-analyze splits a bag")
    p.add_argument("--seed", type=shared("seed"), default=0)
    p.add_argument("--initial-offset-deg", nargs=6, type=shared("initial-offset-deg"), metavar="DEG",
                   help="explicit offsets l_hip l_knee l_ankle r_hip r_knee r_ankle (clinical deg) "
                        "instead of uniform random in +/-5")
    p.add_argument("--control-rate", type=shared("control-rate"), default=1000.0, metavar="HZ",
                   help="rate of the sampled law (default 1000)")
    p.add_argument("--hold", nargs="+", choices=("sampled", "continuous"),
                   help="how the law is applied (default: both when no argument is given, else sampled)")
    p.add_argument("--pelvis", choices=("held", "prescribed"), default="held",
                   help="passive coordinates held, or y0(t) prescribed from the reference")
    p.add_argument("--controller-subject", metavar="NAME|FILE",
                   help="build the controller's model from another subject (model mismatch)")
    p.add_argument("--no-exoskeleton", action="store_true", help="plant (and model) without the exo")
    p.add_argument("--gains", metavar="FILE", help="ROS parameter file with kp/kd (default: the paper's "
                   "Table 2, the values of config/controller.yaml)")
    p.add_argument("--reference", type=_arg(_reference), default=ReferenceMode.EXACT,
                   metavar="exact|hermite|hold|fd",
                   help="the reference the controller sees (default exact; the metrics' error is "
                        "always against the exact reference)")
    p.add_argument("--reference-rate", type=_arg(_rate), default=100.0, metavar="HZ",
                   help="rate of the sampled reference stream (default 100)")
    p.add_argument("--metrics-from", type=_arg(_window), default=MetricWindow(), metavar="S|P%",
                   help="start the metrics at S seconds (0.3) or P percent of the cycle (10%%); "
                        "default 0 (every sample)")
    p.add_argument("--pd-g-gravity-sign", type=_arg(_sign), default=1.0, metavar="+1|-1",
                   help="sign of PD+G's gravity term (default +1, the law as written; -1 is an "
                        "audit of the paper's PD+G result)")
    p.add_argument("--delay-periods", type=shared("delay-periods"), default=0, metavar="N",
                   help="actuator delay: the torque of control update k is applied over period k+N "
                        "(zero before; sampled mode only; exo_sim.disturbances)")
    p.add_argument("--position-noise-sd", type=shared("position-noise-sd"), default=0.0, metavar="RAD",
                   help="SD of the Gaussian noise on the joint angles the law sees, rad")
    p.add_argument("--velocity-noise-sd", type=shared("velocity-noise-sd"), default=0.0, metavar="RAD_S",
                   help="SD of the Gaussian noise on the joint rates the law sees, rad/s")
    p.add_argument("--noise-seed", type=shared("noise-seed"), default=0, help="seed of the sensor noise (per trial)")
    p.add_argument("--torque-bandwidth", type=option("--torque-bandwidth", TORQUE_BANDWIDTH), default=math.inf,
                   metavar="HZ",
                   help="actuator torque bandwidth: first-order lag with this cutoff, Hz (default: "
                        "none; sampled mode only; exo_sim.disturbances)")
    p.add_argument("--armature", nargs="+", metavar="PRESET|KG_M2", help=ARMATURE_HELP)
    p.add_argument("--engine", choices=("compiled", "numpy"), default="compiled",
                   help="compiled (numba, default) or numpy (the reference path; same numbers to 1e-9)")
    p.add_argument("--threads", type=shared("threads"), metavar="N",
                   help="threads of the compiled engine (default: every core; in a sweep's Dask task: 1)")
    p.add_argument("--torque-limit", nargs=6, type=shared("torque-limit"), metavar="NM",
                   help="per-joint torque saturation, N m, joint order (0 = none); overrides --gains")
    p.add_argument("--controller-mass-error", type=shared("controller-mass-error"), default=0.0, metavar="FRACTION",
                   help="model mismatch: every segment mass of the controller's model x (1 + FRACTION) "
                        "(exo_sim.mismatch; default 0, the exact model)")
    p.add_argument("--controller-without-exoskeleton", action="store_true",
                   help="model mismatch: the exoskeleton masses unknown to the controller")
    for q, what in (("mass", "mass (human + exoskeleton)"), ("length", "length (and centre-of-mass distance)"),
                    ("inertia", "centroidal moment of inertia")):
        p.add_argument(f"--controller-{q}-scale", nargs=3, metavar=("THIGH", "SHANK", "FOOT"),
                       type=option(f"--controller-{q}-scale", RANGES["controller-scale"]),
                       help=f"model mismatch: the controller's thigh, shank and foot {what} x these factors "
                            f"(> 0; both sides alike; default 1 1 1)")
    p.add_argument("--controller-random-mismatch", type=shared("controller-random-mismatch"), default=0.0,
                   metavar="PERCENT",
                   help="model mismatch: every trial draws each controller mass, length and inertia factor "
                        "(thigh, shank, foot) x (1 + U(-PERCENT, PERCENT) %%), seeded by "
                        "--controller-mismatch-seed, condition and trial (default 0: none)")
    p.add_argument("--controller-mismatch-seed", type=shared("controller-mismatch-seed"), default=0,
                   metavar="S", help="seed of --controller-random-mismatch (default 0)")
    p.add_argument("--velocity-estimate", type=_arg(_velocity_cutoff), metavar="HZ|inf",
                   help="the law sees the rate estimated from the measured angles (finite difference over "
                        "one control period, then a first-order low-pass with this cutoff in Hz; inf: none) "
                        "instead of the measured rate (sampled mode only; exo_control.sensing)")
    p.add_argument("--stability-map", action="store_true",
                   help="print the stability map against control rate and delay (exo_study.stability; "
                        "the other options after it are that command's: --subject, --trials, --seed...; with --workspace: "
                        "the worst case over the pose space, exo_study.workspace_stability: --subjects, --rates, "
                        "--delays, --csv, --figure)")
    p.add_argument("--sweep", type=Path, metavar="FILE.yaml",
                   help="run the sweep of FILE (grid or random design over disturbance levels, laws, "
                        "subjects, trials; exo_study.sweep, example config/sweep_example.yaml) into --out "
                        "(default out/sweep): results.parquet, summary.csv, sweep_<factor>.png; a rerun "
                        "into the same folder resumes. Runs on Dask: a local cluster started here, "
                        "or --scheduler; --serial for the reference path")
    g = p.add_argument_group("sweeps on Dask (exo_study.sweep_dask)")
    g.add_argument("--scheduler", type=_arg(parse_scheduler_address), metavar="tcp://HOST:PORT",
                   help="an existing Dask scheduler to run the chunks on (its workers need this project "
                        "installed); default: a local cluster started by this command")
    g.add_argument("--workers", type=shared("workers"), metavar="N",
                   help="workers of the local cluster (default: one per core)")
    g.add_argument("--worker-kind", choices=[k.value for k in WorkerKind], default=WorkerKind.THREADS.value,
                   help="the local cluster's workers: threads of this process (default) or "
                        "processes of one thread each (a killed one loses only its chunk)")
    g.add_argument("--chunk-trials", type=shared("chunk-trials"), default=DEFAULT_CHUNK_TRIALS,
                   metavar="N", help=f"trials of every condition and law of a point per task "
                                     f"(default {DEFAULT_CHUNK_TRIALS})")
    g.add_argument("--connect-timeout", type=shared("connect-timeout"), default=10.0, metavar="S",
                   help="how long to wait for the scheduler or the local cluster, s (default 10)")
    g.add_argument("--serial", action="store_true",
                   help="run the points one after another in this process, without Dask (the reference path)")
    p.add_argument("--audit", action="store_true",
                   help="run the fidelity audit of the readings above (writes fidelity.md and "
                        "fidelity.json into --out; default trajectories: normative)")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})")
    p.add_argument("--no-figures", action="store_true")
    p.add_argument("--json", action="store_true", help="print the metrics as JSON on stdout")
    p.add_argument("--progress", choices=("auto", "on", "off"), default="auto",
                   help="progress bar on stderr (auto: when stderr is a terminal)")
    return p


def build_spec(args) -> ExperimentSpec:
    no_args_default = args.subject is None and args.trajectory is None and args.speed is None
    subjects = args.subject or [s for s, _ in dict.fromkeys((s, None) for s, _ in paper.CONDITIONS)]
    conditions = []
    ctrl_subject = Subject.load(args.controller_subject) if args.controller_subject else None
    for name in subjects:
        subj = Subject.load(name)
        plant = ExoModel.from_subject(subj, exoskeleton=not args.no_exoskeleton)
        ctrl = (ExoModel.from_subject(ctrl_subject, exoskeleton=not args.no_exoskeleton)
                if ctrl_subject else None)
        trajs = args.trajectory or ["normative"]
        for tspec in trajs:
            if tspec.startswith("normative") and "@" not in tspec:
                speeds = args.speed or list(paper.paper_speed(subj.name)) or [1.2]
            else:
                speeds = [None]
            for v in speeds:
                ref, label, v_ref = load_trajectory(tspec, v, args.period, subj)
                v_show = v if v is not None else v_ref
                cond_label = f"{subj.name} ({v_show:g} m/s)" if v_show is not None else f"{subj.name} {label}"
                if args.trajectory and len(trajs) > 1:
                    cond_label += f" {label}"
                conditions.append(Condition(cond_label, plant, ref, ctrl,
                                            None if v_show is None else float(v_show), label))
    holds = args.hold or (["sampled", "continuous"] if no_args_default else ["sampled"])
    modes = tuple(SimSettings(h, args.control_rate) for h in holds)
    gains = gains_from_file(args.gains) if args.gains else Gains.default()
    if args.torque_limit is not None:
        gains = Gains(gains.kp, gains.kd, args.torque_limit, source=f"{gains.source} + --torque-limit")
    estimate = args.velocity_estimate is not None
    if estimate and args.velocity_noise_sd:
        raise ParameterError(f"--velocity-noise-sd: expected 0 with --velocity-estimate (the law sees the rate "
                             f"estimated from the angles), got {args.velocity_noise_sd!r}")
    disturbances = Disturbances(args.delay_periods, args.position_noise_sd, args.velocity_noise_sd,
                                args.noise_seed, args.torque_bandwidth, parse_armature(args.armature),
                                velocity_estimate=estimate,
                                velocity_estimate_cutoff_hz=args.velocity_estimate if estimate else math.inf)
    law_settings = {}
    if args.gains:
        params = read_ros_parameters(args.gains, "exo_controller")
        law_settings = {k: params[k] for k in LAW_SETTINGS if k in params}
    law_settings.update({k: getattr(args, k) for k in LAW_SETTINGS if getattr(args, k) is not None})
    return ExperimentSpec(conditions=tuple(conditions), controllers=tuple(args.controller),
                          trials=args.trials, cycles=args.cycles, seed=args.seed,
                          initial_offset_deg=tuple(args.initial_offset_deg) if args.initial_offset_deg else None,
                          modes=modes, gains=gains, pelvis=args.pelvis,
                          reference_mode=args.reference, reference_rate_hz=args.reference_rate,
                          metric_windows=(args.metrics_from,), pd_g_gravity_sign=args.pd_g_gravity_sign,
                          disturbances=disturbances,
                          model_mismatch=ModelMismatch(
                              args.controller_mass_error, not args.controller_without_exoskeleton,
                              *(tuple(getattr(args, f"controller_{q}_scale") or (1.0,) * 3)
                                for q in ("mass", "length", "inertia")),
                              args.controller_random_mismatch, args.controller_mismatch_seed),
                          engine=args.engine, law_settings=law_settings)


def require_fits(spec: ExperimentSpec) -> None:
    """Refuse (:class:`exo_dynamics.ranges.ResourceError`) a study whose largest simulation
    would not fit in the memory available now, with its estimate
    (:func:`exo_study.experiment.memory_estimate_bytes`)."""
    from exo_dynamics.ranges import require_memory

    from .experiment import memory_estimate_bytes

    require_memory(memory_estimate_bytes(spec), "exo-experiment: the study")


def parse_armature(values) -> tuple[float, ...]:
    """``--armature``: None (none), one preset name, or 6 inertias in kg m^2."""
    return armature_from_words(values)


def check_output_dir(out: Path) -> Path:
    """Make sure ``out`` is (or can be made) a writable folder, before any simulation runs.

    Creates it (and its parents) and writes and removes a probe file; an existing file where
    the folder should be, a parent that is a file, or an unwritable place raise ExoError.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ExoError(f"--out: expected a folder (or a path to create one), got the existing file {str(out)!r}")
    for parent in out.parents:
        if parent.exists():
            if not parent.is_dir():
                raise ExoError(f"--out: expected a folder path, got {str(out)!r} whose parent "
                               f"{str(parent)!r} is a file")
            break
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".exo_write_probe_", dir=out)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ExoError(f"--out: expected a writable folder, got {str(out)!r} "
                       f"({exc.strerror or type(exc).__name__})") from None
    return out


class Progress:
    """A one-line progress bar on stderr, redrawn at most 10 times a second."""

    def __init__(self, enabled: bool, width: int = 40):
        self.enabled, self.width, self.last, self.t0 = enabled, width, 0.0, time.perf_counter()

    def __call__(self, frac: float) -> None:
        now = time.perf_counter()
        if not self.enabled or (now - self.last < 0.1 and frac < 1):
            return
        self.last = now
        n = int(round(frac * self.width))
        sys.stderr.write(f"\r[{'#' * n}{'.' * (self.width - n)}] {frac * 100:5.1f} % "
                         f"{now - self.t0:6.1f} s")
        if frac >= 1:
            sys.stderr.write("\n")
        sys.stderr.flush()


def paper_comparable(reading) -> bool:
    """Whether the paper's numbers belong beside a reading: its protocol is one cycle from the
    initial offsets, which a multi-cycle trial's first cycle also is; a later cycle starts where the
    one before ended (the offsets are gone), so it is not the paper's experiment."""
    return reading is None or reading.cycle in (None, 0)


def per_reading(table, summaries) -> str:
    """``table(summaries, with_paper=...)`` once per reading (e.g. per cycle of multi-cycle trials: the
    tables index a law's row by condition and mode only), in first-seen order; the paper's numbers
    beside the readings :func:`paper_comparable` admits only."""
    readings = list(dict.fromkeys(s.reading for s in summaries))
    if len(readings) <= 1:
        return table(summaries, with_paper=paper_comparable(readings[0] if readings else None))
    parts = []
    for r in readings:
        part = table([s for s in summaries if s.reading == r], with_paper=paper_comparable(r))
        if not paper_comparable(r):
            part += (f"(Cycle {r.cycle}: the paper's numbers are not shown beside it; they are of its "
                     f"one-cycle protocol, which cycle 0 is.)\n")
        parts.append(part)
    return "\n".join(parts)


def write_outputs(result, summaries, out: Path, figures: bool) -> list[Path]:
    from . import report

    out.mkdir(parents=True, exist_ok=True)
    files = report.write_rows(result.rows, out)
    (out / "summary.json").write_text(report.to_json({"settings": result.spec.describe(),
                                                      "wall_time_s": result.wall_time_s,
                                                      "summaries": summaries}))
    files.append(out / "summary.json")
    t6 = per_reading(report.table6_markdown, summaries)
    t7 = per_reading(report.table7_markdown, summaries)
    (out / "table6.md").write_text(t6)
    (out / "table7.md").write_text(t7)
    (out / "report.md").write_text(report_markdown(result, summaries, t6, t7))
    files += [out / "table6.md", out / "table7.md", out / "report.md"]
    if figures:
        rows = result.rows
        if result.spec.cycles > 1:  # multi-cycle trials: the figures show the last cycle (the tables every one)
            last = result.spec.cycles - 1
            summaries = [s for s in summaries if s.reading is not None and s.reading.cycle == last]
            rows = [r for r in rows if r.reading is not None and r.reading.cycle == last]
        modes = list(dict.fromkeys(s.mode for s in summaries))
        conds = list(dict.fromkeys(s.condition for s in summaries))
        for mode in modes:
            tag = mode.replace("@", "_").replace(".", "_")
            for ci, cond in enumerate(conds):
                files.append(report.figure_tracking(result.traces, cond, mode,
                                                    out / f"fig6_tracking_{ci}_{tag}.png"))
            files.append(report.figure_overview(summaries, mode, out / f"fig5_rmse_{tag}.png"))
            files.append(report.figure_joint_bars(summaries, mode, out / f"fig7_joint_bars_{tag}.png"))
            files.append(report.figure_distributions(rows, mode, out / f"fig9_boxplots_{tag}.png"))
            files.append(report.figure_tradeoff(summaries, rows, mode, out / f"fig10_tradeoff_{tag}.png"))
    return files


def report_markdown(result, summaries, t6: str, t7: str) -> str:
    """The run's report: settings, the two tables beside the paper's, and the comparison."""
    spec = result.spec
    lines = ["# Experiment report", "",
             f"{len(spec.conditions)} condition(s) x {len(spec.controllers)} law(s) x "
             f"{spec.trials} trial(s) x {len(spec.modes)} mode(s), seed {spec.seed}; wall time "
             f"{result.wall_time_s:.1f} s for {result.simulated_s:.0f} simulated trial-seconds.",
             "",
             "RMSE +/- std: mean and sample standard deviation **across the Monte Carlo trials of "
             "the initial perturbation** (uniform +/-5 deg per joint, the same offsets for every "
             "law). Max error, SSE, torque RMS: means across the completed trials of the per-trial "
             "values; diverged trials are counted in the Diverged column, never averaged. "
             "Torque RMS is split into the law's feedback and feed-forward parts (feed-forward = the "
             "law with zero error: 0 for PD, G for PD+G, M qdd_d + C qd + G for CT). "
             "Improvement (of means): (RMSE_PD - RMSE_X) / RMSE_PD of the mean RMSEs, the paper's "
             "definition; improvement per trial: the mean +/- sd of the paired per-trial ratios.", "",
             f"Reading: {spec.reading(spec.metric_windows[0]).label}; the metrics' error is against "
             f"the exact reference.", "",
             "## Table 6 (shape of the paper's)", "", t6, "## Table 7 (per-joint RMSE, deg)", "", t7]
    lines += comparison_notes(summaries)
    return "\n".join(lines) + "\n"


def comparison_notes(summaries) -> list[str]:
    """Measured headline numbers beside the paper's, and why they differ."""
    out = ["## Compared with the paper", ""]
    for mode in dict.fromkeys(s.mode for s in summaries):
        rs = [s for s in summaries if s.mode == mode]

        def mean_of(law, key):
            v = [getattr(s, key) for s in rs if s.controller == law and getattr(s, key) is not None
                 and math.isfinite(getattr(s, key))]
            return float(np.mean(v)) if v else float("nan")

        out.append(f"- **{mode}**: mean over conditions, CT RMSE {mean_of('ct', 'rmse_deg'):.2f} deg "
                   f"(paper {paper.HEADLINE['ct_rmse_deg']}), PD RMSE {mean_of('pd', 'rmse_deg'):.2f} deg, "
                   f"CT improvement {mean_of('ct', 'improvement_vs_pd_percent'):.1f} % "
                   f"(paper {paper.HEADLINE['improvement_percent']} %), CT torque RMS "
                   f"{mean_of('ct', 'torque_rms_nm'):.2f} N m (paper {paper.HEADLINE['ct_torque_rms_nm']}), "
                   f"PD torque RMS {mean_of('pd', 'torque_rms_nm'):.2f} N m.")
    out += ["", WHY_DIFFERENT]
    return out


WHY_DIFFERENT = """Why the numbers differ (read with the tables above):

- **Trajectory.** These runs track the embedded normative cycle (a model from textbook key values,
  scaled in time by a cadence relation), not the paper's subject recordings, which are not
  published. PD and PD+G errors come from the gravity and inertia loads along the path, so they
  depend on the trajectory: they are not expected to match the paper's per-subject values.
- **CT error is the decay of the initial offset.** On the exact model CT gives
  e(t) = e0 (1 + w t) exp(-w t) per joint (w = sqrt(Kp)); over one cycle that is an RMSE of
  about 0.25-0.3 x |e0| per joint, i.e. a few tenths of a degree for offsets uniform in +/-5 deg,
  on any trajectory. The paper's CT values (0.31-1.17 deg) are of that size; its larger values
  for P01-P03 are not reproducible from an exact-model CT and suggest model or data effects.
- **Torque.** With a stable loop all three laws move the same legs along the same path, so they
  need torque of the same size (the measured means are in the line above; CT applies the full
  gravity and inertia torque from the first sample, while PD lags). The paper's PD torque of
  25-46 N m against CT's 4-23 N m is compared with what is measured, never assumed.
- **Sampled versus continuous.** At 1 kHz the sampled law and the continuous law agree closely.
  At 100 Hz (the paper's step size) PD and PD+G with the paper's gains are unstable
  (Kd dt / I_foot ~ 7 > 2, spec section 4) and are reported as diverged; run
  `exo-experiment --control-rate 100` to see it. The paper's "step size 0.01 s" was therefore
  most likely its output sampling, with the law inside a continuous ODE solver.
- **+/- std.** Ours is across Monte Carlo trials of the initial perturbation; the paper does not
  say what its +/- is over."""


@error_boundary("exo-experiment")
def main(argv: list[str] | None = None) -> int:
    """``exo-experiment`` (see the module); inside the stack's error boundary
    (:mod:`exo_dynamics.boundary`): an OS error while writing, an interrupt, is one line."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if "--stability-map" in argv and "--workspace" in argv:
        from . import workspace_stability

        return workspace_stability.main([a for a in argv if a not in ("--stability-map", "--workspace")])
    if "--stability-map" in argv:
        from . import stability

        return stability.main([a for a in argv if a != "--stability-map"])
    args = _parser().parse_args(argv)
    if args.sweep is not None:
        return _main_sweep(args, "--out" in argv)
    sweep_only = [o for o, given in (("--scheduler", args.scheduler is not None), ("--workers", args.workers is not None),
                                     ("--serial", args.serial), ("--chunk-trials", "--chunk-trials" in argv))
                  if given]
    if sweep_only:
        print(f"exo-experiment: error: {sweep_only[0]}: expected only with --sweep FILE.yaml, got it without "
              f"(see --help)", file=sys.stderr)
        return 2
    try:
        out = check_output_dir(args.out)  # before the study: a bad --out loses no results
        enabled = args.progress == "on" or (args.progress == "auto" and sys.stderr.isatty())
        if args.audit:
            from . import audit

            return audit.main_audit(args, out, Progress(enabled))
        spec = build_spec(args)
        if args.threads is not None:
            from exo_sim.fast import threads

            threads(args.threads)
        require_fits(spec)  # before anything is allocated: refused with the estimate
        result = run_experiment(spec, progress=Progress(enabled))
        summaries = summarize(result.rows)
        try:
            files = write_outputs(result, summaries, out, not args.no_figures)
        except OSError as exc:
            raise ExoError(f"--out: writing the results into {str(out)!r} failed: "
                           f"{exc.strerror or type(exc).__name__}: {_one_line(exc)}") from None
    except ExoError as exc:
        print(f"exo-experiment: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    from . import report

    if args.json:
        print(report.to_json({"settings": spec.describe(), "summaries": summaries,
                              "wall_time_s": result.wall_time_s}))
    else:
        print(per_reading(report.table6_markdown, summaries))
        print(f"{len(result.rows)} trials in {result.wall_time_s:.1f} s; wrote {len(files)} files "
              f"to {out}/ (report.md, results.csv, figures)")
    return 0



def _main_sweep(args, out_given: bool) -> int:
    """``--sweep FILE``: the whole file checked first, then the points (each written when done)."""
    from . import sweep

    from . import sweep_dask

    try:
        cluster_options_given = [o for o, v in (("--scheduler", args.scheduler), ("--workers", args.workers))
                                 if v is not None]
        if args.serial and cluster_options_given:
            raise ParameterError(f"--serial: expected no cluster options (the serial path runs in this "
                                 f"process), got {' and '.join(cluster_options_given)}")
        if args.scheduler is not None and args.workers is not None:
            raise ParameterError(f"--workers: expected no --workers with --scheduler (the cluster has its "
                                 f"own workers), got --workers {args.workers}")
        spec = sweep.load_sweep(args.sweep)
        out = check_output_dir(args.out if out_given else Path("out/sweep"))
        if args.threads is not None:
            from exo_sim.fast import threads

            threads(args.threads)
        enabled = args.progress == "on" or (args.progress == "auto" and sys.stderr.isatty())
        t0 = time.perf_counter()
        log = (lambda msg: print(msg, file=sys.stderr)) if not enabled else None
        if args.serial:
            done = sweep.run_sweep(spec, out, figures=not args.no_figures, progress=Progress(enabled), log=log)
        else:
            options = sweep_dask.ClusterOptions(
                scheduler=args.scheduler, workers=args.workers or sweep_dask.ClusterOptions().workers,
                kind=WorkerKind(args.worker_kind), connect_timeout_s=args.connect_timeout,
                kernel_threads=args.threads or 1)
            bar = Progress(enabled)

            def on_event(event) -> None:
                if isinstance(event, sweep_dask.ChunkWritten):
                    bar(event.done / event.total)
                    if log:
                        log(f"{event.chunk.label}: {event.rows} rows written ({event.done}/{event.total})")

            with sweep_dask.open_client(options) as client:  # connected (bounded) before any simulation
                if log:
                    log(f"sweep {args.sweep}: on {options.label}, chunks of {args.chunk_trials} trials")
                done = sweep_dask.run_sweep_dask(spec, out, client, args.chunk_trials, figures=not args.no_figures,
                                                 kernel_threads=options.kernel_threads, on_event=on_event)
    except ExoError as exc:
        print(f"exo-experiment: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    chunks = "" if args.serial else f"; chunks: {done.chunks_resumed} resumed, {done.chunks_ran} run"
    print(f"sweep {args.sweep}: {done.points} points ({done.resumed} resumed, {done.ran} run{chunks}), "
          f"{done.rows} trial rows in {time.perf_counter() - t0:.1f} s; wrote {out}/results.parquet, "
          f"summary.csv and {len(done.files) - 2} figures")
    return 0

if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
