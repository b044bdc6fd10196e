"""GaitReference: analytic known answers, exact derivatives, periodicity, save/load round trip."""

import json

import numpy as np
import pytest

from exo_dynamics.joints import JOINT_NAMES, model_rate_to_clinical_deg, model_to_clinical_deg
from exo_gait_player.errors import GaitDataError, ParameterError
from exo_gait_player.fourier import evaluate_series, fit_series
from exo_gait_player.reference import GaitReference


def _random_reference(seed=0, h=5, period=1.17, pelvis=True):
    rng = np.random.default_rng(seed)
    c = rng.normal(0.0, 0.1, (6, 2 * h + 1)) / np.concatenate([[1], np.arange(1, h + 1), np.arange(1, h + 1)]) ** 2
    pel = rng.normal(0, 0.01, 2 * h + 1) if pelvis else None
    pct = np.linspace(0, 100, 101)
    mean = rng.normal(0, 10, (101, 6))
    return GaitReference(c, period, source="test", settings={"a": 1, "nested": {"b": [1.5, 2]}},
                         cycle_percent=pct, mean_cycle_deg=mean, sd_cycle_deg=np.abs(mean) / 10,
                         n_cycles=7, pelvis_y_coefficients=pel, metadata={"m": "x"})


def _complex_form(c, period, t, order):
    """Independent evaluation: q = Re(sum_k (a_k - i b_k) e^{i k w t}), derivative (i k w)^order."""
    h = (c.shape[1] - 1) // 2
    w = 2 * np.pi / period
    k = np.arange(1, h + 1)
    z = c[:, 1:h + 1] - 1j * c[:, h + 1:]
    e = np.exp(1j * np.outer(t, k * w))                # (M, H)
    val = np.real((e * (1j * k * w) ** order) @ z.T)   # (M, 6)
    if order == 0:
        val = val + c[:, 0]
    return val


def test_evaluate_matches_independent_closed_form():
    ref = _random_reference()
    t = np.random.default_rng(1).uniform(-3.0, 7.0, 257)
    q, qd, qdd = ref.evaluate(t)
    c, T = ref.coefficients, ref.period
    np.testing.assert_allclose(q, _complex_form(c, T, t, 0), rtol=0, atol=1e-12)
    np.testing.assert_allclose(qd, _complex_form(c, T, t, 1), rtol=0, atol=1e-11)
    np.testing.assert_allclose(qdd, _complex_form(c, T, t, 2), rtol=0, atol=1e-10)


def test_derivatives_agree_with_finite_differences_of_the_series():
    ref = _random_reference(seed=3)
    t = np.linspace(0.0, 2.0, 41)
    h = 1e-5
    q_p, qd_p, _ = ref.evaluate(t + h)
    q_m, qd_m, _ = ref.evaluate(t - h)
    _, qd, qdd = ref.evaluate(t)
    np.testing.assert_allclose(qd, (q_p - q_m) / (2 * h), atol=1e-7)
    np.testing.assert_allclose(qdd, (qd_p - qd_m) / (2 * h), atol=1e-6)


def test_fit_recovers_a_representable_series_exactly():
    rng = np.random.default_rng(4)
    h = 6
    c = rng.normal(size=(3, 2 * h + 1))
    s = np.arange(100) / 100
    y, _, _ = evaluate_series(c, 1.0, s)
    np.testing.assert_allclose(fit_series(s, y, h), c, atol=1e-12)


def test_derivative_error_of_a_fit_is_the_representation_error():
    """exp(cos 2 pi s) is not a finite series: the fitted series' derivatives converge spectrally."""
    s = np.arange(200) / 200
    f = np.exp(np.cos(2 * np.pi * s))
    t = np.linspace(0, 1, 333)
    w = 2 * np.pi
    exact_dd = np.exp(np.cos(w * t)) * (w ** 2) * (np.sin(w * t) ** 2 - np.cos(w * t))
    errs = []
    for h in (4, 8, 12):
        c = fit_series(s, f, h)
        _, _, qdd = evaluate_series(c, 1.0, t)
        errs.append(np.max(np.abs(qdd - exact_dd)))
    assert errs[0] > 10 * errs[1] > 100 * errs[2]
    assert errs[2] < 1e-6


def test_shapes_scalar_and_nd():
    ref = _random_reference()
    for t, shape in ((0.3, (6,)), (np.zeros((3, 4)), (3, 4, 6)), (np.arange(5.0), (5, 6))):
        for a in ref.evaluate(t) + ref.evaluate_clinical_deg(t):
            assert a.shape == shape
    y = ref.pelvis_y(np.zeros((2, 3)))
    assert all(a.shape == (2, 3) for a in y)
    assert ref.joint_names == JOINT_NAMES
    assert ref.n_harmonics == 5


def test_periodic_and_smooth_across_the_boundary():
    ref = _random_reference()
    t = np.linspace(0, ref.period, 50)
    a = ref.evaluate(t)
    for k in (1, 3, -2):
        b = ref.evaluate(t + k * ref.period)
        for x, y in zip(a, b):
            np.testing.assert_allclose(x, y, atol=1e-10)
    eps = 1e-9
    for x, y in zip(ref.evaluate(ref.period - eps), ref.evaluate(eps)):
        np.testing.assert_allclose(x, y, atol=1e-5)


