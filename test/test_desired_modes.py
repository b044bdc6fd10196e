"""The desired trajectory from samples (exo_control.desired): known answers and cross-checks.

Hermite interpolation is exact on cubics (all three derivatives), the finite differences are
exact on parabolas (uniform and non-uniform spacing), hold returns the latest sample's values,
and on the embedded gait reference the streamed modes converge to the exact reference at the
expected orders as the sample rate grows."""

import numpy as np
import pytest

from exo_control.desired import (ReferenceMode, SampleNotAvailable, Samples, evaluate, hermite,
                                 sample_reference, sample_times)
from exo_dynamics.errors import ParameterError, ShapeError
from exo_gait_player.default import default_reference


class Poly:
    """q(t) = sum_j c_j t^j per joint: an exact reference with known derivatives."""

    def __init__(self, coeffs):
        self.c = np.asarray(coeffs, dtype=float)  # (degree + 1, 6)

    def evaluate(self, t):
        t = np.asarray(t, dtype=float)[..., None]
        p = np.polynomial.polynomial
        c = self.c
        d1 = np.array([p.polyder(c[:, j]) for j in range(6)]).T
        d2 = np.array([p.polyder(c[:, j], 2) for j in range(6)]).T
        val = lambda cc: sum(cc[k] * t ** k for k in range(len(cc)))  # noqa: E731
        return val(c), val(d1), val(d2)


def test_hermite_is_exact_on_cubics(rng):
    ref = Poly(rng.normal(size=(4, 6)))
    s = sample_reference(ref, 100.0, 0.5)
    for t in rng.uniform(0.0, 0.5, 50):
        got = evaluate(s, float(t), ReferenceMode.HERMITE)
        for g, w in zip(got, ref.evaluate(t)):
            np.testing.assert_allclose(g, w, rtol=1e-10, atol=1e-10)


def test_hermite_segment_end_points():
    q0, qd0, q1, qd1 = (np.full(6, v) for v in (1.0, -2.0, 3.0, 0.5))
    q, qd, _ = hermite(0.0, 0.01, q0, qd0, q1, qd1)
    np.testing.assert_array_equal(q, q0)
    np.testing.assert_allclose(qd, qd0, rtol=1e-14)
    q, qd, _ = hermite(0.01, 0.01, q0, qd0, q1, qd1)
    np.testing.assert_allclose(q, q1, rtol=1e-14)
    np.testing.assert_allclose(qd, qd1, rtol=1e-12)


@pytest.mark.parametrize("uniform", [True, False])
def test_finite_differences_are_exact_on_parabolas(rng, uniform):
    ref = Poly(rng.normal(size=(3, 6)))
    t = np.sort(rng.uniform(0, 1, 40)) if not uniform else np.arange(40) * 0.01
    q, qd, qdd = ref.evaluate(t)
    s = Samples(t, q, np.zeros_like(q))  # fd must not use the velocities
    for i in range(0, 39):
        tq = 0.5 * (t[i] + t[i + 1])
        gq, gqd, gqdd = evaluate(s, float(tq), ReferenceMode.FD)
        np.testing.assert_array_equal(gq, q[i])                      # held position
        np.testing.assert_allclose(gqd, qd[i], rtol=1e-8, atol=1e-8)  # derivative at the sample
        np.testing.assert_allclose(gqdd, qdd[i], rtol=1e-7, atol=1e-7)


def test_hold_returns_the_latest_sample():
    ref = default_reference(1.2)
    s = sample_reference(ref, 100.0, 1.0)
    for t, k in ((0.0, 0), (0.0099, 0), (0.01, 1), (0.2345, 23), (0.999, 99)):
        got = evaluate(s, t, ReferenceMode.HOLD)
        want = ref.evaluate(k * 10_000_000 * 1e-9)  # the sample time as the player computes it
        for g, w in zip(got, want):
            np.testing.assert_allclose(g, w, rtol=1e-13, atol=1e-12)  # array vs scalar evaluation


def test_times_within_a_picosecond_of_a_sample_are_on_it():
    s = sample_reference(default_reference(1.2), 100.0, 0.2)
    on = evaluate(s, 0.03, ReferenceMode.HERMITE)
    below = evaluate(s, 0.03 - 1e-15, ReferenceMode.HERMITE)  # k * h rounding, as offline
    for a, b in zip(on, below):
        np.testing.assert_array_equal(a, b)


