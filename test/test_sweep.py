"""Sweeps (issue #12 item 3): exo-experiment --sweep FILE.yaml on tiny designs.

The tidy table holds every trial of every point with its factor levels and equals the runner's
own rows for that point; points are written as they complete and a rerun resumes; a random design
is reproducible from its seed; a bad file is one line naming file, field, expected form and what
was found, before any simulation.
"""

import math
import textwrap
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from exo_study import sweep
from exo_sim.disturbances import Disturbances
from exo_study.experiment import run_experiment
from exo_study.experiment_cli import main

TINY = """\
design: grid
subjects: [M01]
speeds: [1.2]
controllers: [pd, ct]
trials: 2
factors:
  delay_periods: [0, 1]
  armature: [none, 0.05]
"""


def write(tmp_path: Path, text: str, name="s.yaml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def test_grid_sweep_table_figures_and_rows_equal_the_runner(tmp_path, capsys):
    f = write(tmp_path, TINY)
    out = tmp_path / "out"
    assert main(["--sweep", str(f), "--out", str(out), "--progress", "off"]) == 0
    msg = capsys.readouterr().out
    assert "4 points (0 resumed, 4 run; chunks: 0 resumed, 4 run)" in msg   # on a local Dask cluster (default)
    t = pq.read_table(out / "results.parquet").to_pydict()
    assert len(t["point"]) == 4 * 1 * 2 * 2              # points x conditions x laws x trials
    assert sorted(set(t["factor_delay_periods"])) == [0, 1]
    assert sorted(set(t["factor_armature"])) == ["0.05", "none"]
    assert {"rmse_deg", "torque_rms_nm", "delay_periods", "armature_l_ankle_kg_m2", "diverged"} <= set(t)
    # point 3 = delay 1, armature 0.05 on every joint: the same numbers as the runner itself
    spec = sweep.load_sweep(f)
    p = spec.points[3]
    assert dict(p.levels) == {"delay_periods": 1, "armature": 0.05}
    direct = run_experiment(sweep.point_spec(spec, p))
    assert direct.spec.disturbances == Disturbances(delay_periods=1, armature_kg_m2=(0.05,) * 6)
    mine = [i for i, pt in enumerate(t["point"]) if pt == 3]
    for i, r in zip(mine, direct.rows):
        assert (t["controller"][i], t["trial"][i]) == (r.controller, r.trial)
        assert t["rmse_deg"][i] == r.rmse_deg and t["torque_rms_nm"][i] == r.torque_rms_nm
        assert t["armature_l_hip_kg_m2"][i] == 0.05
    summary = (out / "summary.csv").read_text().splitlines()
    assert summary[0].startswith("point,condition,controller,trials,diverged,factor_delay_periods")
    assert len(summary) == 1 + 4 * 2
    for name in ("delay_periods", "armature"):
        assert (out / f"sweep_{name}.png").stat().st_size > 10_000


def test_points_are_written_as_they_complete_and_a_rerun_resumes(tmp_path, capsys):
    f = write(tmp_path, TINY)
    out = tmp_path / "out"
    spec = sweep.load_sweep(f)
    first = sweep.run_sweep(spec, out, figures=False)
    assert first.ran == 4 and len(list((out / "points").glob("point_*.parquet"))) == 4
    before = pq.read_table(out / "results.parquet")
    # a sweep killed after three points: the fourth file is missing, the rest are kept
    (out / "points" / "point_0002.parquet").unlink()
    (out / "results.parquet").unlink()
    again = sweep.run_sweep(spec, out, figures=False)
    assert (again.resumed, again.ran) == (3, 1)
    assert pq.read_table(out / "results.parquet").equals(before)
    # another sweep into the same folder is refused (not mixed)
    other = write(tmp_path, TINY.replace("trials: 2", "trials: 3"), "other.yaml")
    assert main(["--sweep", str(other), "--out", str(out)]) == 2
    assert "another sweep's results" in capsys.readouterr().err


def test_random_design_is_seeded_and_within_its_ranges(tmp_path):
    text = """\
    design: random
    samples: 6
    design_seed: 3
    subjects: [P01]
    controllers: [pd]
    trials: 1
    factors:
      delay_periods: {low: 0, high: 3}
      position_noise_sd_rad: {low: 1.0e-4, high: 1.0e-2, log: true}
      control_rate_hz: [500, 1000, 2000]
    """
    a = sweep.load_sweep(write(tmp_path, text))
    b = sweep.load_sweep(write(tmp_path, text, "same.yaml"))
    c = sweep.load_sweep(write(tmp_path, text.replace("design_seed: 3", "design_seed: 4"), "other.yaml"))
    assert [p.levels for p in a.points] == [p.levels for p in b.points]
    assert [p.levels for p in a.points] != [p.levels for p in c.points]
    for p in a.points:
        lv = dict(p.levels)
        assert isinstance(lv["delay_periods"], int) and 0 <= lv["delay_periods"] <= 3
        assert 1e-4 <= lv["position_noise_sd_rad"] <= 1e-2
        assert lv["control_rate_hz"] in (500.0, 1000.0, 2000.0)
    out = tmp_path / "out"
    res = sweep.run_sweep(a, out, figures=True)
    assert res.rows == 6
    assert (out / "sweep_position_noise_sd_rad.png").exists()


BAD = [
    ("trials: 0", "trials: expected an integer >= 1, got 0"),
    ("design: lattice", "design: expected grid or random, got 'lattice'"),
    ("colour: red", "colour: expected one of the keys"),
    ("controllers: [pd, lqr]", "controllers: expected a list of ['pd', 'pd_g', 'ct', 'adaptive', 'sliding_mode']"),
    ("law_settings: {adaptive_gain: 2}", "law_settings: expected keys among ['adaptive_armature_max_kg_m2'"),
    ("law_settings: [1]", "law_settings: expected a mapping of some of"),
    ("subjects: [Z99]", "subjects[0]: expected a preset"),
    ("factors: {delay: [1]}", "factors.delay: expected a factor name"),
    ("factors: {delay_periods: [0, -1]}", "factors.delay_periods[1]: expected whole numbers of control periods >= 0, got -1"),
    ("factors: {delay_periods: [0, 1.5]}", "factors.delay_periods[1]: expected a whole number, got 1.5"),
    ("factors: {position_noise_sd_rad: [a]}", "factors.position_noise_sd_rad[0]: expected standard deviations >= 0"),
    ("factors: {control_rate_hz: [150]}", "factors.control_rate_hz[0]: expected rates in 100..2000 Hz"),
    ("factors: {control_rate_hz: [5000]}", "factors.control_rate_hz[0]: expected rates in 100..2000 Hz"),
    ("factors: {armature: [titanium]}", "factors.armature[0]: expected a preset of config/actuators.yaml"),
    ("factors: {torque_bandwidth_hz: [0]}", "factors.torque_bandwidth_hz[0]: expected cutoffs > 0 Hz"),
    ("factors: {controller_random_mismatch_percent: [100]}",
     "factors.controller_random_mismatch_percent[0]: expected percentages >= 0 and < 100"),
    ("factors: {controller_length_scale: [0]}", "factors.controller_length_scale[0]: expected factors > 0"),
    ("factors: {velocity_estimate_cutoff_hz: [-5]}", "factors.velocity_estimate_cutoff_hz[0]: expected cutoffs > 0 Hz"),
    ("factors: {velocity_estimate_cutoff_hz: [50], velocity_noise_sd_rad_s: [0.01]}",
     "velocity"),
    ("factors: {delay_periods: 2}", "factors.delay_periods: expected a list of levels"),
    ("cycles: 0", "cycles: expected an integer >= 1, got 0"),
    ("factors: []", "factors: expected a mapping of one or more of"),
    ("factors: {delay_periods: [0]\n", "expected valid YAML, got a parse error at line"),
]


@pytest.mark.parametrize("change, message", BAD, ids=[b[0] for b in BAD])
def test_a_bad_file_is_one_line_before_any_simulation(tmp_path, capsys, monkeypatch, change, message):
    key = change.split(":")[0]
    lines = [ln for ln in TINY.splitlines() if not ln.startswith(key) and not (key == "factors" and ln.startswith("  "))]
    f = write(tmp_path, "\n".join(lines + [change]) + "\n")

    def no_simulation(*a, **k):  # pragma: no cover - the check must fail first
        raise AssertionError("a simulation started")
    monkeypatch.setattr(sweep, "run_experiment", no_simulation)
    out = tmp_path / "out"
    assert main(["--sweep", str(f), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith(f"exo-experiment: error: {f}: "), err
    assert message in err, err
    assert not (out / "points").exists() or not any((out / "points").iterdir())


def test_mismatch_and_velocity_estimate_factors_are_the_runners_settings(tmp_path):
    """The controller's model mismatch (scales, random per trial with mismatch_seed) and the
    velocity estimate as sweep factors: each point's spec is the runner's, and its rows equal
    the runner's own for that spec."""
    from exo_sim.mismatch import ModelMismatch

    f = write(tmp_path, """\
        design: grid
        subjects: [M01]
        speeds: [1.2]
        controllers: [ct]
        trials: 2
        mismatch_seed: 4
        factors:
          controller_random_mismatch_percent: [0, 20]
          controller_length_scale: [1.1]
          velocity_estimate_cutoff_hz: [.inf, 50]
        """)
    spec = sweep.load_sweep(f)
    assert len(spec.points) == 4 and spec.mismatch_seed == 4
    p = spec.points[3]
    assert dict(p.levels) == {"controller_random_mismatch_percent": 20.0, "controller_length_scale": 1.1,
                              "velocity_estimate_cutoff_hz": 50.0}
    ps = sweep.point_spec(spec, p)
    assert ps.model_mismatch == ModelMismatch(0.0, True, (1.0,) * 3, (1.1,) * 3, (1.0,) * 3, 20.0, 4)
    assert ps.disturbances == Disturbances(velocity_estimate=True, velocity_estimate_cutoff_hz=50.0)
    assert sweep.point_spec(spec, spec.points[0]).disturbances == Disturbances(
        velocity_estimate=True, velocity_estimate_cutoff_hz=math.inf)
    out = tmp_path / "out"
    assert main(["--sweep", str(f), "--out", str(out), "--progress", "off", "--serial", "--no-figures"]) == 0
    t = pq.read_table(out / "results.parquet").to_pydict()
    direct = run_experiment(ps)
    mine = [i for i, pt in enumerate(t["point"]) if pt == 3]
    assert len(mine) == len(direct.rows) == 2
    for i, r in zip(mine, direct.rows):
        assert t["rmse_deg"][i] == r.rmse_deg and t["torque_rms_nm"][i] == r.torque_rms_nm


def test_random_needs_samples_and_a_missing_file_is_named(tmp_path, capsys):
    f = write(tmp_path, TINY.replace("design: grid", "design: random"))
    assert main(["--sweep", str(f), "--out", str(tmp_path / "o")]) == 2
    assert "samples: expected the number of random points" in capsys.readouterr().err
    assert main(["--sweep", str(tmp_path / "nope.yaml"), "--out", str(tmp_path / "o")]) == 2
    assert "nope.yaml: expected a readable sweep file" in capsys.readouterr().err


def test_example_sweep_file_is_valid():
    spec = sweep.load_sweep(Path(__file__).resolve().parents[1] / "config" / "sweep_example.yaml")
    assert len(spec.points) == 18
    assert any(math.isinf(dict(p.levels)["torque_bandwidth_hz"]) for p in spec.points)
    assert np.isfinite([dict(p.levels)["delay_periods"] for p in spec.points]).all()


@pytest.mark.parametrize("path", sorted((Path(__file__).resolve().parents[1] / "config" / "robustness").glob("*.yaml")),
                         ids=lambda p: p.stem)
def test_robustness_sweep_files_are_valid(path):
    """make robustness's sweeps (config/robustness/*.yaml) pass the whole-file check, each one
    factor of interest (the figure make robustness copies) first."""
    spec = sweep.load_sweep(path)
    assert spec.controllers == ("pd", "pd_g", "ct") and spec.trials == 20 and len(spec.points) >= 4
    assert list(spec.factors)[0] in sweep.FACTORS


def test_multi_cycle_sweep_rows_and_summary_per_cycle(tmp_path, capsys):
    """A sweep file's ``cycles: N`` (issue #22 item 5): one row per trial and cycle, the runner's
    rows exactly, summary.csv per point, condition, law and cycle; the figures show the last cycle."""
    f = write(tmp_path, TINY.replace("trials: 2", "trials: 2\ncycles: 2").replace("armature: [none, 0.05]\n", ""))
    out = tmp_path / "out"
    assert main(["--sweep", str(f), "--out", str(out), "--progress", "off", "--serial"]) == 0
    t = pq.read_table(out / "results.parquet").to_pydict()
    assert len(t["point"]) == 2 * 2 * 2 * 2              # points x laws x cycles x trials
    spec = sweep.load_sweep(f)
    assert spec.cycles == 2
    direct = run_experiment(sweep.point_spec(spec, spec.points[1]))
    mine = [i for i, pt in enumerate(t["point"]) if pt == 1]
    for i, r in zip(mine, direct.rows):
        assert (t["controller"][i], t["trial"][i], t["cycle"][i]) == (r.controller, r.trial, r.reading.cycle)
        assert t["rmse_deg"][i] == r.rmse_deg
    summary = (out / "summary.csv").read_text().splitlines()
    assert summary[0].split(",")[:6] == ["point", "condition", "controller", "trials", "diverged", "cycle"]
    assert len(summary) == 1 + 2 * 2 * 2
    assert (out / "sweep_delay_periods.png").stat().st_size > 10_000
