"""Subject presets reproduce the paper's Tables 4-5; exoskeleton, trunk length, Winter scaling."""

import numpy as np
import pytest

from exo_dynamics import PRESETS, SEGMENT_NAMES, ExoModel, Subject
from exo_dynamics import ParameterError
from exo_dynamics.subject import (WINTER_LENGTH_FRACTION, WINTER_MASS_FRACTION,
                                  ImplausibleSubjectWarning, check_plausible)

# Paper Tables 4-5: body mass, height, trunk mass, (thigh, shank, foot) mass and length
TABLES = {
    "M01": (62.65, 1.75, 30.45, (6.27, 2.91, 0.91), (0.456, 0.403, 0.245)),
    "M02": (70.0, 1.72, 34.02, (7.00, 3.26, 1.02), (0.448, 0.396, 0.255)),
    "P01": (73.5, 1.778, 35.72, (10.41, 3.18, 1.01), (0.462, 0.463, 0.270)),
    "P02": (61.24, 1.651, 29.76, (9.05, 2.95, 0.79), (0.439, 0.441, 0.251)),
    "P03": (49.9, 1.60, 24.25, (4.99, 2.32, 0.72), (0.446, 0.394, 0.245)),
}
EXO = (1.50, 1.20, 0.50)


@pytest.mark.parametrize("name", PRESETS)
def test_presets_match_tables(name):
    body, height, trunk, leg_m, leg_l = TABLES[name]
    s = Subject.from_preset(name)
    assert (s.body_mass_kg, s.height_m) == (body, height)
    assert s.human["trunk"].mass_kg == trunk
    for side in "lr":
        for seg, m, l in zip(("thigh", "shank", "foot"), leg_m, leg_l):
            assert s.human[f"{side}_{seg}"].mass_kg == m
            assert s.human[f"{side}_{seg}"].length_m == l
    # model mass = human + exoskeleton, per segment
    np.testing.assert_allclose(s.masses, [trunk, *(np.add(leg_m, EXO))] + list(np.add(leg_m, EXO)))
    # trunk length: the documented assumption, Winter's 0.288 x height
    assert s.human["trunk"].length_m == pytest.approx(0.288 * height, abs=1e-4)


def test_exoskeleton_switch():
    with_exo = ExoModel.from_subject("M01")
    without = ExoModel.from_subject("M01", exoskeleton=False)
    np.testing.assert_allclose(with_exo.masses - without.masses, [0, *EXO, *EXO])
    np.testing.assert_array_equal(with_exo.lengths, without.lengths)
    # foot inertia about the ankle with the exoskeleton (spec section 4: about 0.028 kg m^2)
    assert with_exo.mass_matrix(with_exo.neutral_configuration())[3, 3] == pytest.approx(0.0282, abs=2e-4)


def test_p01_p02_thigh_anomaly_is_flagged():
    """P01/P02 thigh masses do not follow Winter's 0.100 of body mass; the others do."""
    for name in PRESETS:
        s = Subject.from_preset(name)
        frac = s.human["l_thigh"].mass_kg / s.body_mass_kg
        if name in ("P01", "P02"):
            assert frac > 0.14
        else:
            assert frac == pytest.approx(0.100, abs=0.001)
    from exo_dynamics.config import config_path

    for name in ("P01", "P02"):
        assert "ANOMALY" in config_path("subjects", f"{name}.yaml").read_text()


def test_winter_scaling():
    s = Subject.from_anthropometry("new", 80.0, 1.85)
    for seg in SEGMENT_NAMES:
        generic = seg.split("_", 1)[-1]
        assert s.human[seg].mass_kg == pytest.approx(WINTER_MASS_FRACTION[generic] * 80.0)
        assert s.human[seg].length_m == pytest.approx(WINTER_LENGTH_FRACTION[generic] * 1.85)
    # Winter reproduces the paper's masses for M01 (which the paper says it scaled from Winter)
    m01 = Subject.from_preset("M01")
    w = Subject.from_anthropometry("w", m01.body_mass_kg, m01.height_m)
    for seg in ("l_thigh", "l_shank", "l_foot", "trunk"):
        assert w.human[seg].mass_kg == pytest.approx(m01.human[seg].mass_kg, abs=0.02)


