"""Readers: project CSV, OpenSim .mot/.sto, C3D; every bad-input case gives a named error."""

import json

import numpy as np
import pytest

from exo_dynamics.joints import JOINT_NAMES
from exo_gait_player.default import default_reference
from exo_gait_player.errors import ConfigFileError, GaitDataError
from exo_gait_player.readers import (ColumnSpec, OPENSIM_COORDINATES, read_c3d, read_csv, read_mot,
                                     read_recording, write_csv)
from exo_gait_player.synthetic import synthetic_recording
from gait_files import write_c3d, write_storage


@pytest.fixture(scope="module")
def rec():
    return synthetic_recording(default_reference(1.2), n_cycles=3, fs=100.0, noise_deg=0.2, seed=5)


def _write_table(path, header, rows):
    with open(path, "w") as f:
        f.write(",".join(header) + "\n")
        for r in rows:
            f.write(",".join("" if (isinstance(v, float) and np.isnan(v)) else repr(float(v)) for v in r) + "\n")


def test_csv_round_trip(tmp_path, rec):
    p = write_csv(rec, tmp_path / "trial.csv")
    back = read_csv(p)
    np.testing.assert_allclose(back.time_s, rec.time_s, atol=1e-6)
    np.testing.assert_allclose(back.angles_deg, rec.angles_deg, atol=1e-6)
    np.testing.assert_allclose(back.pelvis_y_m, rec.pelvis_y_m, atol=1e-6)
    np.testing.assert_allclose(back.events_s["r_hs"], rec.events_s["r_hs"])  # exact, from the sidecar
    assert back.metadata["conventions"]["events_from"] == "sidecar events_s"
    assert back.metadata["conventions"]["angle_unit_in_file"] == "deg"
    # without the sidecar: events from the flag columns, at the nearest sample
    flags = read_csv(p, sidecar=False)
    assert np.max(np.abs(flags.events_s["r_hs"] - rec.events_s["r_hs"])) <= 0.005 + 1e-9


def test_csv_missing_joint_column(tmp_path):
    p = tmp_path / "m.csv"
    _write_table(p, ["time_s", "l_hip", "l_knee", "l_ankle", "r_hip", "r_ankle"],
                 [[0.01 * i, 10, 20, 5, 10, 5] for i in range(10)])
    with pytest.raises(GaitDataError, match=r"m.csv: columns: expected columns .* got missing \['r_knee'\]"):
        read_csv(p)


def test_csv_non_increasing_time(tmp_path):
    p = tmp_path / "t.csv"
    t = [0.0, 0.01, 0.02, 0.02, 0.04] + [0.05 + 0.01 * i for i in range(20)]
    rows = [[ti, 10 * np.sin(ti * 6), 30 + 30 * np.sin(ti * 6), 5, 10, 30, 5] for ti in t]
    _write_table(p, ["time_s", *JOINT_NAMES], rows)
    with pytest.raises(GaitDataError, match=r"t.csv: time_s: expected strictly increasing times, got t\[3\]"):
        read_csv(p)


def test_csv_radians_declared_as_degrees(tmp_path, rec):
    p = tmp_path / "rad.csv"
    rows = np.column_stack([rec.time_s, np.radians(rec.angles_deg)])
    _write_table(p, ["time_s", *JOINT_NAMES], rows)
    with pytest.raises(GaitDataError, match="rad.csv: angles \\(declared degrees\\).*look like radians"):
        read_csv(p)
    ok = read_csv(p, columns=ColumnSpec(angle_unit="rad"))
    np.testing.assert_allclose(ok.angles_deg, rec.angles_deg, atol=1e-9)
    assert ok.metadata["conventions"]["angle_unit_in_file"] == "rad"


def test_csv_implausible_range(tmp_path, rec):
    p = tmp_path / "big.csv"
    a = rec.angles_deg.copy()
    a[:, 1] *= 10
    _write_table(p, ["time_s", *JOINT_NAMES], np.column_stack([rec.time_s, a]))
    with pytest.raises(GaitDataError, match=r"big.csv: angles\[l_knee\]: expected a range of motion below 180 deg"):
        read_csv(p)


def test_csv_custom_columns_and_signs(tmp_path, rec):
    names = ("LH", "LK", "LA", "RH", "RK", "RA")
    p = tmp_path / "c.csv"
    a = rec.angles_deg * np.array([1, -1, 1, 1, -1, 1])
    _write_table(p, ["t", *names, "pz_mm"], np.column_stack([rec.time_s, a, 1000 * rec.pelvis_y_m]))
    spec = ColumnSpec(time="t", joints=names, signs=(1, -1, 1, 1, -1, 1), pelvis_x=None,
                      pelvis_y="pz_mm", length_unit="mm")
    back = read_csv(p, columns=spec)
    np.testing.assert_allclose(back.angles_deg, rec.angles_deg, atol=1e-9)
    np.testing.assert_allclose(back.pelvis_y_m, rec.pelvis_y_m, atol=1e-12)
    assert back.metadata["conventions"]["angle_signs"] == [1.0, -1.0, 1.0, 1.0, -1.0, 1.0]
    with pytest.raises(GaitDataError, match="columns.signs"):
        read_csv(p, columns=ColumnSpec(signs=(1, 2, 1, 1, 1, 1)))


def test_csv_empty_joint_column(tmp_path, rec):
    p = tmp_path / "e.csv"
    a = rec.angles_deg.copy()
    a[:, 5] = np.nan
    _write_table(p, ["time_s", *JOINT_NAMES], np.column_stack([rec.time_s, a]))
    with pytest.raises(GaitDataError, match=r"e.csv: angles\[r_ankle\]: expected at least 2 finite samples, got 0 of"):
        read_csv(p)


