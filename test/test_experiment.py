"""The experiment runner: protocol, pairing, seeding, outputs, the CLI (small grids)."""

import json
from pathlib import Path

import numpy as np
import pytest

from exo_dynamics import ExoModel, ParameterError
from exo_gait_player.default import default_reference
from exo_study.experiment import Condition, ExperimentSpec, run_experiment, summarize
from exo_study.experiment_cli import main
from exo_sim.simulate import SimSettings


@pytest.fixture(scope="module")
def small():
    conds = (Condition("M01 (1.2 m/s)", ExoModel.from_subject("M01"), default_reference(1.2), speed_m_s=1.2),
             Condition("P03 (1.3 m/s)", ExoModel.from_subject("P03"), default_reference(1.3), speed_m_s=1.3))
    spec = ExperimentSpec(conditions=conds, trials=4, seed=7,
                          modes=(SimSettings("sampled", 1000.0), SimSettings("sampled", 100.0)))
    return spec, run_experiment(spec)


def test_rows_and_protocol(small):
    spec, res = small
    assert len(res.rows) == 2 * 3 * 4 * 2
    r = res.rows[0]
    for key in ("condition", "controller", "mode", "trial", "rmse_deg", "max_error_deg", "sse_deg",
                "torque_rms_nm", "rmse_l_hip_deg", "torque_rms_r_ankle_nm", "offset_l_hip_deg",
                "improvement_vs_pd_percent", "diverged"):
        assert key in r
    offs = np.array([[row[f"offset_{j}_deg"] for j in ("l_hip", "l_knee", "l_ankle", "r_hip", "r_knee", "r_ankle")]
                     for row in res.rows])
    assert np.abs(offs).max() <= 5.0
    # the same offsets for every law and mode of a condition (paired), different per trial
    by = {}
    for row, o in zip(res.rows, offs):
        by.setdefault((row["condition"], row["trial"]), set()).add(tuple(o))
    assert all(len(v) == 1 for v in by.values())
    assert len({v.pop() for v in by.values()}) == 8
    # max error includes the initial offset at t = 0
    for row, o in zip(res.rows, offs):
        if not row["diverged"]:
            assert row["max_error_deg"] >= np.abs(o).max() - 1e-9


def test_modes_named_and_pd_diverges_at_100_hz(small):
    spec, res = small
    modes = {r["mode"] for r in res.rows}
    assert modes == {"sampled@1000Hz", "sampled@100Hz"}
    for r in res.rows:
        if r["mode"] == "sampled@100Hz" and r["controller"] in ("pd", "pd_g"):
            assert r["diverged"] and r["rmse_deg"] is None and r["diverged_at_s"] < 0.2
        else:
            assert not r["diverged"] and r["rmse_deg"] > 0


def test_improvement_is_paired(small):
    _, res = small
    pd = {(r["condition"], r["mode"], r["trial"]): r["rmse_deg"] for r in res.rows if r["controller"] == "pd"}
    for r in res.rows:
        if r["controller"] == "ct" and r["mode"] == "sampled@1000Hz":
            base = pd[(r["condition"], r["mode"], r["trial"])]
            assert r["improvement_vs_pd_percent"] == pytest.approx((base - r["rmse_deg"]) / base * 100)


def test_summary_statistics(small):
    _, res = small
    s = [x for x in summarize(res.rows) if x["controller"] == "ct" and x["mode"] == "sampled@1000Hz"
         and x["condition"].startswith("M01")][0]
    vals = [r["rmse_deg"] for r in res.rows if r["controller"] == "ct" and r["mode"] == "sampled@1000Hz"
            and r["condition"].startswith("M01")]
    assert s["rmse_deg"] == pytest.approx(np.mean(vals))
    assert s["rmse_std_deg"] == pytest.approx(np.std(vals, ddof=1))
    assert s["trials"] == 4 and s["diverged"] == 0


def test_seeded_and_reproducible(small):
    spec, res = small
    again = run_experiment(spec)
    assert [r["rmse_deg"] for r in again.rows] == [r["rmse_deg"] for r in res.rows]
    other = run_experiment(ExperimentSpec(conditions=spec.conditions[:1], trials=4, seed=8,
                                          controllers=("ct",)))
    assert other.rows[0]["offset_l_hip_deg"] != res.rows[0]["offset_l_hip_deg"]