def test_round_trip_dict():
    s = Subject.from_preset("M02")
    again = Subject.from_dict(s.to_dict())
    assert again.masses == s.masses and again.lengths == s.lengths


def test_per_side_override(tmp_path):
    text = Subject.from_preset("M01").to_dict()
    text["segments"]["r_foot"] = {"mass_kg": 2.0, "length_m": 0.3}
    with pytest.warns(ImplausibleSubjectWarning, match=r"r_foot.mass_kg / body_mass_kg: 2 kg = 0.0319"):
        s = Subject.from_dict(text)  # 2.2 x Winter's foot fraction: loads, flagged
    assert s.human["r_foot"].mass_kg == 2.0 and s.human["l_foot"].mass_kg == 0.91


# ---------------------------------------------------------------- plausibility (human ranges)
def _with(name="M01", **segments):
    d = Subject.from_preset(name).to_dict()
    for seg, entry in segments.items():
        d["segments"][seg] = {**d["segments"][seg], **entry}
    return d


@pytest.mark.parametrize("change, match", [
    (dict(l_thigh={"mass_kg": 6270.0}), r"segments.l_thigh.mass_kg: expected 0.0667-195 kg for a human, got 6270 kg"),
    (dict(l_thigh={"mass_kg": 30.0}), r"segments.l_thigh.mass_kg / body_mass_kg: expected 0.0333-0.3 of body mass"),
    (dict(r_shank={"length_m": 5.0}), r"segments.r_shank.length_m: expected 0.02-1.5 m for a human, got 5 m"),
    (dict(l_foot={"length_m": 0.01}), r"segments.l_foot.length_m: expected 0.02-1.5 m"),
])
def test_impossible_segments_are_refused(change, match):
    with pytest.raises(ParameterError, match=match):
        Subject.from_dict(_with(**change))


@pytest.mark.parametrize("field, value, match", [
    ("body_mass_kg", 1000.0, r"body_mass_kg: expected 2-650 kg for a human, got 1000 kg"),
    ("body_mass_kg", 1.0, r"body_mass_kg: expected 2-650 kg"),
    ("height_m", 4.0, r"height_m: expected 0.3-2.8 m for a human, got 4 m"),
])
def test_impossible_body_values_are_refused(field, value, match):
    d = Subject.from_preset("M01").to_dict()
    d[field] = value
    with pytest.raises(ParameterError, match=match):
        Subject.from_dict(d)


def test_segments_heavier_than_the_body_are_refused():
    d = _with(trunk={"mass_kg": 60.0})  # 60 + the legs > 1.05 x 62.65 kg (trunk alone is 0.96)
    with pytest.raises(ParameterError, match=r"expected the seven segments to weigh at most 1.05 x body mass"):
        Subject.from_dict(d)


def test_unusual_values_warn_and_load(recwarn):
    with pytest.warns(ImplausibleSubjectWarning, match=r"l_thigh.length_m: 0.9 m is unusual"):
        s = Subject.from_dict(_with(l_thigh={"length_m": 0.9}))
    assert s.human["l_thigh"].length_m == 0.9
    with pytest.warns(ImplausibleSubjectWarning, match=r"body_mass_kg: 300 kg is unusual"):
        Subject.from_anthropometry("heavy", 300.0, 1.9)
    assert check_plausible(Subject.from_preset("M02")) == []


def test_papers_subjects_children_and_adults_load_without_warning():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any warning fails
        for name in PRESETS:  # P01 / P02 thighs 0.142, 0.148 of body mass: inside the usual band
            Subject.from_preset(name)
        Subject.from_anthropometry("child", 15.0, 0.95)
        Subject.from_anthropometry("tall", 120.0, 2.1)
        Subject.from_preset("P01").without_exoskeleton()