def test_csv_unparsable_cell(tmp_path):
    p = tmp_path / "u.csv"
    p.write_text("time_s," + ",".join(JOINT_NAMES) + "\n0,1,2,3,4,five,6\n")
    with pytest.raises(GaitDataError, match=r"u.csv: row 2, column 'r_knee': expected a number, got 'five'"):
        read_csv(p)


def _write_mot(path, rec, *, knee_factor, in_degrees=True, labels=None, tilt=True):
    labels = labels or ["time", *OPENSIM_COORDINATES, "pelvis_tx", "pelvis_ty"] + (["pelvis_tilt"] if tilt else [])
    a = rec.angles_deg * np.array([1, knee_factor, 1, 1, knee_factor, 1])
    cols = [rec.time_s, *(a if in_degrees else np.radians(a)).T, rec.pelvis_x_m, rec.pelvis_y_m]
    if tilt:
        cols.append(np.full(rec.n_samples, 10.0 if in_degrees else np.radians(10.0)))
    write_storage(path, labels, cols, name="Coordinates", in_degrees="yes" if in_degrees else "no")


@pytest.mark.parametrize("knee_factor,expected_sign", [(-1, -1.0), (1, 1.0)])
def test_mot_knee_sign_auto(tmp_path, rec, knee_factor, expected_sign):
    p = tmp_path / "ik.mot"
    _write_mot(p, rec, knee_factor=knee_factor)
    back = read_mot(p)
    np.testing.assert_allclose(back.angles_deg, rec.angles_deg, atol=1e-6)
    assert back.metadata["conventions"]["knee_sign"] == expected_sign
    np.testing.assert_allclose(back.pelvis_tilt_deg, 10.0)
    forced = read_mot(p, knee_sign=1)
    np.testing.assert_allclose(forced.angles_deg[:, 1], knee_factor * rec.angles_deg[:, 1], atol=1e-6)


def test_sto_radians_and_state_paths(tmp_path, rec):
    p = tmp_path / "states.sto"
    labels = ["time"] + [f"/jointset/j/{c}/value" for c in OPENSIM_COORDINATES] + \
             ["/jointset/ground_pelvis/pelvis_tx/value", "/jointset/ground_pelvis/pelvis_ty/value"]
    _write_mot(p, rec, knee_factor=-1, in_degrees=False, labels=labels, tilt=False)
    back = read_recording(p)
    np.testing.assert_allclose(back.angles_deg, rec.angles_deg, atol=1e-5)
    assert back.metadata["conventions"]["in_degrees"] is False
    assert back.pelvis_tilt_deg is None


def test_mot_missing_coordinate_and_header(tmp_path, rec):
    p = tmp_path / "bad.mot"
    labels = ["time", "hip_flexion_l", "knee_angle_l", "ankle_angle_l", "hip_flexion_r", "knee_angle_r", "foo",
              "pelvis_tx", "pelvis_ty", "pelvis_tilt"]
    _write_mot(p, rec, knee_factor=1, labels=labels)
    with pytest.raises(GaitDataError, match=r"bad.mot: columns: expected coordinates .* got missing \['ankle_angle_r'\]"):
        read_mot(p)
    q = tmp_path / "noend.mot"
    q.write_text("version=1\ntime\thip_flexion_l\n0\t1\n")
    with pytest.raises(GaitDataError, match="noend.mot: header: expected a header closed by 'endheader'"):
        read_mot(q)


def test_c3d_plug_in_gait(tmp_path, rec):
    p = tmp_path / "trial.c3d"
    write_c3d(p, rec)
    back = read_c3d(p)
    np.testing.assert_allclose(back.time_s, rec.time_s, atol=1e-9)
    np.testing.assert_allclose(back.angles_deg, rec.angles_deg, atol=1e-3)  # float32 storage
    np.testing.assert_allclose(back.events_s["r_hs"], rec.events_s["r_hs"], atol=1e-6)
    np.testing.assert_allclose(back.events_s["l_hs"], rec.events_s["l_hs"], atol=1e-6)
    np.testing.assert_allclose(back.pelvis_y_m, rec.pelvis_y_m, atol=1e-5)
    assert back.metadata["ignored_events"] == ["General/Event at 0.5000 s"]
    assert back.metadata["conventions"]["events_from"] == "EVENT group"


def test_c3d_missing_angles(tmp_path, rec):
    p = tmp_path / "few.c3d"
    write_c3d(p, rec, labels=["LHipAngles", "LKneeAngles", "LAnkleAngles", "RHipAngles", "RKneeAngles", "RFootProgress"],
               events=False, markers=False)
    with pytest.raises(GaitDataError, match=r"few.c3d: POINT:LABELS: expected angle outputs .* got missing \['RAnkleAngles'\]"):
        read_c3d(p)


def test_read_recording_dispatch_errors(tmp_path):
    with pytest.raises(GaitDataError, match="nope.csv: file: expected an existing file"):
        read_recording(tmp_path / "nope.csv")
    p = tmp_path / "x.xlsx"
    p.write_text("")
    with pytest.raises(GaitDataError, match=r"x.xlsx: suffix: expected one of"):
        read_recording(p)
    assert issubclass(GaitDataError, ConfigFileError)


def test_sidecar_time_normalisation_flag(tmp_path, rec):
    p = write_csv(rec, tmp_path / "n.csv")
    sc = json.loads(p.with_suffix(".json").read_text())
    sc["time_is_normalized"] = True
    sc["subject"] = {"height_m": 1.6}
    p.with_suffix(".json").write_text(json.dumps(sc))
    back = read_csv(p)
    assert back.metadata["time_is_normalized"] is True
    assert back.metadata["sidecar"]["subject"]["height_m"] == 1.6
