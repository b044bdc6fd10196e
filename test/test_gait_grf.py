"""Force-plate gait events (issue #13): readers, threshold crossings, pairing with the feet, the
pipeline's use of them, and the kinematic detector measured against every shared plate event."""

import json

import numpy as np
import pytest

from exo_gait_player.cli import main
from exo_gait_player.default import default_reference
from exo_gait_player.errors import GaitDataError
from exo_gait_player.events import (HS_ERROR_MS, HS_OFFSET_S, detect_heel_strikes, match_events,
                                    segment_lengths)
from exo_gait_player.grf import (FootAssignment, Side, force_plate_events, read_grf, read_grf_c3d,
                                 read_grf_mot, threshold_contacts)
from exo_gait_player.pipeline import (fill_channel_gaps, lowpass_channels, process, process_recording,
                                      time_in_seconds, to_uniform_grid, _check_settings)
from exo_gait_player.readers import read_recording, write_csv
from exo_gait_player.reference import GaitReference
from exo_gait_player.synthetic import synthetic_recording
from gait_files import trapezoid, write_c3d, write_external_loads, write_storage

THR, RISE, PEAK = 20.0, 0.2, 800.0
LAG = RISE * THR / PEAK  # a trapezoid contact crosses the threshold this long after its start


# ------------------------------------------------------------------ threshold crossings

def test_crossings_are_exact_on_forces_linear_between_samples(rng):
    """Contacts at random (off-sample) times, linear ramps: the interpolated crossings are exact;
    edge contacts, a spike, a dropout and a low edge run follow the documented rules."""
    fs = 600.0
    t = np.arange(int(4.0 * fs)) / fs
    on = np.array([0.4, 1.6, 2.8]) + rng.uniform(0, 1 / fs, 3)
    off = on + 0.7 + rng.uniform(0, 1 / fs, 3)
    f = sum(trapezoid(t, a, b, rise_s=RISE, peak=PEAK) for a, b in zip(on, off))
    e0 = 0.3 + 1 / (3 * fs)
    f += PEAK * np.clip((e0 - t) / RISE, 0, 1)          # loaded at the start: a toe-off only
    f[int(1.35 * fs)] = 300.0                            # a 1-sample spike between contacts: noise
    k = int(2.0 * fs)
    f[k:k + 3] = 5.0                                     # a 5 ms dropout inside a contact: bridged
    f += trapezoid(t, 3.9, 4.6, rise_s=RISE, peak=PEAK)  # still loading at the end: a heel strike only
    contacts = threshold_contacts(t, f, threshold_n=THR, min_contact_s=0.05, min_swing_s=0.1)
    assert len(contacts) == 5
    first, *middle, last = contacts
    assert first.on_s is None and first.off_s == pytest.approx(e0 - LAG, abs=1e-12)
    for c, a, b in zip(middle, on, off):
        assert c.on_s == pytest.approx(a + LAG, abs=1e-12)
        assert c.off_s == pytest.approx(b - LAG, abs=1e-12)
        assert c.peak_n == pytest.approx(PEAK) and c.loading_rate_n_s == pytest.approx(PEAK / RISE)
        assert a - 1 / fs < c.rise_start_s <= a + 0.1 * LAG  # the last sample <= 2 N before it
    assert last.on_s == pytest.approx(3.9 + LAG, abs=1e-12) and last.off_s is None
    # a run cut by the end whose force stays low is not taken for a contact
    low = np.where(t > 3.98, 60.0, 0.0)
    assert threshold_contacts(t, low, threshold_n=THR) == []
    assert len(threshold_contacts(t, low * 2, threshold_n=THR)) == 1  # 120 N >= 5 x 20 N


