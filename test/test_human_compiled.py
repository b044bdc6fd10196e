"""The coupled plant's compiled path (exo_human.compiled) against the numpy reference path:
accelerations and cuff forces on random states (everything on: misalignment, passive moments,
damping, the wearer's effort), and whole closed-loop trials: the whole-loop kernel (a registered
law inside it) on CT, PD at 2 kHz, PD+G, the stateful adaptive and sliding-mode laws, with and
without the wearer's effort and misalignment, per-row references, PD's divergence at 1 kHz and a
mixed batch where only some rows diverge; the per-period path of a plain callable law."""

from dataclasses import replace

import numpy as np
import pytest

from exo_control.laws import make_law
from exo_dynamics import ExoModel
from exo_gait_player.default import default_reference
from exo_human import CoupledPlant, CoupledSettings, HumanParams, run_trials, simulate_coupled
from exo_human.compiled import CompiledCoupled
from exo_dynamics.errors import ParameterError
from exo_study.protocol import initial_offsets_deg

MODEL = ExoModel.from_subject("M01")
REF = default_reference(1.2)


def _plant(effort=0.5):
    p = HumanParams.load().with_misalignment_mm(hip=(5.0, -3.0), knee=(2.0, 12.0), ankle=(-4.0, 8.0))
    return CoupledPlant(MODEL.subject, replace(p, human_effort=effort), reference=REF.evaluate)


def test_accelerations_and_cuff_forces_equal_numpy_on_random_states():
    plant = _plant()
    fast = CompiledCoupled(plant)
    rng = np.random.default_rng(1)
    q_e = REF.evaluate(0.3)[0] + rng.normal(0, 0.1, (200, 6))
    q_h = plant.settle_human(q_e) + rng.normal(0, 0.02, (200, 6))   # deformed cuffs
    x = plant.pack_state(q_h, q_e, rng.normal(0, 2, (200, 6)), rng.normal(0, 2, (200, 6)))
    tau = rng.normal(0, 30, (200, 6))
    ref = plant.accelerations(x, tau, 0.37)
    got = fast.accelerations(x, tau, 0.37)
    assert np.abs(ref).max() > 10  # not a comparison of zeros
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
    fr = plant.cuff_forces(x)
    np.testing.assert_allclose(fast.cuff_forces(x), fr, rtol=1e-12, atol=1e-12 * np.abs(fr).max())
    no_passive = CoupledPlant(MODEL.subject, replace(plant.params, passive_scale=0.0, human_effort=0.0))
    np.testing.assert_allclose(CompiledCoupled(no_passive).accelerations(x, tau), no_passive.accelerations(x, tau),
                               rtol=1e-12, atol=1e-12 * np.abs(ref).max())


@pytest.mark.parametrize("law", ["ct", "pd"])
def test_closed_loop_trials_equal_numpy(law):
    """0.3 s of 6 trials: encoder and human angles to 1e-9 rad, cuff RMS to 1e-6 N; PD diverges
    on the default cuffs at the same time on both paths."""
    plant = _plant()
    off = initial_offsets_deg(0, 0, 6)
    a = run_trials(plant, make_law(law, MODEL), REF, off, duration=0.3).result
    b = run_trials(plant, make_law(law, MODEL), REF, off, duration=0.3,
                   settings=CoupledSettings(engine="compiled")).result
    np.testing.assert_array_equal(a.diverged, b.diverged)
    np.testing.assert_allclose(b.diverged_at_s, a.diverged_at_s, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.q_exo, a.q_exo, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.q_human, a.q_human, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.cuff_rms, a.cuff_rms, rtol=0, atol=1e-6)
    assert a.diverged.all() == (law == "pd")


# --------------------------------------------------------------------------- the whole-loop kernel
def _aligned(effort=0.0):
    return CoupledPlant(MODEL.subject, replace(HumanParams.load(), human_effort=effort), reference=REF.evaluate)


def _assert_same(a, b):
    """Kernel (b) against numpy (a): angles and rates to 1e-9 (rad, rad/s), torque to 1e-7 N m,
    cuff forces, RMS and peak to 1e-8 N (forces of 1-100 N: 1e-10 relative or better), the same
    NaN pattern (diverged rows frozen), the same divergence flags, times and step counts."""
    np.testing.assert_array_equal(b.diverged, a.diverged)
    np.testing.assert_allclose(b.diverged_at_s, a.diverged_at_s, rtol=0, atol=1e-12)
    for key in ("q_exo", "q_human", "q_d"):
        np.testing.assert_allclose(getattr(b, key), getattr(a, key), rtol=0, atol=1e-9)
    for key in ("qd_exo", "qd_human", "qd_d"):
        np.testing.assert_allclose(getattr(b, key), getattr(a, key), rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.tau, a.tau, rtol=0, atol=1e-7)
    for key in ("cuff_force", "cuff_rms", "cuff_peak"):
        np.testing.assert_allclose(getattr(b, key), getattr(a, key), rtol=0, atol=1e-8)
    for key in ("rk4_steps", "control_periods", "substeps"):
        assert b.info[key] == a.info[key], key


