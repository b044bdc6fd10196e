"""``exo-analyze``: the paper's metrics from recorded bags (no running ROS graph needed).

Reads bag directories (``metadata.yaml`` + ``.mcap``) and bare ``.mcap`` files, complete or cut
short by a crash, splits each run into gait cycles, computes the metrics per cycle, joint and
overall (the same code as ``exo-experiment``), and writes into ``--out`` (default: an
``analysis`` folder beside the first bag) ``results.csv`` / ``results.json`` (every number),
``table6.md``, ``table7.md`` and the figures (tracking overlays of the laws, error over the gait
cycle, per-joint RMSE and torque RMS bars, accuracy-energy trade-off); a bag with a law's state
(the adaptive estimate on /exo_controller/law_state) also gives ``estimate_cycles.csv`` (the
estimate at each cycle's start and end) and ``estimate_<i>.png`` (its trajectory). With several bags (the
PD, PD+G and CT runs) the tables show the improvement against PD, paired cycle by cycle. Bags of
the coupled plant (``exo-bringup --plant-model coupled``) also give ``interaction.csv`` /
``interaction.json`` / ``interaction.md`` (per cycle: each cuff's normal and tangential force RMS
and peak, N; the human's joint tracking error beside the exoskeleton's, deg) and one
``interaction_<i>.png`` per bag (:mod:`exo_analysis.interaction`).

Examples::

    exo-analyze bags/*_pd bags/*_pd_g bags/*_ct
    exo-analyze run.mcap --json
    exo-analyze bag --state-topic /robot/joint_states --desired-topic /reference
    exo-analyze bags/*_realtime_ct --lockstep-reference bags/*_lockstep_ct

A real-time bag gets one more line (and ``realtime`` in summary.json / --json): what the run
lost, typed (exo_analysis.realtime_loss): the periods on the safe torque and caught up late, the
command timeouts, and with ``--lockstep-reference`` (a lock-step bag of the same inputs) its RMSE
against the reference's.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from exo_dynamics.boundary import error_boundary
from exo_dynamics.errors import ExoError
from exo_dynamics.ranges import OneLineParser, shared

from .analysis import Topics, analyze_bags


def _parser() -> argparse.ArgumentParser:
    doc = __doc__.split("\n\n")
    p = OneLineParser(prog="exo-analyze", description="\n\n".join(doc[:2]),
                                epilog="\n\n".join(doc[2:]),
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("bags", nargs="+", type=Path, help="bag directories or .mcap files")
    p.add_argument("--out", type=Path, help="output folder (default: <first bag>/../analysis)")
    p.add_argument("--state-topic", default=Topics.state)
    p.add_argument("--desired-topic", default=Topics.desired)
    p.add_argument("--reference-topic", default=Topics.reference)
    p.add_argument("--events-topic", default=Topics.events)
    p.add_argument("--effort-lag", type=shared("effort-lag"), metavar="S",
                   help="read the torque at t from the state stamped t + S (default: from the bag's "
                        "settings: one control period for this stack's plant, else 0)")
    p.add_argument("--max-gap", type=shared("max-gap"), metavar="S",
                   help="largest gap between states to interpolate across (default 2.5 control periods)")
    p.add_argument("--lockstep-reference", type=Path, metavar="BAG",
                   help="a lock-step bag of the same inputs: each real-time bag's RMSE against it")
    p.add_argument("--no-figures", action="store_true")
    p.add_argument("--json", action="store_true", help="print every number as JSON on stdout")
    return p


def _realtime_losses(args, rows, topics) -> dict:
    """bag -> :class:`exo_analysis.realtime_loss.RealtimeLoss` of every real-time bag."""
    from .analysis import load_bag
    from .realtime_loss import realtime_loss

    reference = None
    if args.lockstep_reference is not None:
        reference = analyze_bags([args.lockstep_reference], topics)[0]
    out = {}
    for bag in args.bags:
        mine = [r for r in rows if Path(r["bag"]).resolve() == Path(bag).resolve()]
        loss = realtime_loss(load_bag(bag, topics).events, mine, reference, str(bag))
        if loss is not None:
            out[str(bag)] = loss
    return out


def _unwritable(out: Path) -> str | None:
    """Why ``out`` cannot be the output folder, or None (it is created, empty, if it can be)."""
    if out.exists() and not out.is_dir():
        return "expected a folder for the results, got an existing file"
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".exo_analyze_write_test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        return f"expected a writable folder, got {exc.strerror or exc}"
    return None


def _estimates(bags, topics, out: Path, problems: dict, figures: bool) -> list[Path]:
    """A stateful law's recorded state (the adaptive estimate; exo_analysis.estimate): per cycle into
    ``estimate_cycles.csv``, its trajectory into ``estimate_<i>.png`` (i: the bag's position)."""
    from .estimate import figure_estimate, load_estimate, write_cycles_csv

    runs, files = [], []
    for i, bag in enumerate(bags):
        try:
            run = load_estimate(bag, topics)
        except ExoError as exc:  # a damaged law-state topic: reported, the rest of the analysis stands
            problems.setdefault(str(bag), []).append(f"estimate not read: {exc}")
            continue
        if run is None:
            continue
        problems.setdefault(str(bag), []).extend(run.problems)
        runs.append(run)
        if figures:
            files.append(figure_estimate(run, out / f"estimate_{i}.png"))
    if runs:
        files.append(write_cycles_csv(runs, out / "estimate_cycles.csv"))
    return files


@error_boundary("exo-analyze")
def main(argv: list[str] | None = None) -> int:
    """``exo-analyze`` (see the module), inside the stack's error boundary."""
    from exo_study import report
    from exo_study.experiment import summarize

    args = _parser().parse_args(argv)
    out = args.out or (args.bags[0].resolve().parent / "analysis")
    reason = _unwritable(out)
    if reason:  # found before reading any bag
        print(f"exo-analyze: --out {out}: {reason}", file=sys.stderr)
        return 2
    ref = args.lockstep_reference
    if ref is not None and not ref.exists():
        print(f"exo-analyze: --lockstep-reference: expected a bag directory or .mcap file, got {ref} (no such path)",
              file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    topics = Topics(args.state_topic, args.desired_topic, args.reference_topic, args.events_topic)
    rows, traces, problems = analyze_bags(args.bags, topics, effort_lag_s=args.effort_lag,
                                          max_gap_s=args.max_gap)
    summaries = summarize(rows) if rows else []
    losses = _realtime_losses(args, rows, topics)
    files = []
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(report.to_json({"bags": [str(b) for b in args.bags],
                                                      "problems": problems, "summaries": summaries,
                                                      "realtime": {b: v.to_dict() for b, v in losses.items()}}))
    if rows:
        files = report.write_rows(rows, out)
        (out / "table6.md").write_text(report.table6_markdown(summaries))
        (out / "table7.md").write_text(report.table7_markdown(summaries))
        if not args.no_figures:
            for mode in dict.fromkeys(s.mode for s in summaries):
                tag = mode.replace("@", "_").replace(".", "_")
                for ci, cond in enumerate(dict.fromkeys(s.condition for s in summaries)):
                    files.append(report.figure_tracking(traces, cond, mode, out / f"tracking_{ci}_{tag}.png"))
                    files.append(report.figure_error_cycle(traces, cond, mode, out / f"error_cycle_{ci}_{tag}.png"))
                files.append(report.figure_joint_bars(summaries, mode, out / f"joint_bars_{tag}.png"))
                files.append(report.figure_tradeoff(summaries, rows, mode, out / f"tradeoff_{tag}.png"))
        files += _estimates(args.bags, topics, out, problems, figures=not args.no_figures)
    inter_rows = _interaction(args.bags, problems, out, files, not args.no_figures)
    elapsed = time.perf_counter() - t0
    if args.json:
        print(report.to_json({"problems": problems, "summaries": summaries, "rows": rows,
                              "realtime": {b: v.to_dict() for b, v in losses.items()},
                              "interaction": inter_rows}))
    else:
        for bag, loss in losses.items():
            print(f"{bag}: {loss.line()}")
        for bag, probs in problems.items():
            if probs:
                print(f"{bag}:")
                for p in probs:
                    print(f"  - {p}")
        if inter_rows:
            from .interaction import interaction_markdown

            print(interaction_markdown(inter_rows))
        if summaries:
            print(report.table6_markdown(summaries))
            print(report.table7_markdown(summaries, with_paper=False))
            print(f"{len(rows)} cycle(s) from {len(args.bags)} bag(s) in {elapsed:.1f} s; wrote "
                  f"{len(files) + 3} files to {out}/")
        else:
            print(f"nothing to analyse: no bag had matching desired and measured streams "
                  f"(problems in {out}/summary.json)")
    return 0 if rows else 1


def _interaction(bags, problems: dict, out: Path, files: list, figures: bool) -> list:
    """The coupled plant's interaction rows of every bag (none for rigid-plant bags), written."""
    from exo_study import report

    from .interaction import analyze_interaction, figure_interaction, interaction_markdown

    rows = []
    for i, bag in enumerate(bags):
        probs = problems.setdefault(str(bag), [])
        try:
            r, trace = analyze_interaction(bag, probs)
        except Exception as exc:  # noqa: BLE001 - a damaged bag is reported, never a traceback
            probs.append(f"interaction analysis failed: {type(exc).__name__}: {exc}")
            continue
        if r and figures:
            files.append(figure_interaction(r, trace, out / f"interaction_{i}.png"))
        rows += r
    if rows:
        files += report.write_rows(rows, out, "interaction")
        (out / "interaction.md").write_text(interaction_markdown(rows))
        files.append(out / "interaction.md")
    return rows


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
