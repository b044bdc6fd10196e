"""``exo-gait``: process a recording into a saved reference from the command line.

Examples::

    exo-gait process trial.csv --out ref.json --plot fig.png
    exo-gait process trial.csv --out ref.json --grf trial_grf.mot [--grf-xml trial_grf.xml]
    exo-gait process trial.mot --out ref.json --harmonics 10 --cutoff 6
    exo-gait process mean_cycle.csv --out ref.json --period 1.1      # time-normalised file
    exo-gait process cycle.csv --out ref.json --one-cycle            # one cycle, in seconds
    exo-gait default --speed 1.2 --out default.json

The report is printed (``--json`` prints it as JSON). The output paths (``--out``, ``--plot``,
``--report``) are checked before any processing. Exit status 0 on success, 2 when the input or an
output path is rejected (one line on stderr: ``exo-gait: rejected: <file>: <field>: expected ...,
got ...``), 1 for bad options.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from exo_dynamics.boundary import error_boundary
from exo_dynamics.ranges import OneLineParser
from exo_dynamics.errors import ExoError, UnknownSubjectError

from .errors import ConfigFileError, ParameterError, file_error

__all__ = ["main", "check_output_path"]


def _parser():
    from .settings import DEFAULTS, EVENT_CHOICES
    from .events import DETECTORS

    p = OneLineParser(prog="exo-gait", description="Gait data pipeline (exo_gait_player)")
    sub = p.add_subparsers(dest="command", required=True)
    pr = sub.add_parser("process", help="turn a recording into a smooth periodic reference")
    pr.add_argument("file", help=".csv (project format), .mot/.sto (OpenSim) or .c3d")
    pr.add_argument("--out", required=True, help="reference file to write (JSON)")
    pr.add_argument("--plot", help="ensemble figure to write (PNG/PDF/SVG)")
    pr.add_argument("--report", help="also write the report as JSON to this file")
    pr.add_argument("--json", action="store_true", help="print the report as JSON")
    pr.add_argument("--harmonics", type=int, default=DEFAULTS["n_harmonics"], help="Fourier harmonics (default %(default)s)")
    pr.add_argument("--cutoff", type=float, default=DEFAULTS["cutoff_hz"], help="low-pass cut-off, Hz (default %(default)s)")
    pr.add_argument("--order", type=int, default=DEFAULTS["filter_order"], help="Butterworth design order (default %(default)s)")
    pr.add_argument("--edge", default="auto", choices=["auto", "odd", "even", "periodic", "none"])
    pr.add_argument("--events", default="auto", choices=list(EVENT_CHOICES),
                    help="heel strikes: auto = force plates, else the file's, else detected")
    pr.add_argument("--detector", default=DEFAULTS["detector"], choices=list(DETECTORS))
    pr.add_argument("--grf", help="force-plate file of the same trial, same time base (.mot/.sto or .c3d)")
    pr.add_argument("--grf-xml", help="OpenSim ExternalLoads xml of a .mot force file "
                                      "(default: <grf stem>.xml beside it, if present)")
    pr.add_argument("--grf-threshold", type=float, default=DEFAULTS["grf_threshold_n"],
                    help="vertical force threshold of a contact, N (default 20)")
    pr.add_argument("--max-gap", type=float, default=DEFAULTS["max_gap_s"],
                    help="longest gap filled (NaN cells or missing rows), s (default %(default)s; at most 0.25)")
    pr.add_argument("--min-cycles", type=int, default=DEFAULTS["min_cycles"])
    pr.add_argument("--period", type=float, help="cycle duration (s) of a time-normalised file")
    pr.add_argument("--one-cycle", action="store_true",
                    help="the file is exactly one gait cycle (right heel strike at both ends)")
    pr.add_argument("--subject", help="subject preset (M01..P03) or YAML file for the segment lengths")
    pr.add_argument("--height", type=float, help="subject height (m) for the segment lengths")
    pr.add_argument("--no-pelvis", action="store_true", help="do not keep the pelvis vertical motion")
    pr.add_argument("--knee-sign", default=None, help="OpenSim files: auto, 1 or -1")
    de = sub.add_parser("default", help="write the embedded normative model")
    de.add_argument("--speed", type=float, default=1.2, help="walking speed, m/s")
    de.add_argument("--period", type=float, help="cycle duration, s (overrides the speed)")
    de.add_argument("--harmonics", type=int, default=8)
    de.add_argument("--out", required=True)
    de.add_argument("--plot")
    return p


def _figure_suffixes() -> set:
    from matplotlib.backend_bases import FigureCanvasBase

    return {"." + k for k in FigureCanvasBase.get_supported_filetypes()}


def check_output_path(path, option: str, *, suffixes=None, inputs=()) -> Path:
    """Check that ``path`` can be written, before any work is done.

    The folder must exist, the path must not be a folder or one of the ``inputs``, the suffix
    one of ``suffixes`` (if given), and the file must open for appending (it is created and
    removed again if it did not exist, so read-only folders and file systems are found too).

    Parameters
    ----------
    path : str or Path
    option : str
        The option that gave it (``"--out"``), for the message.
    suffixes : set of str, optional
        Allowed lower-case suffixes with the dot.
    inputs : sequence of path
        Files read by the command, which must not be overwritten.

    Returns
    -------
    Path

    Raises
    ------
    GaitDataError
        ``<path>: <option>: expected ..., got ...``.
    """
    p = Path(path)
    if str(path) == "":
        raise file_error(p, option, "a file path", "an empty string")
    if p.is_dir():
        raise file_error(p, option, "a file to write", "an existing directory")
    parent = p.parent
    if not parent.exists():
        raise file_error(p, option, "a file in an existing folder", f"no folder {parent}")
    if not parent.is_dir():
        raise file_error(p, option, "a file in a folder", f"{parent}, which is not a folder")
    if suffixes is not None and p.suffix.lower() not in suffixes:
        raise file_error(p, option, f"a file name ending in one of {sorted(suffixes)}", repr(p.suffix or p.name))
    for q in inputs:
        if q is not None and Path(q).exists() and p.exists() and p.resolve() == Path(q).resolve():
            raise file_error(p, option, "a new file, not an input", f"the input file {q}")
    existed = p.exists()
    try:
        with open(p, "ab"):
            pass
    except OSError as exc:
        raise file_error(p, option, "a writable file", f"{type(exc).__name__}: {exc.strerror or exc}") from None
    finally:
        if not existed and p.exists():
            p.unlink()
    return p


def _check_outputs(args, inputs) -> None:
    outs = [("--out", args.out, None)]
    if getattr(args, "plot", None):
        outs.append(("--plot", args.plot, _figure_suffixes()))
    if getattr(args, "report", None):
        outs.append(("--report", args.report, None))
    seen = {}
    for option, path, suffixes in outs:
        p = check_output_path(path, option, suffixes=suffixes, inputs=inputs)
        key = p.resolve()
        if key in seen:
            raise file_error(p, option, f"a different file from {seen[key]}", "the same path")
        seen[key] = option


@error_boundary("exo-gait")
def main(argv=None) -> int:
    """Entry point of the ``exo-gait`` console command. Returns the exit status."""
    args = _parser().parse_args(argv)
    try:
        if args.command == "default":
            from .default import default_reference

            _check_outputs(args, ())
            ref = default_reference(args.speed, n_harmonics=args.harmonics, period_s=args.period)
            ref.save(args.out)
            if args.plot:
                from .plotting import plot_ensemble

                plot_ensemble(ref, args.plot)
            print(f"wrote {args.out}: {ref!r}")
            return 0
        from .pipeline import process_recording
        from .plotting import plot_ensemble

        _check_outputs(args, (args.file, args.grf, args.grf_xml))
        reader_options = {}
        if args.knee_sign is not None:
            if args.knee_sign not in ("auto", "1", "-1", "+1"):
                raise ParameterError(f"--knee-sign: expected auto, 1 or -1, got {args.knee_sign!r}")
            reader_options["knee_sign"] = args.knee_sign if args.knee_sign == "auto" else int(args.knee_sign)
        ref, report = process_recording(
            args.file, reader_options=reader_options, grf=args.grf, grf_xml=args.grf_xml,
            n_harmonics=args.harmonics, cutoff_hz=args.cutoff, filter_order=args.order, edge=args.edge,
            events=args.events, detector=args.detector, grf_threshold_n=args.grf_threshold,
            max_gap_s=args.max_gap, min_cycles=args.min_cycles, period_s=args.period,
            height_m=args.height, subject=args.subject, one_cycle=args.one_cycle,
            include_pelvis=not args.no_pelvis)
        ref.save(args.out)
        if args.plot:
            plot_ensemble(ref, args.plot, cycles_deg=report.cycles_deg)
        if args.report:
            with open(args.report, "w") as f:
                json.dump(report.to_dict(), f, indent=1)
        if args.json:
            print(json.dumps(report.to_dict(), indent=1))
        else:
            print(report.format_text())
            print(f"wrote {args.out}" + (f" and {args.plot}" if args.plot else ""))
        return 0
    except ParameterError as exc:
        print(f"exo-gait: bad option: {_line(exc)}", file=sys.stderr)
        return 1
    except (ConfigFileError, UnknownSubjectError, OSError, ExoError) as exc:
        print(f"exo-gait: rejected: {_line(exc)}", file=sys.stderr)
        return 2


def _line(exc) -> str:
    return " ".join(str(exc).split("\n"))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
