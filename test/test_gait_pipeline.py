"""The pipeline end to end: synthetic known answers, bad input, and every shared real file."""

import json
from pathlib import Path

import numpy as np
import pytest

from exo_dynamics.joints import JOINT_NAMES
from exo_gait_player.cli import main
from exo_gait_player.default import default_reference
from exo_gait_player.errors import GaitDataError, ParameterError
from exo_gait_player.events import detect_heel_strikes, match_events, segment_lengths
from exo_gait_player.pipeline import process, process_recording
from exo_gait_player.plotting import plot_ensemble
from exo_gait_player.readers import write_csv
from exo_gait_player.reference import GaitReference
from exo_gait_player.synthetic import synthetic_recording

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "gait"
needs_shared = pytest.mark.skipif(not SHARED.is_dir(), reason=f"shared gait data not found at {SHARED} "
                                  "(test data kept outside the repository)")


@pytest.fixture(scope="module")
def truth():
    return default_reference(1.2)


@pytest.fixture(scope="module")
def noisy(truth):
    return synthetic_recording(truth, n_cycles=6.6, fs=100.0, noise_deg=0.5, seed=11)


def test_recovers_the_cycle_from_a_noisy_recording(truth, noisy):
    ref, rep = process(noisy)
    assert rep.n_accepted == 6
    assert ref.period == pytest.approx(truth.period, abs=1e-9)
    t = np.linspace(0, truth.period, 300, endpoint=False)
    q0, qd0, qdd0 = truth.evaluate(t)
    q1, qd1, qdd1 = ref.evaluate(t)
    assert np.degrees(np.max(np.abs(q1 - q0))) < 1.0
    # accelerations: the filtered, averaged, fitted reference is close to the truth; the raw
    # finite difference of the same data is an order of magnitude off
    peak_true = np.degrees(np.max(np.abs(qdd0), axis=0))
    peak_ref = np.array([rep.peak_qdd["reference_deg_s2"][j] for j in JOINT_NAMES])
    peak_raw = np.array([rep.peak_qdd["raw_fd_deg_s2"][j] for j in JOINT_NAMES])
    assert np.all(np.abs(peak_ref - peak_true) < 0.25 * peak_true)
    assert np.all(peak_raw > 3 * peak_true)
    statuses = [c["status"] for c in rep.cycles]
    assert statuses[0] == "partial" and statuses[-1] == "partial"
    assert rep.sampling["sample_rate_hz"] == pytest.approx(100.0)
    assert ref.sd_cycle_deg is not None and np.all(ref.sd_cycle_deg < 1.5)
    assert ref.pelvis_y(0.0) is not None
    y, _, _ = ref.pelvis_y(np.linspace(0, ref.period, 50))
    assert np.ptp(y) == pytest.approx(0.04, rel=0.1)


def test_rejects_duration_and_shape_outliers_with_reasons(truth, noisy):
    ev = {k: v.copy() for k, v in noisy.events_s.items()}
    ev["r_hs"][2] += 0.3 * truth.period       # cycle 2 too long, cycle 3 too short
    ang = noisy.angles_deg.copy()
    r0, r1 = noisy.events_s["r_hs"][4], noisy.events_s["r_hs"][5]
    sel = (noisy.time_s > r0) & (noisy.time_s < r1)
    ang[sel, 4] += 20 * np.sin(np.pi * (noisy.time_s[sel] - r0) / (r1 - r0))  # a distorted knee
    rec = noisy.with_changes(events_s=ev, angles_deg=ang)
    ref, rep = process(rec)
    rej = [c for c in rep.cycles if c["status"] == "rejected"]
    reasons = " | ".join(c["reason"] for c in rej)
    assert len(rej) == 3, reasons
    assert reasons.count("duration") == 2
    assert "shape outlier: r_knee" in reasons
    assert rep.n_accepted == 3
    assert ref.n_cycles == 3


def test_kinematic_events_when_the_file_has_none(truth, noisy):
    rec = noisy.with_changes(events_s={})
    ref, rep = process(rec)
    assert rep.events["used"] == "kinematic"
    assert rep.n_accepted >= 5
    assert ref.period == pytest.approx(truth.period, rel=0.01)