def test_clinical_degrees_are_the_mapped_model_values():
    ref = _random_reference()
    t = np.linspace(0, 1, 11)
    q, qd, qdd = ref.evaluate(t)
    qc, qdc, qddc = ref.evaluate_clinical_deg(t)
    np.testing.assert_allclose(qc, model_to_clinical_deg(q))
    np.testing.assert_allclose(qdc, model_rate_to_clinical_deg(qd))
    np.testing.assert_allclose(qddc, model_rate_to_clinical_deg(qdd))
    back = GaitReference.from_clinical_coefficients(ref.clinical_coefficients_deg(), ref.period, source="x")
    np.testing.assert_allclose(back.coefficients, ref.coefficients, atol=1e-14)


def test_known_answer_single_harmonic_knee():
    """Knee flexion 30 + 20 sin(w t) deg -> model knee = -radians(...), rate sign flipped."""
    clin = np.zeros((6, 3))
    clin[4] = [30.0, 0.0, 20.0]
    T = 1.25
    ref = GaitReference.from_clinical_coefficients(clin, T, source="analytic")
    t = np.array([0.0, T / 4, T / 2])
    q, qd, qdd = ref.evaluate(t)
    w = 2 * np.pi / T
    np.testing.assert_allclose(q[:, 4], -np.radians(30 + 20 * np.sin(w * t)), atol=1e-15)
    np.testing.assert_allclose(qd[:, 4], -np.radians(20 * w * np.cos(w * t)), atol=1e-14)
    np.testing.assert_allclose(qdd[:, 4], np.radians(20 * w * w * np.sin(w * t)), atol=1e-13)
    np.testing.assert_allclose(q[:, 3], -np.pi / 2)   # hip flexion 0 -> thigh down
    np.testing.assert_allclose(q[:, 5], np.pi / 2)    # ankle 0 -> foot forward


def test_immutable():
    ref = _random_reference()
    with pytest.raises(AttributeError):
        ref.period = 2.0
    with pytest.raises(ValueError):
        ref.coefficients[0, 0] = 1.0
    s = ref.settings
    s["a"] = 99
    assert ref.settings["a"] == 1


def test_with_period_keeps_the_shape():
    ref = _random_reference()
    r2 = ref.with_period(2.0)
    s = np.linspace(0, 1, 21)
    q1, qd1, qdd1 = ref.evaluate(s * ref.period)
    q2, qd2, qdd2 = r2.evaluate(s * 2.0)
    k = ref.period / 2.0
    np.testing.assert_allclose(q2, q1, atol=1e-12)
    np.testing.assert_allclose(qd2, qd1 * k, atol=1e-12)
    np.testing.assert_allclose(qdd2, qdd1 * k * k, atol=1e-12)
    assert r2.settings["period_override"] == {"original_period_s": ref.period, "period_s": 2.0}
    with pytest.raises(ParameterError, match="period"):
        ref.with_period(-1)


@pytest.mark.parametrize("pelvis", [True, False])
def test_save_load_round_trip_is_exact(tmp_path, pelvis):
    ref = _random_reference(pelvis=pelvis)
    p = ref.save(tmp_path / "ref.json")
    back = GaitReference.load(p)
    assert back == ref
    assert np.array_equal(back.coefficients, ref.coefficients)
    d = json.loads(p.read_text())
    assert d["format"] == "exo_gait_reference" and d["format_version"] == 1
    t = np.linspace(0, 3, 17)
    for a, b in zip(ref.evaluate(t), back.evaluate(t)):
        assert np.array_equal(a, b)


def test_round_trip_without_sd(tmp_path):
    c = np.zeros((6, 3))
    ref = GaitReference(c, 1.0, source="s", mean_cycle_deg=np.zeros((11, 6)), sd_cycle_deg=None)
    assert GaitReference.load(ref.save(tmp_path / "r.json")) == ref


@pytest.mark.parametrize("field,value,match", [
    ("format", "other", "format: expected 'exo_gait_reference'"),
    ("format_version", 99, "format_version: expected 1"),
    ("joint_names", ["a"], "joint_names"),
    ("coefficients_model_rad", [[0.0, 1.0]], "coefficients_model_rad"),
    ("period_s", -1.0, "period"),
])
def test_load_rejects_bad_files_naming_file_and_field(tmp_path, field, value, match):
    d = _random_reference().to_dict()
    d[field] = value
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(d))
    with pytest.raises(GaitDataError, match=match) as exc:
        GaitReference.load(p)
    assert "bad.json" in str(exc.value)


def test_load_rejects_invalid_json(tmp_path):
    p = tmp_path / "x.json"
    p.write_text("{not json")
    with pytest.raises(GaitDataError, match="x.json: file: expected valid JSON"):
        GaitReference.load(p)


def test_constructor_validates():
    with pytest.raises(ParameterError, match="coefficients"):
        GaitReference(np.zeros((5, 3)), 1.0, source="s")
    with pytest.raises(ParameterError, match="period"):
        GaitReference(np.zeros((6, 3)), 0.0, source="s")
    with pytest.raises(ParameterError, match="coefficients"):
        GaitReference(np.full((6, 3), np.nan), 1.0, source="s")


def test_the_one_time_kernel_equals_the_series(rng):
    """GaitReference.evaluate(float) takes the fast kernel (fourier.SeriesKernel); it equals the
    general evaluate_series to rounding, at any time (negative and many cycles later too)."""
    from exo_gait_player.default import default_reference
    from exo_gait_player.fourier import evaluate_series

    for speed in (1.1, 1.2, 1.6):
        ref = default_reference(speed)
        for t in rng.uniform(-5.0, 50.0, 300):
            fast = ref.evaluate(float(t))
            slow = evaluate_series(ref.coefficients, ref.period, np.array(t))
            for f, s in zip(fast, slow):
                np.testing.assert_allclose(f, s, rtol=1e-13, atol=1e-12)