@pytest.mark.parametrize("fs", [100.0, 1000.0])
def test_crossing_of_a_curved_force_is_within_the_interpolation_bound(fs):
    """A sine contact (not linear between samples): the error of the interpolated crossing is
    below the linear-interpolation bound dt^2 max|f''| / (8 f') at the crossing."""
    on_true, T = 0.31234, 0.6
    t = np.arange(int(1.5 * fs)) / fs
    # a sine clipped at -50 N, far below the threshold: smooth around both crossings
    f = np.maximum(PEAK * np.sin(np.pi * (t - on_true) / T), -50.0)
    c, = threshold_contacts(t, f, threshold_n=THR)
    s = on_true + T / np.pi * np.arcsin(THR / PEAK)                 # exact crossing
    slope = PEAK * np.pi / T * np.cos(np.arcsin(THR / PEAK))
    bound = (1 / fs) ** 2 * PEAK * (np.pi / T) ** 2 / 8 / slope
    assert abs(c.on_s - s) <= bound + 1e-12
    assert abs(c.off_s - (on_true + T - (s - on_true))) <= bound + 1e-12


# ------------------------------------------------------------------ readers

def _forces(tmp_path, labels_fz, fs=500.0):
    t = np.arange(int(2.4 * fs)) / fs
    r = trapezoid(t, 0.2, 0.9) + trapezoid(t, 1.3, 2.0)
    l = trapezoid(t, 0.75, 1.45)
    cols = [t]
    for lab in labels_fz[1:]:
        if lab.endswith("vy") and ("r" in lab.split("_") or lab.startswith("ground_force_vy")):
            cols.append(r)
        elif lab.endswith("vy"):
            cols.append(l)
        else:
            cols.append(np.zeros_like(t))
    p = write_storage(tmp_path / "f.mot", labels_fz, cols)
    return p, t


def test_mot_with_external_loads_xml_the_xml_wins(tmp_path):
    labels = ["time", "ground_force_vx", "ground_force_vy", "1_ground_force_vx", "1_ground_force_vy",
              "ground_torque_x"]
    p, _ = _forces(tmp_path, labels)
    # the xml says the unprefixed columns are the LEFT foot's: it wins over any naming habit
    x = write_external_loads(tmp_path / "f.xml", [("a", "calcn_l", "ground_force_v"),
                                                  ("b", "toes_r", "1_ground_force_v")])
    g = read_grf_mot(p)  # f.xml beside f.mot is found
    assert g.assignment is FootAssignment.EXTERNAL_LOADS and g.metadata["xml"] == str(x)
    sides = {c.side: c.columns for c in g.channels}
    assert sides == {Side.LEFT: ("ground_force_vy",), Side.RIGHT: ("1_ground_force_vy",)}
    ev = force_plate_events(g)
    np.testing.assert_allclose(ev.times("l", "hs"), [0.2 + LAG, 1.3 + LAG], atol=1e-12)
    np.testing.assert_allclose(ev.times("r", "hs"), [0.75 + LAG], atol=1e-12)
    # without the xml: plates, not assigned
    assert read_grf_mot(p, xml=False).assignment is FootAssignment.KINEMATIC_PAIRING


def test_mot_column_name_rule(tmp_path):
    p, _ = _forces(tmp_path, ["time", "ground_force_r_vx", "ground_force_r_vy", "ground_force_l_vy"])
    g = read_grf(p)
    assert g.assignment is FootAssignment.COLUMN_NAMES
    ev = force_plate_events(g)
    np.testing.assert_allclose(ev.times("r", "hs"), [0.2 + LAG, 1.3 + LAG], atol=1e-12)
    np.testing.assert_allclose(ev.times("r", "to"), [0.9 - LAG, 2.0 - LAG], atol=1e-12)
    np.testing.assert_allclose(ev.times("l", "hs"), [0.75 + LAG], atol=1e-12)
    # forces written as the force on the plate (negative while loaded) are flipped, and say so
    d = np.loadtxt(p, skiprows=7)
    q = write_storage(tmp_path / "neg.mot", ["time", "ground_force_r_vy", "ground_force_l_vy"],
                      [d[:, 0], -d[:, 2], -d[:, 3]])
    g2 = read_grf(q)
    assert g2.metadata["signs"] == {"right": -1.0, "left": -1.0}
    np.testing.assert_allclose(force_plate_events(g2).times("r", "hs"), ev.times("r", "hs"), atol=1e-12)