def test_explicit_offsets():
    cond = (Condition("M01", ExoModel.from_subject("M01"), default_reference(1.2)),)
    res = run_experiment(ExperimentSpec(conditions=cond, trials=1, controllers=("ct",),
                                        initial_offset_deg=(5, -5, 2, 0, 0, 0),
                                        modes=(SimSettings("continuous"),)))
    r = res.rows[0]
    assert (r["offset_l_hip_deg"], r["offset_l_knee_deg"], r["offset_r_hip_deg"]) == (5, -5, 0)
    assert r["max_error_deg"] == pytest.approx(5.0, abs=1e-9)  # CT error decays from the offset


def test_spec_validation():
    with pytest.raises(ParameterError, match="conditions: expected at least one"):
        ExperimentSpec(conditions=())
    cond = (Condition("M01", ExoModel.from_subject("M01"), default_reference(1.2)),)
    with pytest.raises(ParameterError, match="controller: expected names from"):
        ExperimentSpec(conditions=cond, controllers=("pid",))
    with pytest.raises(ParameterError, match="initial_offset_deg: expected 6 values"):
        ExperimentSpec(conditions=cond, initial_offset_deg=(1, 2))


def test_cli_json_and_outputs(tmp_path, capsys):
    out = tmp_path / "exp"
    assert main(["--subject", "M02", "--speed", "1.1", "--trials", "3", "--controller", "pd", "ct",
                 "--out", str(out), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    labels = {(s["controller"], s["mode"]) for s in data["summaries"]}
    assert labels == {("pd", "sampled@1000Hz"), ("ct", "sampled@1000Hz")}
    s = [x for x in data["summaries"] if x["controller"] == "ct"][0]
    assert set(f"rmse_{j}_deg" for j in ("l_hip", "r_ankle")) <= set(s)
    for name in ("results.csv", "results.json", "summary.json", "table6.md", "table7.md", "report.md",
                 "fig5_rmse_sampled_1000Hz.png", "fig6_tracking_0_sampled_1000Hz.png",
                 "fig7_joint_bars_sampled_1000Hz.png", "fig9_boxplots_sampled_1000Hz.png",
                 "fig10_tradeoff_sampled_1000Hz.png"):
        assert (out / name).is_file(), name
    assert (out / "fig6_tracking_0_sampled_1000Hz.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = json.loads((out / "results.json").read_text())
    assert len(rows) == 6
    assert "| M02 (1.1 m/s) | CT |" in (out / "table6.md").read_text()


def test_cli_trajectory_from_saved_reference(tmp_path, capsys):
    path = default_reference(1.3).save(tmp_path / "ref.json")
    assert main(["--trajectory", str(path), "--subject", "P02", "--trials", "2", "--controller", "ct",
                 "--out", str(tmp_path / "o"), "--no-figures", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["settings"]["conditions"][0]["trajectory"] == "ref.json"


def test_cli_real_recording(tmp_path, capsys, shared_gait):
    """The runner on a processed real recording (OpenSim gait10dof, 60 Hz, marker events)."""
    csv = shared_gait / "opensim_subject01_1.13ms-treadmill-g10dof.csv"
    assert main(["--trajectory", str(csv), "--subject", "M01", "--trials", "2", "--controller", "pd", "ct",
                 "--out", str(tmp_path / "o"), "--no-figures", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    ct = [s for s in data["summaries"] if s["controller"] == "ct"][0]
    assert ct["diverged"] == 0 and 0 < ct["rmse_deg"] < 2


def test_cli_errors(tmp_path, capsys):
    assert main(["--trajectory", "nope.csv", "--out", str(tmp_path)]) == 2
    assert "expected a file or 'normative[@SPEED]'" in capsys.readouterr().err
    assert main(["--subject", "Z9", "--out", str(tmp_path)]) == 2
    assert "expected one of" in capsys.readouterr().err


@pytest.mark.parametrize("closed", [False, True])
def test_cli_one_cycle_csv(tmp_path, capsys, closed):
    """--trajectory FILE.csv holding exactly one gait cycle (no events): taken as one cycle."""
    from exo_gait_player.pipeline import process_recording

    ref = default_reference(1.2).with_period(1.05)         # 105 samples of 10 ms
    t = np.arange(106 if closed else 105) * 0.01          # closed: the last sample repeats the first
    q = ref.evaluate_clinical_deg(t)[0]
    path = tmp_path / "cycle.csv"
    path.write_text("time_s,l_hip,l_knee,l_ankle,r_hip,r_knee,r_ankle\n" +
                    "".join(",".join(f"{x:.6f}" for x in (ti, *row)) + "\n" for ti, row in zip(t, q)))
    got, report = process_recording(path, one_cycle=True)
    assert got.period == pytest.approx(1.05, abs=1e-9)
    tt = np.linspace(0, 0.99, 50)
    err = np.abs(got.evaluate_clinical_deg(tt * got.period)[0] - ref.evaluate_clinical_deg(tt * ref.period)[0])
    assert err.max() < 1.0  # the same cycle, through the 8 Hz filter and an 8-harmonic fit
    assert main(["--trajectory", str(path), "--subject", "M01", "--trials", "2", "--controller", "ct",
                 "--out", str(tmp_path / "o"), "--no-figures", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["summaries"][0]["rmse_deg"] < 2


# ---------------------------------------------------------------- typed rows and improvement
def test_rows_and_summaries_are_typed(small):
    from exo_study.experiment import Summary, TrialRow
    from exo_study.metrics import MetricValues

    _, res = small
    assert all(isinstance(r, TrialRow) for r in res.rows)
    r = res.rows[0]
    assert isinstance(r.metrics, MetricValues) and len(r.offsets_deg) == 6
    d = r.to_dict()
    assert d["rmse_deg"] == r.metrics.rmse_deg == r["rmse_deg"]
    assert d["rmse_l_hip_deg"] == r.metrics.rmse_joint_deg[0]
    assert d["offset_r_ankle_deg"] == r.offsets_deg[5]
    s = summarize(res.rows)
    assert all(isinstance(x, Summary) for x in s)
    diverged = [r for r in res.rows if r.diverged]
    assert diverged and all(r.metrics is None and r.to_dict()["rmse_deg"] is None for r in diverged)


def test_improvement_of_means_is_the_papers_and_per_trial_is_separate(small):
    from exo_study.metrics import improvement_percent

    _, res = small
    assert round(float(improvement_percent(4.98, 0.31)), 1) == 93.8  # the paper's M01 0.4 m/s CT
    for s in summarize(res.rows):
        if s.mode != "sampled@1000Hz" or s.controller == "pd":
            continue
        pd = [x for x in summarize(res.rows) if (x.condition, x.mode, x.controller) == (s.condition, s.mode, "pd")][0]
        assert s.improvement_vs_pd_percent == pytest.approx((pd.rmse_deg - s.rmse_deg) / pd.rmse_deg * 100, rel=1e-12)
        per = [r.improvement_vs_pd_percent for r in res.rows
               if (r.condition, r.mode, r.controller) == (s.condition, s.mode, s.controller)]
        assert s.improvement_per_trial_mean_percent == pytest.approx(np.mean(per), rel=1e-12)
        assert s.improvement_per_trial_std_percent == pytest.approx(np.std(per, ddof=1), rel=1e-12)
        assert s.improvement_pairs == 4
        # the two statistics differ (a mean of ratios is not a ratio of means)
        assert s.improvement_vs_pd_percent != s.improvement_per_trial_mean_percent


def test_diverged_trials_are_counted_never_averaged():
    """Rows with some diverged trials: means over the completed ones, counted in the tables."""
    from dataclasses import replace

    from exo_study import report
    from exo_study.experiment import paired_improvements

    cond = (Condition("M01 (1.2 m/s)", ExoModel.from_subject("M01"), default_reference(1.2), speed_m_s=1.2),)
    rows = run_experiment(ExperimentSpec(conditions=cond, trials=4, controllers=("pd", "ct"))).rows
    # mark PD trial 1 and CT trial 3 diverged (as the runner would: no metrics)
    rows = [replace(r, diverged=True, diverged_at_s=0.1, metrics=None)
            if (r.controller, r.trial) in (("pd", 1), ("ct", 3)) else r for r in rows]
    rows = paired_improvements(rows)
    pd, ct = summarize(rows)
    assert (pd.trials, pd.diverged, pd.completed, ct.diverged) == (4, 1, 3, 1)
    ok = [r.rmse_deg for r in rows if r.controller == "ct" and not r.diverged]
    assert ct.rmse_deg == pytest.approx(np.mean(ok))
    assert ct.improvement_pairs == 2 and ct.pd_completed == 3  # trials 0 and 2 have both sides
    t6, t7 = report.table6_markdown([pd, ct]), report.table7_markdown([pd, ct])
    assert "(mean of 3 completed)" in t6 and "(PD over 3, CT over 3)" in t6
    assert "| 1/4 |" in t6 and "| 1/4 |" in t7
    assert "Diverged" in t6.splitlines()[2] and "Diverged" in t7.splitlines()[2]


def test_all_diverged_pd_gives_no_improvement(small):
    _, res = small
    ct = [s for s in summarize(res.rows) if s.mode == "sampled@100Hz" and s.controller == "ct"][0]
    pd = [s for s in summarize(res.rows) if s.mode == "sampled@100Hz" and s.controller == "pd"][0]
    assert pd.diverged == pd.trials == 4
    assert ct.improvement_vs_pd_percent is None and ct.improvement_per_trial_mean_percent is None
    assert ct.improvement_pairs == 0


def test_cli_records_the_reading(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["--subject", "M01", "--speed", "1.2", "--trials", "2", "--controller", "pd", "ct",
                 "--reference", "hold", "--reference-rate", "200", "--metrics-from", "10%",
                 "--out", str(out), "--no-figures", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["settings"]["reference_mode"] == "hold" and data["settings"]["metrics_from"] == ["10 %"]
    s = data["summaries"][1]
    assert (s["reference_mode"], s["reference_rate_hz"], s["metrics_from"], s["pd_g_gravity_sign"]) == \
        ("hold", 200.0, "10 %", 1.0)
    assert "improvement_per_trial_mean_percent" in s and "torque_rms_feedback_nm" in s
    rows = json.loads((out / "results.json").read_text())
    assert all(r["reference_mode"] == "hold" and r["metrics_from"] == "10 %" for r in rows)
    assert "Reading: reference hold@200Hz, metrics from 10 %" in (out / "table6.md").read_text()


# ---------------------------------------------------------------- bad input: one line, exit 2
def _one_line_error(capsys, *needles):
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


@pytest.mark.parametrize("args, needles", [
    (["--reference", "cubic"], ("--reference", "expected one of ['exact', 'hermite', 'hold', 'fd']", "got 'cubic'")),
    (["--reference-rate", "-5"], ("--reference-rate", "expected a finite number in (0, 20000] Hz", "got '-5'")),
    (["--reference-rate", "abc"], ("--reference-rate", "expected a finite number", "got 'abc'")),
    (["--reference-rate", "3"], ("--reference-rate", "whole number of nanoseconds", "got '3'")),
    (["--metrics-from", "soon"], ("--metrics-from", "expected seconds >= 0", "got 'soon'")),
    (["--metrics-from", "-0.1"], ("--metrics-from", "expected seconds >= 0", "got '-0.1'")),
    (["--metrics-from", "95%"], ("--metrics-from", "expected a start below 90 %", "got 95 %")),
    (["--metrics-from", "2"], ("metrics_from", "expected a start before the steady-state window", "got 2 s")),
    (["--pd-g-gravity-sign", "2"], ("--pd-g-gravity-sign", "expected +1 or -1", "got '2'")),
    (["--period", "1e-4", "--trajectory", "x.csv"], ("--period", "expected a gait cycle duration of 0.3-5 s", "got 0.0001")),
])
def test_cli_bad_option_values_are_one_line(tmp_path, capsys, args, needles):
    base = ["--subject", "M01", "--speed", "1.2", "--trials", "1", "--out", str(tmp_path / "o"), "--no-figures"]
    with pytest.raises(SystemExit) as exc:
        code = main(base + args)
        raise SystemExit(code)
    assert exc.value.code == 2
    _one_line_error(capsys, *needles)


def test_cli_out_is_checked_before_the_study(tmp_path, capsys, monkeypatch):
    import exo_study.experiment_cli as cli

    def no_study(*a, **k):
        raise AssertionError("the simulation must not start with a bad --out")

    monkeypatch.setattr(cli, "run_experiment", no_study)
    afile = tmp_path / "a_file"
    afile.write_text("x")
    for out, needle in ((afile, "expected a folder (or a path to create one), got the existing file"),
                        (afile / "sub", "is a file"),
                        (Path("/proc/exo_no_such_place/out"), "expected a writable folder")):
        assert main(["--subject", "M01", "--trials", "1", "--out", str(out)]) == 2
        _one_line_error(capsys, "exo-experiment: error: --out:", needle)


def test_cli_undecodable_trajectory_is_one_line(tmp_path, capsys):
    bad = tmp_path / "walk.csv"
    bad.write_bytes(b"time_s,l_hip\n\xff\xfe\x00\x81 garbage \xc3\x28\n" * 20)
    assert main(["--trajectory", str(bad), "--subject", "M01", "--trials", "1", "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, "exo-experiment: error:", "walk.csv")
    js = tmp_path / "ref.json"
    js.write_bytes(b"\xff\xfe{not json")
    assert main(["--trajectory", str(js), "--subject", "M01", "--trials", "1", "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, "exo-experiment: error:", "ref.json")
    assert main(["--trajectory", str(tmp_path), "--subject", "M01", "--trials", "1", "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, "expected a file or 'normative[@SPEED]', got the folder")


def test_cli_short_period_reference_is_refused(tmp_path, capsys):
    import json

    path = default_reference(1.2).save(tmp_path / "fast.json")
    doc = json.loads(path.read_text())
    doc["period_s"] = 1e-4                     # a file edited by hand (GaitReference refuses it)
    path.write_text(json.dumps(doc))
    assert main(["--trajectory", str(path), "--subject", "M01", "--trials", "1", "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, "period: expected a gait cycle duration of 0.3-5 s", "got 0.0001")


@pytest.mark.parametrize("engine", ["compiled", "numpy"])
def test_multi_cycle_trials_have_rows_per_cycle(engine):
    """--cycles (issue #22 item 5): one row per trial and cycle; cycle 0 is the one-cycle trial's
    row (the same simulation continued), each cycle's metrics are those of its own samples
    (floor(t / T) = c, recomputed here from the trace-free definition: cycle 1 from a run whose
    summary splits by cycle), pairing with PD by (cycle, trial), summaries per cycle."""
    cond = (Condition("M01 (1.2 m/s)", ExoModel.from_subject("M01"), default_reference(1.2), speed_m_s=1.2),)
    common = dict(conditions=cond, trials=2, seed=4, controllers=("pd", "adaptive"), engine=engine,
                  modes=(SimSettings("sampled", 1000.0),))
    one = run_experiment(ExperimentSpec(**common)).rows
    three = run_experiment(ExperimentSpec(**common, cycles=3)).rows
    assert len(three) == 3 * len(one)
    assert sorted({r.reading.cycle for r in three}) == [0, 1, 2] and all(r.reading.cycle is None for r in one)
    first = {(r["controller"], r["trial"]): r for r in three if r.reading.cycle == 0}
    for r in one:
        f = first[(r["controller"], r["trial"])]
        for k in ("rmse_deg", "max_error_deg", "torque_rms_nm", "torque_rms_feedback_nm"):
            assert f[k] == pytest.approx(r[k], rel=1e-12, abs=1e-12), k
    rows = {(r["controller"], r.reading.cycle, r["trial"]): r for r in three}
    # the adaptive law improves from cycle to cycle; PD's error is periodic after the first cycle
    for t in range(2):
        assert rows[("adaptive", 2, t)]["rmse_deg"] < rows[("adaptive", 0, t)]["rmse_deg"]
        assert rows[("pd", 2, t)]["rmse_deg"] == pytest.approx(rows[("pd", 1, t)]["rmse_deg"], rel=1e-3)
        # paired with the PD trial of the same cycle
        imp = rows[("adaptive", 1, t)]["improvement_vs_pd_percent"]
        want = (1 - rows[("adaptive", 1, t)]["rmse_deg"] / rows[("pd", 1, t)]["rmse_deg"]) * 100
        assert imp == pytest.approx(want, rel=1e-9)
    sums = summarize(three)
    assert len(sums) == 2 * 3 and {s.reading.cycle for s in sums} == {0, 1, 2}
    assert three[0].to_dict()["cycle"] == 0 and "cycle" not in one[0].to_dict()
    # the paper's numbers (its one-cycle protocol) beside cycle 0 only, and said so for the others
    from exo_study import report
    from exo_study.experiment_cli import per_reading

    text = per_reading(report.table6_markdown, sums)
    blocks = text.split("Reading: ")[1:]
    assert len(blocks) == 3 and [b.split("\n")[0].count("cycle") for b in blocks] == [1, 1, 1]
    with_paper = ["[brackets]: the paper's Table 6" in b for b in blocks]
    assert with_paper == [True, False, False], with_paper
    assert all("Cycle 1" in b or "Cycle 2" in b for b in blocks[1:]) and "Cycle 0" not in blocks[0]


def test_cycles_validated_and_on_the_cli(tmp_path, capsys):
    cond = (Condition("M01", ExoModel.from_subject("M01"), default_reference(1.2)),)
    for bad in (0, 1.5, True):
        with pytest.raises(ParameterError, match=rf"cycles: expected an integer >= 1 \(gait cycles per trial\), got {bad!r}"):
            ExperimentSpec(conditions=cond, cycles=bad)
    out = tmp_path / "o"
    assert main(["--subject", "M01", "--speed", "1.2", "--trials", "1", "--controller", "pd", "--cycles", "2",
                 "--out", str(out), "--no-figures", "--progress", "off"]) == 0
    import csv

    rows = list(csv.DictReader((out / "results.csv").open()))
    assert [r["cycle"] for r in rows] == ["0", "1"]
    t6 = (out / "table6.md").read_text()   # one table per cycle (each law's row per cycle)
    assert t6.count("| M01 (1.2 m/s) | PD |") == 2 and ", cycle 0" in t6 and ", cycle 1" in t6