def test_detector_is_sub_sample_and_shift_equivariant(truth):
    a = synthetic_recording(truth, n_cycles=3.5, fs=60.0, t0=0.3, pelvis_amplitude_m=None)
    b = synthetic_recording(truth, n_cycles=3.5, fs=60.0, t0=0.3 + 0.0043, pelvis_amplitude_m=None)
    kw = dict(segment_lengths_m=segment_lengths(height_m=1.75)[0])
    for method in ("foot_pitch", "ankle_anterior"):
        ta, _ = detect_heel_strikes(a.time_s, a.angles_deg, "r", method=method, **kw)
        tb, _ = detect_heel_strikes(b.time_s, b.angles_deg, "r", method=method, **kw)
        assert ta.size == tb.size >= 3
        np.testing.assert_allclose(tb - ta, 0.0043, atol=0.0015)  # a quarter of a 60 Hz sample


def test_segment_lengths_from_subject_height_and_overrides():
    lengths, note = segment_lengths("M01")
    assert lengths[4:6] == (0.456, 0.403) and "M01" in note
    lengths, note = segment_lengths(height_m=2.0, shank_length_m=0.5)
    assert lengths[1] == pytest.approx(0.49) and lengths[2] == lengths[5] == 0.5
    with pytest.raises(ParameterError, match="height_m"):
        segment_lengths(height_m=3.0)


def test_match_events():
    pairs, extra = match_events([1.0, 2.0, 3.0], [1.01, 2.3, 2.98, 5.0], tolerance_s=0.1)
    assert [p["difference_ms"] for p in pairs][0] == pytest.approx(10.0)
    assert pairs[1]["detected_s"] is None
    assert pairs[2]["difference_ms"] == pytest.approx(-20.0)
    assert extra == [2.3, 5.0]


def test_long_gap_is_rejected(noisy):
    ang = noisy.angles_deg.copy()
    ang[200:240, 2] = np.nan
    with pytest.raises(GaitDataError, match=r"trial.csv: l_ankle: expected NaN gaps of at most 0.1 s"):
        process(noisy.with_changes(angles_deg=ang, path="trial.csv"))
    ang[200:240, 2] = noisy.angles_deg[200:240, 2]
    ang[300:305, 2] = np.nan
    ref, rep = process(noisy.with_changes(angles_deg=ang))
    assert rep.gaps_filled["l_ankle"] == 5


def test_too_few_cycles(truth):
    short = synthetic_recording(truth, n_cycles=0.8, fs=100.0, path="short.csv")
    with pytest.raises(GaitDataError, match=r"short.csv: cycles: expected at least 1 complete accepted cycle"):
        process(short)
    two = synthetic_recording(truth, n_cycles=2.5, fs=100.0, path="two.csv")
    with pytest.raises(GaitDataError, match=r"two.csv: cycles: expected at least 3 .* got 2"):
        process(two, min_cycles=3)


def test_sample_rate_too_low(truth):
    slow = synthetic_recording(truth, n_cycles=4, fs=15.0, path="slow.csv")
    with pytest.raises(GaitDataError, match="slow.csv: sample rate: expected more than 2 x cutoff_hz = 16 Hz"):
        process(slow)
    ref, _ = process(slow, cutoff_hz=5.0)  # a lower cut-off is possible, and recorded
    assert ref.settings["cutoff_hz"] == 5.0


def test_time_normalised_input_needs_a_period(truth):
    rec = synthetic_recording(truth, n_cycles=1.0, fs=100.0, t0=0.0, pelvis_amplitude_m=None)
    t = (rec.time_s - rec.time_s[0]) / truth.period
    norm = rec.with_changes(time_s=t, events_s={"r_hs": np.array([0.0, t[-1]])},
                            metadata={**rec.metadata, "time_is_normalized": True}, path="mean.csv")
    with pytest.raises(GaitDataError, match="mean.csv: time_s: expected time in seconds, got time normalised"):
        process(norm)
    ref, rep = process(norm, period_s=1.1)
    assert ref.period == pytest.approx(1.1)
    assert ref.settings["edge_applied"] == "periodic"
    s = np.linspace(0, 1, 50, endpoint=False)
    np.testing.assert_allclose(ref.evaluate_clinical_deg(s * 1.1)[0],
                               truth.evaluate_clinical_deg(s * truth.period)[0], atol=1.0)