@pytest.mark.parametrize("case,match", [
    ("mixed", r"f.mot: columns: expected vertical force columns that all name a foot"),
    ("none", r"f.mot: columns: expected vertical force columns"),
    ("kn", r"f.mot: vertical force: expected forces in newtons with a largest vertical force of 100-20000 N "
           r"\(.*\), got a largest vertical force of 0.8 over right, left"),
    ("xml_column", r"f.mot: columns: expected the column 'other_vy' that f.xml names"),
    ("xml_body", r"f.xml: ExternalForce 'a': applied_to_body: expected a foot body of one side"),
    ("xml_frame", r"f.xml: ExternalForce 'a': force_expressed_in_body: expected 'ground'"),
    ("xml_broken", r"f.xml: file: expected an OpenSim ExternalLoads XML file .*, got malformed XML"),
    ("xml_other", r"f.xml: ExternalLoads: expected an OpenSim ExternalLoads XML file .*, got no <ExternalLoads> "
                  r"element \(root <OpenSimDocument>\)"),
])
def test_grf_reader_errors(tmp_path, case, match):
    labels = {"mixed": ["time", "ground_force_r_vy", "1_ground_force_vy"],
              "none": ["time", "ground_torque_x", "pelvis_tx"]}.get(case, ["time", "ground_force_r_vy",
                                                                            "ground_force_l_vy"])
    p, t = _forces(tmp_path, labels)
    xml = None
    if case == "kn":
        d = np.loadtxt(p, skiprows=7)
        p = write_storage(p, labels, [d[:, 0], d[:, 1] / 1000, d[:, 2] / 1000])
    elif case.startswith("xml"):
        xml = tmp_path / "f.xml"
        body, ident, frame = "calcn_r", "ground_force_r_v", "ground"
        if case == "xml_column":
            ident = "other_v"
        if case == "xml_body":
            body = "pelvis"
        if case == "xml_frame":
            frame = "calcn_r"
        write_external_loads(xml, [("a", body, ident, frame)])
        if case == "xml_broken":
            xml.write_text(xml.read_text()[:-40])
        if case == "xml_other":
            xml.write_text("<OpenSimDocument><Model name='m'/></OpenSimDocument>")
    with pytest.raises(GaitDataError, match=match):
        read_grf(p, xml=xml)


# ------------------------------------------------------------------ C3D force platforms

@pytest.fixture(scope="module")
def walk():
    return synthetic_recording(default_reference(1.2), n_cycles=3.3, fs=100.0, t0=0.3)


def _plate_c3d(path, walk, analog_ratio=10):
    ta = np.arange(walk.n_samples * analog_ratio) / (100.0 * analog_ratio)
    r, l = walk.events_s["r_hs"], walk.events_s["l_hs"]
    on = {"r1": r[1] - 0.0043, "r2": r[2] + 0.0011, "l1": l[1] + 0.0017}
    p1 = trapezoid(ta, on["r1"], on["r1"] + 0.62) + trapezoid(ta, on["r2"], on["r2"] + 0.6)
    p2 = trapezoid(ta, on["l1"], on["l1"] + 0.63)
    write_c3d(path, walk, plates=[p1, p2], analog_ratio=analog_ratio)
    return {k: v + LAG for k, v in on.items()}