CASES = {  # name: (law, control rate Hz, plant, trials, duration s)
    "ct_effort_misaligned": ("ct", 1000.0, lambda: _plant(0.5), 4, 0.3),
    "ct_passive_aligned": ("ct", 1000.0, lambda: _aligned(0.0), 3, 0.3),
    "pd_2khz_effort_misaligned": ("pd", 2000.0, lambda: _plant(1.0), 3, 0.3),
    "pd_g_2khz_aligned_effort": ("pd_g", 2000.0, lambda: _aligned(0.5), 3, 0.3),
    "adaptive_2khz_effort_misaligned": ("adaptive", 2000.0, lambda: _plant(0.5), 3, 0.3),
    "sliding_mode_2khz_passive_misaligned": ("sliding_mode", 2000.0, lambda: _plant(0.0), 3, 0.2),
    "pd_1khz_diverges": ("pd", 1000.0, lambda: _plant(0.5), 4, 0.3),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_whole_loop_kernel_equals_numpy(case):
    name, rate, make_plant, trials, duration = CASES[case]
    plant = make_plant()
    off = initial_offsets_deg(3, 0, trials)
    settings = CoupledSettings(control_rate_hz=rate)
    a = run_trials(plant, make_law(name, MODEL), REF, off, duration=duration, settings=settings).result
    b = run_trials(plant, make_law(name, MODEL), REF, off, duration=duration,
                   settings=replace(settings, engine="compiled")).result
    _assert_same(a, b)
    assert np.abs(a.cuff_force[:, :2]).max() > 1.0  # loaded cuffs, not a comparison of zeros
    assert a.diverged.all() == (case == "pd_1khz_diverges")


def test_stateful_law_state_advances_once_per_update_on_both_paths():
    """The adaptive law's estimate moves: the kernel and the numpy path with a registered law
    equal the numpy path driven by a Python wrapper that advances the state itself
    (exo_study.human_study.SampledLaw, a plain callable), and differ from the law frozen at its
    initial state."""
    from exo_study.human_study import SampledLaw

    plant = _plant(0.5)
    off = initial_offsets_deg(4, 0, 3)
    law = make_law("adaptive", MODEL)
    fast = CoupledSettings(control_rate_hz=2000.0)
    numpy_law = run_trials(plant, law, REF, off, duration=0.3, settings=fast).result
    kernel = run_trials(plant, law, REF, off, duration=0.3, settings=replace(fast, engine="compiled")).result
    wrapped = run_trials(plant, SampledLaw(law, 3, 0.5e-3), REF, off, duration=0.3, settings=fast).result
    frozen = run_trials(plant, lambda *a: law(*a), REF, off, duration=0.3, settings=fast).result
    assert not wrapped.diverged.any()
    _assert_same(wrapped, numpy_law)
    _assert_same(wrapped, kernel)
    assert np.abs(frozen.tau - wrapped.tau).max() > 1e-3


def test_mixed_divergence_freezes_only_the_rows_that_leave():
    """CT with a divergence threshold inside the spread of the rows' errors: the rows that cross it
    stop there (frozen, NaN on), the others run the whole trial; both paths alike."""
    plant = _aligned(0.5)
    off = initial_offsets_deg(0, 0, 6)
    # these rows' largest errors over 0.2 s are 0.094-0.105 rad: 0.1 stops about half of them mid-trial
    settings = CoupledSettings(divergence_error_rad=0.1)
    a = run_trials(plant, make_law("ct", MODEL), REF, off, duration=0.2, settings=settings).result
    b = run_trials(plant, make_law("ct", MODEL), REF, off, duration=0.2,
                   settings=replace(settings, engine="compiled")).result
    _assert_same(a, b)
    assert a.diverged.any() and not a.diverged.all()
    assert len(set(a.diverged_at_s[a.diverged].tolist())) > 1 and np.nanmin(a.diverged_at_s) > 0.01
    assert np.isnan(a.cuff_rms[a.diverged]).all() and np.isfinite(a.cuff_rms[~a.diverged]).all()


def test_per_row_reference_and_plain_callable_law():
    """A reference with one row per trial (each shifted by its own constant) takes the kernel's
    per-row table; a plain callable law (no registered code) takes the per-period compiled path;
    both equal the numpy path."""
    plant = _plant(0.5)
    n = 3
    shift = np.linspace(-0.02, 0.02, n)[:, None] * np.ones(6)

    def rows(t):
        q, qd, qdd = REF.evaluate(t)
        return q + shift, np.broadcast_to(qd, (n, 6)), np.broadcast_to(qdd, (n, 6))

    q0, qd0, _ = rows(0.0)
    law = make_law("ct", MODEL)
    for fn in (law, lambda *a: law(*a)):
        a = simulate_coupled(plant, fn, rows, q0, qd0, 0.2)
        b = simulate_coupled(plant, fn, rows, q0, qd0, 0.2, CoupledSettings(engine="compiled"))
        _assert_same(a, b)
        np.testing.assert_allclose(a.q_d[:, 0], q0, rtol=0, atol=1e-15)


def test_engine_is_checked():
    with pytest.raises(ParameterError, match="engine: expected one of"):
        CoupledSettings(engine="fast")