def test_sample_times_are_the_players():
    np.testing.assert_array_equal(sample_times(0, 10_000_000, 4), [k * 10_000_000 * 1e-9 for k in range(4)])
    assert sample_times(5, 10, 2).tolist() == [5 * 1e-9, 15 * 1e-9]
    s = sample_reference(default_reference(1.2), 100.0, 0.05)
    assert s.t[-1] > 0.05 and len(s) == 7


def test_streamed_modes_converge_to_the_exact_reference():
    """Errors of each mode against the analytic reference, over a cycle, at 100 and 200 Hz:
    hermite position O(T^4), acceleration O(T^2); fd and hold position O(T) (held)."""
    ref = default_reference(1.2)
    t = np.linspace(0.0, ref.period, 997, endpoint=False)
    exact = ref.evaluate(t)

    def err(mode, rate):
        s = sample_reference(ref, rate, ref.period)
        got = [np.stack(x) for x in zip(*(evaluate(s, float(ti), mode) for ti in t))]
        return [np.abs(g - w).max() for g, w in zip(got, exact)]

    h100, h200 = err(ReferenceMode.HERMITE, 100.0), err(ReferenceMode.HERMITE, 200.0)
    assert h100[0] < 1e-5                       # rad: the 100 Hz stream costs < 1e-3 deg
    assert 12 < h100[0] / h200[0] < 20          # ~16: fourth order
    assert 3 < h100[2] / h200[2] < 5            # ~4: second order in acceleration
    f100, f200 = err(ReferenceMode.FD, 100.0), err(ReferenceMode.FD, 200.0)
    assert 1.7 < f100[0] / f200[0] < 2.3         # held: first order
    assert h100[0] < f100[0] / 100


def test_not_available_and_bad_input():
    s = Samples(np.array([0.0, 0.01]), np.zeros((2, 6)), np.zeros((2, 6)))
    with pytest.raises(SampleNotAvailable, match="before the first"):
        evaluate(s, -0.001, ReferenceMode.HERMITE)
    with pytest.raises(SampleNotAvailable, match="beyond the newest"):
        evaluate(s, 0.01, ReferenceMode.HERMITE)     # on the newest: its segment is not there
    with pytest.raises(SampleNotAvailable, match="need the sample after"):
        evaluate(s, 0.015, ReferenceMode.FD)
    with pytest.raises(ParameterError, match="expected samples with accelerations"):
        evaluate(s, 0.005, ReferenceMode.HOLD)
    with pytest.raises(ParameterError, match="expected a sampled mode"):
        evaluate(s, 0.005, ReferenceMode.EXACT)
    with pytest.raises(ParameterError, match="strictly increasing"):
        Samples(np.array([0.0, 0.0]), np.zeros((2, 6)), np.zeros((2, 6)))
    with pytest.raises(ShapeError, match=r"expected shape \(2, \.\.\., 6\)"):
        Samples(np.array([0.0, 0.01]), np.zeros((2, 5)), np.zeros((2, 6)))
    with pytest.raises(ParameterError, match=r"expected one of \['exact', 'hermite', 'hold', 'fd'\], got 'cubic'"):
        ReferenceMode.parse("cubic")
    assert ReferenceMode.parse("fd") is ReferenceMode.FD and ReferenceMode.HERMITE.lookahead == 1


def test_rows_are_carried_through(rng):
    """A batch (K, N, 6) of samples evaluates row by row like single rows."""
    ref = default_reference(1.2)
    s1 = sample_reference(ref, 100.0, 0.3)
    scale = rng.uniform(0.5, 1.5, size=(3, 1))
    sN = Samples(s1.t, s1.q[:, None] * scale, s1.qd[:, None] * scale, s1.qdd[:, None] * scale)
    for mode in (ReferenceMode.HERMITE, ReferenceMode.HOLD, ReferenceMode.FD):
        one = evaluate(s1, 0.1234, mode)
        many = evaluate(sN, 0.1234, mode)
        for a, b in zip(one, many):
            np.testing.assert_allclose(b, a[None] * scale, rtol=1e-12, atol=1e-15)