def test_c3d_force_platforms_reader(tmp_path, walk):
    p = tmp_path / "plates.c3d"
    truth = _plate_c3d(p, walk)
    g = read_grf_c3d(p)
    assert g.assignment is FootAssignment.KINEMATIC_PAIRING and len(g.channels) == 2
    assert g.sample_rate_hz == pytest.approx(1000.0)
    assert g.metadata["signs"] == {"plate 1": 1.0, "plate 2": 1.0}  # ezc3d gives the reaction
    ev = force_plate_events(g)
    ons = sorted(c.on_s for c in ev.contacts)
    # float32 analog storage: the crossings are exact to ~1e-8 s
    np.testing.assert_allclose(ons, sorted(truth.values()), atol=1e-8)
    assert all(c.side is None for c in ev.contacts)  # no kinematics given: not paired


def test_c3d_with_force_platforms_is_paired_and_used_automatically(tmp_path, walk):
    p = tmp_path / "plates.c3d"
    truth = _plate_c3d(p, walk)
    ref, rep = process_recording(p)
    ev = rep.events
    assert ev["used"] == "force_plates+kinematic"
    fp = ev["force_plates"]
    assert fp["assignment"] == "kinematic_pairing"
    np.testing.assert_allclose(fp["events_s"]["r_hs"], [truth["r1"], truth["r2"]], atol=1e-8)
    np.testing.assert_allclose(fp["events_s"]["l_hs"], [truth["l1"]], atol=1e-8)
    assert all(c["pairing"].startswith("kinematic heel strike") for c in fp["contacts"])
    # the cycles between the two plate heel strikes start and end exactly there
    starts = np.array([c["start_s"] for c in rep.cycles])
    assert np.min(np.abs(starts - truth["r1"])) < 1e-8 and np.min(np.abs(starts - truth["r2"])) < 1e-8
    np.testing.assert_allclose(fp["used_s"], [truth["r1"], truth["r2"]], atol=1e-8)
    assert len(fp["kinematic_filled_s"]) == 2
    assert set(ref.settings["events_expected_error"]) == {"force_plates", "kinematic"}
    # events="file": the file's EVENT group, plates ignored
    _, rep2 = process_recording(p, events="file")
    assert rep2.events["used"] == "file" and rep2.events["force_plates"] is None


def test_force_plates_only_and_too_few(tmp_path, walk):
    p = tmp_path / "plates.c3d"
    truth = _plate_c3d(p, walk)
    ref, rep = process_recording(p, events="force_plates")
    assert rep.events["used"] == "force_plates" and rep.n_accepted == 1
    assert ref.period == pytest.approx(truth["r2"] - truth["r1"], abs=1e-8)
    ev = {k: v for k, v in walk.events_s.items()}
    one = walk.with_changes(events_s=ev)
    g = read_grf_c3d(p)
    only_left = g.__class__(g.time_s, g.channels[1:], g.assignment, g.path, g.metadata)
    with pytest.raises(GaitDataError, match=r"plates.c3d: force plates: expected at least 2 right heel strikes "
                                            r"on the force plates .*, got 0"):
        process(one, grf=only_left, events="force_plates")
    shifted = g.__class__(g.time_s + 100.0, g.channels, g.assignment, g.path, g.metadata)
    with pytest.raises(GaitDataError, match=r"plates.c3d: time: expected forces on the recording's time base "
                                            r"\(<memory>: 0.000-3.760 s\), got 100.000-103.769 s: no overlap"):
        process(one, grf=shifted)


# ------------------------------------------------------------------ the shared trials

TRIALS = {  # name: (kinematics stem, force file)
    "subject01/g10dof": ("opensim_subject01_1.13ms-treadmill-g10dof", "grf/opensim_subject01_walk_grf.mot"),
    "subject01/g2392": ("opensim_subject01_1.13ms-treadmill-g2392", "grf/opensim_subject01_walk_grf.mot"),
    "rajagopal/subject11": ("rajagopal2016_subject11noload_1.26ms-overground",
                            "grf/rajagopal2016_subject11noload_grf_walk.mot"),
}