def test_bad_options(noisy):
    with pytest.raises(ParameterError, match="options: expected names among"):
        process(noisy, cutof_hz=8)
    with pytest.raises(ParameterError, match="n_harmonics"):
        process(noisy, n_harmonics=0)
    with pytest.raises(ParameterError, match="events"):
        process(noisy, events="markers")


def test_cli_process_writes_reference_plot_and_report(tmp_path, noisy):
    csv = write_csv(noisy, tmp_path / "trial.csv")
    out, fig, rpt = tmp_path / "ref.json", tmp_path / "fig.png", tmp_path / "report.json"
    assert main(["process", str(csv), "--out", str(out), "--plot", str(fig), "--report", str(rpt),
                 "--harmonics", "7"]) == 0
    ref = GaitReference.load(out)
    assert ref.n_harmonics == 7 and ref.n_cycles == 6
    assert fig.stat().st_size > 10_000
    assert json.loads(rpt.read_text())["n_accepted"] == 6
    assert main(["process", str(tmp_path / "missing.csv"), "--out", str(out)]) == 2
    assert main(["process", str(csv), "--out", str(out), "--harmonics", "0"]) == 1
    assert main(["default", "--speed", "1.3", "--out", str(tmp_path / "d.json")]) == 0
    assert main(["default", "--speed", "0.5", "--out", str(tmp_path / "d.json")]) == 1


def test_plot_of_the_default_model(tmp_path):
    p = plot_ensemble(default_reference(), tmp_path / "model.png")
    assert p.stat().st_size > 10_000


# ------------------------------------------------------------------ the shared real files

REAL = {
    # file stem: (the file's events come from force plates, expected accepted cycles). The g10dof
    # events are marker-based (Zeni), which fire 18-30 ms before the plates: the detector is
    # measured against force plates (test_gait_grf.py), not against them.
    "opensim_subject01_1.13ms-treadmill-g10dof": (False, 1),
    "opensim_subject01_1.13ms-treadmill-g2392": (False, 1),
    "rajagopal2016_subject11noload_1.26ms-overground": (True, 1),
}
SCHWARTZ = ["veryslow", "slow", "free", "fast", "veryfast"]


@needs_shared
@pytest.mark.parametrize("stem", sorted(REAL))
def test_shared_recordings_process(stem, tmp_path):
    plate_events, n_cycles = REAL[stem]
    ref, rep = process_recording(SHARED / f"{stem}.csv")
    assert rep.n_accepted == n_cycles
    assert rep.events["used"] == "file"
    # the kinematic detector finds every file event, within 20 ms of the force-plate ones
    assert rep.events["missed"] == 0
    if plate_events:
        assert rep.events["max_abs_difference_ms"] <= 20.0, rep.format_text()
    # peak |qdd_d|: physiological (below 200 rad/s^2), no larger than the filtered finite difference
    # of the same data allows, and below the unfiltered finite difference
    for j in JOINT_NAMES:
        p_ref = rep.peak_qdd["reference_deg_s2"][j]
        assert rep.peak_qdd["reference_rad_s2"][j] < 200.0
        assert p_ref < 1.25 * rep.peak_qdd["filtered_fd_deg_s2"][j]
        assert p_ref < rep.peak_qdd["raw_fd_deg_s2"][j]
    assert 1.0 < ref.period < 1.3
    assert ref.pelvis_y(0.0) is not None
    assert GaitReference.load(ref.save(tmp_path / "r.json")) == ref


@needs_shared
@pytest.mark.parametrize("speed", SCHWARTZ)
def test_shared_normalised_mean_cycles(speed):
    f = SHARED / f"schwartz2008_childrenmean_{speed}.csv"
    with pytest.raises(GaitDataError, match="time normalised to one gait cycle"):
        process_recording(f)
    ref, rep = process_recording(f, period_s=1.1)
    assert rep.n_accepted == 1 and ref.period == pytest.approx(1.1)
    assert rep.sampling["time_normalized_input"]
    # an already averaged curve: filtering and fitting change it by little
    assert max(rep.fit["residual_max_deg"].values()) < 1.0