# ---------------------------------------------------------------------------------------------
# StreamBuffer: the controller node's view of the stream is evaluate() on the samples received


@pytest.mark.parametrize("mode", [ReferenceMode.HERMITE, ReferenceMode.FD])
def test_stream_buffer_is_evaluate_on_the_samples_received(rng, mode):
    from exo_control.desired import StreamBuffer

    ref = default_reference(1.2, extrapolate=True)
    s = sample_reference(ref, 100.0, 1.5)
    buf = StreamBuffer(mode)
    stamps = np.round(s.t * 1e9).astype(np.int64)
    for ns, q, qd in zip(stamps, s.q, s.qd):
        buf.push(int(ns), q, qd)
    # the state times of a 1 kHz lock-step run, as integer nanoseconds (the nodes' stamps)
    ks = np.r_[np.arange(0, 1490), rng.integers(0, 1490, 200)]  # in order (the node), then at random
    for k in ks:
        ns = int(k) * 1_000_000
        got = buf.evaluate(ns)
        want = evaluate(s, ns * 1e-9, mode)
        for g, w, scale in zip(got, want, (1.0, 10.0, 1000.0)):
            if mode is ReferenceMode.FD:
                assert np.array_equal(g, w)  # the same code on the same numbers: bit-identical
            else:  # hermite's fast path against the reference path, to rounding
                np.testing.assert_allclose(g, w, rtol=0, atol=1e-12 * scale)


def test_stream_buffer_look_ahead_rejects_and_trim(rng):
    from exo_control.desired import SampleRejected, StreamBuffer

    buf = StreamBuffer(ReferenceMode.HERMITE, capacity=8)
    with pytest.raises(SampleNotAvailable):
        buf.evaluate(0)
    q = rng.normal(size=6)
    buf.push(5_000_000, q, q)  # a stream that starts at 5 ms: times relative to its first stamp
    assert buf.time_of(15_000_000) == pytest.approx(0.01)
    with pytest.raises(SampleNotAvailable, match="beyond the newest"):
        buf.evaluate(6_000_000)  # the look-ahead sample is not there yet
    buf.push(15_000_000, q + 1, q)
    buf.evaluate(6_000_000)
    for bad_stamp in (15_000_000, 10_000_000):  # duplicate, out of order
        with pytest.raises(SampleRejected, match="out of order or duplicate"):
            buf.push(bad_stamp, q, q)
    with pytest.raises(SampleRejected, match="6 finite"):
        buf.push(25_000_000, [np.nan] * 6, q)
    with pytest.raises(SampleRejected, match="6 finite"):
        buf.push(25_000_000, q[:5], q)
    assert len(buf) == 2 and buf.newest_ns == 15_000_000
    for k in range(3, 20):  # past the capacity: the newer half is kept, evaluation unchanged
        buf.push(5_000_000 + k * 10_000_000, q + k, q)
    assert len(buf) <= 8
    got_q = buf.evaluate(5_000_000 + 180_000_000)[0]
    np.testing.assert_allclose(got_q, q + 18)
    assert buf.beyond_ns(5_000_000 + 200_000_000) == 10_000_000
    hq, hqd, hqdd = buf.hold()
    np.testing.assert_array_equal(hq, q + 19)
    assert not hqdd.any()
    with pytest.raises(ParameterError, match="hermite' or 'fd'"):
        StreamBuffer(ReferenceMode.HOLD)


# ---------------------------------------------------------------------------------------------
# StreamFollower: the controller node's stream logic, driven deterministically


def _follower_with(n_samples, mode=ReferenceMode.HERMITE, timeout=0.05, **kw):
    from exo_control.desired import StreamFollower

    ref = default_reference(1.2, extrapolate=True)
    f = StreamFollower(mode, ref if mode in (ReferenceMode.EXACT, ReferenceMode.HOLD) else None, timeout, **kw)
    s = sample_reference(ref, 100.0, 1.0)
    for k in range(n_samples):
        f.push(k * 10_000_000, s.q[k], s.qd[k])
    return f, ref, s