def test_shared_force_files_events(shared_gait):
    s01 = force_plate_events(read_grf(shared_gait / "grf/opensim_subject01_walk_grf.mot"))
    raj = force_plate_events(read_grf(shared_gait / "grf/rajagopal2016_subject11noload_grf_walk.mot"))
    assert s01.assignment is FootAssignment.EXTERNAL_LOADS and raj.assignment is FootAssignment.COLUMN_NAMES
    assert s01.sample_rate_hz == pytest.approx(600.0, rel=1e-3) and raj.sample_rate_hz == pytest.approx(2000.0)
    expect = {  # counts and times (s, 1 ms) of the heel strikes and toe-offs on the plates
        id(s01): {"r_hs": [0.618, 1.852], "l_hs": [1.245, 2.459], "r_to": [0.165, 1.409], "l_to": [0.788, 2.017]},
        id(raj): {"r_hs": [0.268, 1.412], "l_hs": [0.836], "r_to": [1.023, 2.167], "l_to": [1.589]},
    }
    for ev in (s01, raj):
        got = ev.events_s()
        for k, v in expect[id(ev)].items():
            np.testing.assert_allclose(got[k], v, atol=0.001, err_msg=k)
        # sane walking: stance 0.6-0.85 s, the feet alternate
        for c in ev.contacts:
            if c.on_s is not None and c.off_s is not None:
                assert 0.6 < c.off_s - c.on_s < 0.85
        hs = sorted((t, s) for s in "rl" for t in ev.times(s, "hs"))
        assert all(a[1] != b[1] for a, b in zip(hs, hs[1:]))
    # the recorded forces rise slowly: 15-24 ms from 2 N to the 20 N threshold (docs)
    rise = [1000 * (c.on_s - c.rise_start_s) for ev in (s01, raj) for c in ev.contacts if c.on_s is not None]
    assert 15.0 < min(rise) and max(rise) < 24.0
    assert s01.rise_to_threshold_ms() == pytest.approx(21.0, abs=0.05)
    assert raj.rise_to_threshold_ms() == pytest.approx(20.0, abs=0.05)
    # the subject01 file starts with both feet loaded (no heel strike there) and ends loading
    assert [c.on_s is None for c in s01.contacts[:2]] == [True, True]
    # the Rajagopal CSV's own events are these plate events rounded to its 100 Hz samples
    sc = json.loads((shared_gait / "rajagopal2016_subject11noload_1.26ms-overground.json").read_text())
    for k in ("r_hs", "l_hs", "r_to", "l_to"):
        np.testing.assert_allclose(sc["events_s"][k], raj.events_s()[k], atol=0.005)


def test_shared_kinematic_pairing_reproduces_the_external_loads_xml(shared_gait):
    csv = shared_gait / "opensim_subject01_1.13ms-treadmill-g10dof.csv"
    mot = shared_gait / "grf/opensim_subject01_walk_grf.mot"
    _, rep_xml = process_recording(csv, grf=mot)
    _, rep_pair = process_recording(csv, grf=read_grf_mot(mot, xml=False))
    a, b = rep_xml.events["force_plates"], rep_pair.events["force_plates"]
    assert a["assignment"] == "external_loads_xml" and b["assignment"] == "kinematic_pairing"
    assert b["events_s"] == a["events_s"]
    assert all(c["pairing"].startswith("kinematic") for c in b["contacts"])


def _detector_errors(shared_gait, method, offset_s=None):
    """(trial, side, plate time, detected - plate ms or None) for every plate heel strike."""
    rows = []
    for name, (stem, force) in TRIALS.items():
        rec = read_recording(shared_gait / f"{stem}.csv")
        S = _check_settings({})
        base = time_in_seconds(rec, S, [])
        smp = to_uniform_grid(rec, base.time_s, S, [])
        fil = lowpass_channels(fill_channel_gaps(smp, S, rec.path, []).channels, smp.fs_hz, S, base.edge, rec.path)
        lengths, _ = segment_lengths(height_m=rec.metadata["sidecar"].get("subject", {}).get("height_m"))
        plates = force_plate_events(read_grf(shared_gait / force))
        for side in ("r", "l"):
            det, _ = detect_heel_strikes(smp.grid_s, fil.angles_deg, side, method=method, segment_lengths_m=lengths,
                                         pelvis_tilt_deg=fil.pelvis_tilt_deg, offset_s=offset_s)
            ref = plates.times(side, "hs")
            ref = ref[(ref >= smp.grid_s[0]) & (ref <= smp.grid_s[-1])]
            for p in match_events(ref, det, 0.2)[0]:
                rows.append((name, side, p["reference_s"], p["difference_ms"]))
    return rows


