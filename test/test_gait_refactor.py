"""Issue #11: `pipeline.process` split into named stages gives bit-identical results.

The old `process` is kept verbatim in `gait_legacy_pipeline.py` (a frozen copy of commit b870ccb);
both run on the same inputs here and must agree exactly: the saved reference JSON (every float
compared with ==), the report's JSON form, and the per-cycle arrays. Keys added to the settings
or the report after the refactor (force-plate events, issue #13) are named in NEW_KEYS and
removed before the comparison; nothing else may differ. Both call the live detector and readers,
so this tests the pipeline's restructuring, not those modules.
"""

from pathlib import Path

import numpy as np
import pytest

import gait_legacy_pipeline as legacy
from exo_gait_player.default import default_reference
from exo_gait_player.errors import GaitDataError
from exo_gait_player.pipeline import process
from exo_gait_player.readers import read_recording
from exo_gait_player.synthetic import synthetic_recording

#: settings / report keys that exist only since the refactor (top level of each dict)
NEW_KEYS = {"settings": {"grf_threshold_n", "grf_min_contact_s", "grf_min_swing_s", "events_expected_error",
                         "events_detail", "force_plates_file", "detector_offset_ms"},
            "events": {"force_plates", "expected_error"}}


def _strip(d: dict) -> dict:
    d = dict(d)
    for k in ("settings",):
        if k in d:
            d[k] = {a: b for a, b in d[k].items() if a not in NEW_KEYS["settings"]}
    if "events" in d:
        d["events"] = {a: b for a, b in d["events"].items() if a not in NEW_KEYS["events"]}
    return d


def _run(fn, rec, options):
    try:
        ref, rep = fn(rec, **options)
    except GaitDataError as exc:
        return {"error": str(exc)}
    return {"ref": _strip(ref.to_dict()), "report": _strip(rep.to_dict()), "cycles_deg": rep.cycles_deg}


def _assert_identical(rec, **options):
    # the default detector changed since (ankle_anterior, issue #13): both get the same one
    options.setdefault("detector", "foot_pitch")
    old, new = _run(legacy.process, rec, options), _run(process, rec, options)
    assert old.keys() == new.keys()
    if "error" in old:
        assert new["error"] == old["error"]
        return
    assert new["ref"] == old["ref"]          # floats compared exactly (== on every number)
    assert new["report"] == old["report"]
    assert np.array_equal(new["cycles_deg"], old["cycles_deg"])


@pytest.fixture(scope="module")
def truth():
    return default_reference(1.2)


@pytest.fixture(scope="module")
def noisy(truth):
    return synthetic_recording(truth, n_cycles=6.6, fs=100.0, noise_deg=0.5, seed=11)


def _outliers(noisy, truth):
    ev = {k: v.copy() for k, v in noisy.events_s.items()}
    ev["r_hs"][2] += 0.3 * truth.period
    ang = noisy.angles_deg.copy()
    r0, r1 = noisy.events_s["r_hs"][4], noisy.events_s["r_hs"][5]
    sel = (noisy.time_s > r0) & (noisy.time_s < r1)
    ang[sel, 4] += 20 * np.sin(np.pi * (noisy.time_s[sel] - r0) / (r1 - r0))
    return noisy.with_changes(events_s=ev, angles_deg=ang)


SYNTHETIC = ["file_events", "kinematic", "outliers", "gap", "resampled", "no_pelvis_subject",
             "normalised", "one_cycle", "too_few_cycles", "long_gap"]


@pytest.mark.parametrize("case", SYNTHETIC)
def test_synthetic_inputs_give_identical_results(case, truth, noisy):
    if case == "file_events":
        _assert_identical(noisy)
    elif case == "kinematic":
        _assert_identical(noisy.with_changes(events_s={}))
    elif case == "outliers":
        _assert_identical(_outliers(noisy, truth))
    elif case == "gap":
        ang = noisy.angles_deg.copy()
        ang[300:305, 2] = np.nan
        _assert_identical(noisy.with_changes(angles_deg=ang))
    elif case == "resampled":
        jitter = np.where(np.arange(noisy.n_samples) % 7 == 3, 0.007, 0.0)
        _assert_identical(noisy.with_changes(time_s=noisy.time_s + jitter))
    elif case == "no_pelvis_subject":
        _assert_identical(noisy, include_pelvis=False, subject="M01", detector="ankle_anterior")
    elif case == "normalised":
        rec = synthetic_recording(truth, n_cycles=1.0, fs=100.0, t0=0.0, pelvis_amplitude_m=None)
        t = (rec.time_s - rec.time_s[0]) / truth.period
        _assert_identical(rec.with_changes(time_s=t, events_s={"r_hs": np.array([0.0, t[-1]])},
                                           metadata={**rec.metadata, "time_is_normalized": True}),
                          period_s=1.1)
    elif case == "one_cycle":
        _assert_identical(synthetic_recording(truth, n_cycles=1.0, fs=100.0, t0=0.0), one_cycle=True)
    elif case == "too_few_cycles":
        _assert_identical(synthetic_recording(truth, n_cycles=2.5, fs=100.0, path="two.csv"), min_cycles=3)
    elif case == "long_gap":
        ang = noisy.angles_deg.copy()
        ang[200:240, 2] = np.nan
        _assert_identical(noisy.with_changes(angles_deg=ang, path="trial.csv"))


SHARED_FILES = ["opensim_subject01_1.13ms-treadmill-g10dof", "opensim_subject01_1.13ms-treadmill-g2392",
                "rajagopal2016_subject11noload_1.26ms-overground", "schwartz2008_childrenmean_free"]


@pytest.mark.parametrize("stem", SHARED_FILES)
@pytest.mark.parametrize("events", ["auto", "kinematic"])
def test_shared_files_give_identical_results(shared_gait, stem, events):
    rec = read_recording(Path(shared_gait) / f"{stem}.csv")
    options = {"events": events, **({"period_s": 1.1} if stem.startswith("schwartz") else {})}
    _assert_identical(rec, **options)
    _assert_identical(rec, **options, n_harmonics=6, cutoff_hz=6.0, detector="ankle_anterior")