def test_follower_waits_for_samples_in_lock_step():
    from exo_control.desired import Wait

    f, ref, s = _follower_with(3)                    # samples at 0, 10, 20 ms
    assert f.at(15_000_000).held is False            # covered: [10, 20] ms
    assert f.at(20_000_000) is Wait.FOR_SAMPLES      # needs the sample at 30 ms: wait, no event
    assert f.take_events() == [] and f.held == 0
    f.push(30_000_000, s.q[3], s.qd[3])
    got = f.at(20_000_000)
    want = evaluate(s, 0.02, ReferenceMode.HERMITE)
    np.testing.assert_allclose(got.q, want[0], atol=1e-12)


def test_follower_holds_then_loses_then_resumes_when_the_stream_is_late():
    from exo_control.desired import Wait

    f, ref, s = _follower_with(3, timeout=0.05)
    assert f.at(21_000_000) is Wait.FOR_SAMPLES
    held = f.at(22_000_000, superseded=True)         # time moved on without us: hold the newest
    assert held.held and np.array_equal(held.q, s.q[2]) and not held.qdd.any()
    held = f.at(23_000_000)                          # late from now on: at once, no waiting
    assert held.held and f.held == 2
    assert f.at(70_000_000).held                     # 50 ms past the newest sample: still held
    assert f.at(71_000_000) is f.at(72_000_000) is Wait.STREAM_LOST   # beyond: no command
    assert f.take_events() == [("desired_stream_lost", {"stamp_ns": 71_000_000, "newest_sample_ns": 20_000_000,
                                                         "stream_timeout_s": 0.05})]
    assert f.unanswered == 2
    for k in range(3, 10):
        f.push(k * 10_000_000, s.q[k], s.qd[k])
    back = f.at(75_000_000)
    assert not back.held
    assert f.take_events() == [("desired_stream_resumed", {"stamp_ns": 75_000_000})]
    assert f.at(90_000_000) is Wait.FOR_SAMPLES     # covered again: waiting is back


@pytest.mark.parametrize("mode", [ReferenceMode.EXACT, ReferenceMode.HOLD])
def test_follower_exact_and_hold_from_the_reference(mode):
    from exo_control.desired import Wait

    f, ref, s = _follower_with(3, mode=mode)
    got = f.at(14_000_000)
    t_ref = 0.014 if mode is ReferenceMode.EXACT else 0.01   # hold: the latest sample's time
    for g, w in zip((got.q, got.qd, got.qdd), ref.evaluate(t_ref)):
        np.testing.assert_array_equal(g, w)
    # hold matches the offline hold on sampled values (accelerations included)
    if mode is ReferenceMode.HOLD:
        for g, w in zip((got.q, got.qd, got.qdd), evaluate(s, 0.014, ReferenceMode.HOLD)):
            np.testing.assert_allclose(g, w, atol=1e-12)
        assert f.at(25_000_000) is Wait.FOR_SAMPLES      # no sample after it yet: not sure it is the latest
    else:
        assert not f.at(500_000_000).held                 # exact needs only phase 0


def test_follower_refuses_a_missing_reference():
    from exo_control.desired import StreamFollower

    with pytest.raises(ParameterError, match="reference_mode exact: expected the analytic reference"):
        StreamFollower(ReferenceMode.EXACT)
    with pytest.raises(ParameterError, match="stream_timeout_s: expected a finite number of seconds >= 0"):
        StreamFollower(ReferenceMode.HERMITE, stream_timeout_s=-1)


def test_follower_answers_a_waiting_state_once_the_stream_has_no_publisher():
    """Lock-step with a dead player: nothing supersedes the waiting state, so the publisher's
    departure makes it late (held within the timeout, then lost); a new sample undoes it."""
    from exo_control.desired import Wait

    f, ref, s = _follower_with(3, timeout=0.05)     # samples at 0, 10, 20 ms
    assert f.at(21_000_000) is Wait.FOR_SAMPLES
    f.source_gone()
    held = f.at(21_000_000)                          # the same state, answered on the newest sample
    assert held.held and np.array_equal(held.q, s.q[2]) and f.take_events() == []
    assert f.at(71_000_000) is Wait.STREAM_LOST
    assert [k for k, _ in f.take_events()] == ["desired_stream_lost"]
    f.push(30_000_000, s.q[3], s.qd[3])              # a publisher again: samples cover, waiting is back
    assert not f.at(25_000_000).held
    assert f.at(35_000_000) is Wait.FOR_SAMPLES