@pytest.mark.parametrize("method", ["ankle_anterior", "foot_pitch"])
def test_detector_against_every_shared_force_plate_heel_strike(shared_gait, method):
    rows = _detector_errors(shared_gait, method)
    assert len(rows) == 11 and all(r[3] is not None for r in rows)  # every plate event found
    e = np.array([r[3] for r in rows])
    assert np.max(np.abs(e)) <= 20.0, rows  # the goal: every kinematic heel strike within 20 ms
    # the documented numbers (docs/gait_pipeline.md, events.HS_ERROR_MS) are these
    doc = HS_ERROR_MS[method]
    assert doc["n"] == e.size and doc["events"] == len({(r[0].split("/")[0], r[2]) for r in rows})
    assert doc["mean"] == pytest.approx(e.mean(), abs=0.006)
    assert doc["sd"] == pytest.approx(e.std(ddof=1), abs=0.006)
    assert doc["max_abs"] == pytest.approx(np.max(np.abs(e)), abs=0.006)


@pytest.mark.parametrize("method", ["ankle_anterior", "foot_pitch"])
def test_detector_offset_is_the_trial_balanced_bias(shared_gait, method):
    """HS_OFFSET_S = minus the mean uncorrected error, each trial (subject01 through both IK
    models, Rajagopal) weighted equally; and how it does on the trial it was not fitted on."""
    rows = _detector_errors(shared_gait, method, offset_s=0.0)
    by_trial = {}
    for name, _, _, d in rows:
        by_trial.setdefault(name.split("/")[0], []).append(d)
    means = {k: np.mean(v) for k, v in by_trial.items()}
    assert 1000 * HS_OFFSET_S[method] == pytest.approx(-np.mean(list(means.values())), abs=0.5)
    assert all(m < 0 for m in means.values())  # uncorrected, the detectors fire early on both trials
    # leave one trial out: fitted on one trial, applied to the other (documented)
    loo = {held: np.max(np.abs(np.array(by_trial[held]) - means[fit]))
           for fit, held in (("subject01", "rajagopal"), ("rajagopal", "subject01"))}
    if method == "ankle_anterior":
        assert max(loo.values()) < 14.0
    else:
        assert loo["rajagopal"] > 20.0  # foot_pitch does not transfer from subject01: why it is not the default
    # against the force's rise start (last sample <= 2 N) the uncorrected detector is nearly unbiased
    rise = {}
    for _, force in TRIALS.values():
        for c in force_plate_events(read_grf(shared_gait / force)).contacts:
            if c.on_s is not None:
                rise[c.on_s] = c.rise_start_s
    e = np.array([d + 1000 * (t - rise[t]) for _, _, t, d in rows])
    assert abs(e.mean()) < 3.0 and np.max(np.abs(e)) < 17.0


def test_shared_trials_processed_with_force_plates(shared_gait, tmp_path):
    for name, (stem, force) in TRIALS.items():
        ref, rep = process_recording(shared_gait / f"{stem}.csv", grf=shared_gait / force)
        fp = rep.events["force_plates"]
        assert rep.events["used"] == ("force_plates+kinematic" if name.endswith("g2392") else "force_plates")
        assert ref.settings["events_used"] == rep.events["used"]
        assert "force_plates" in ref.settings["events_expected_error"]
        r = np.array(fp["events_s"]["r_hs"])
        accepted = [c for c in rep.cycles if c["status"] == "accepted"]
        assert accepted[0]["start_s"] == r[0] and accepted[0]["end_s"] == r[1]
        if name.endswith("g2392"):  # its kinematics run to 4.0 s, the forces to 2.5 s
            assert rep.n_accepted == 2 and len(fp["kinematic_filled_s"]) == 1
            assert fp["kinematic_filled_s"][0] > 2.5
        assert GaitReference.load(ref.save(tmp_path / "r.json")) == ref


def test_cli_grf(shared_gait, tmp_path, capsys):
    out, rpt = tmp_path / "ref.json", tmp_path / "rep.json"
    csv = shared_gait / TRIALS["rajagopal/subject11"][0]
    assert main(["process", f"{csv}.csv", "--grf", str(shared_gait / TRIALS["rajagopal/subject11"][1]),
                 "--out", str(out), "--report", str(rpt)]) == 0
    text = capsys.readouterr().out
    assert "heel strikes used: force_plates" in text and "expected error (force_plates)" in text
    assert json.loads(rpt.read_text())["settings"]["events_used"] == "force_plates"
    assert GaitReference.load(out).settings["force_plates_file"].endswith("grf_walk.mot")


def test_synthetic_csv_with_force_file(tmp_path, walk):
    """A CSV trial and a .mot force file written from it: the plate events cut the cycles."""
    csv = write_csv(walk, tmp_path / "trial.csv")
    fs = 1000.0
    t = np.arange(int(walk.duration_s * fs) + 1) / fs
    r = walk.events_s["r_hs"]
    fz = sum(trapezoid(t, a - LAG, a - LAG + 0.62) for a in r[1:3])
    mot = write_storage(tmp_path / "trial_grf.mot", ["time", "ground_force_r_vy", "ground_force_l_vy"],
                        [t, fz, np.zeros_like(t)])
    ref, rep = process_recording(csv, grf=mot, events="force_plates")
    assert ref.period == pytest.approx(r[2] - r[1], abs=1e-9)
    assert rep.events["force_plates"]["events_s"]["l_hs"] == []


def test_c3d_plates_nobody_stepped_on(tmp_path, walk):
    """A recording's own plates without a contact give no events (the file's are used); the
    same plates given explicitly as a force file are rejected as not showing a foot."""
    p = tmp_path / "empty_plates.c3d"
    write_c3d(p, walk, plates=[np.zeros(walk.n_samples * 10)])
    _, rep = process_recording(p)
    assert rep.events["used"] == "file" and rep.events["force_plates"]["contacts"] == []
    assert rep.events["used_detail"].endswith("; no right heel strike on the force plates")
    with pytest.raises(GaitDataError, match=r"empty_plates.c3d: vertical force: expected forces in newtons "
                                            r"with a largest vertical force of 100-20000 N .*, got a largest "
                                            r"vertical force of 0 over plate 1"):
        process_recording(p, grf=p)


def test_every_reference_says_which_events_and_their_expected_error(walk):
    for rec, opts, used, key, text in [
        (walk, {}, "file", "file", "the file's own events (EVENT group"),
        (walk.with_changes(events_s={}), {}, "kinematic", "kinematic", "ankle_anterior detector with its +21 ms"),
        (walk.with_changes(events_s={}), {"detector_offset_ms": 0.0}, "kinematic", "kinematic", "given by the user"),
        (synthetic_recording(default_reference(1.2), n_cycles=1.0, fs=100.0, t0=0.0, with_events=False),
         {"one_cycle": True}, "file", "file", "one-cycle file"),
    ]:
        rec = rec.with_changes(metadata={**rec.metadata, "conventions": {"events_from": "EVENT group"}})
        ref, rep = process(rec, **opts)
        assert ref.settings["events_used"] == rep.events["used"] == used
        assert list(ref.settings["events_expected_error"]) == [key]
        assert text in ref.settings["events_expected_error"][key], ref.settings["events_expected_error"]
