"""The coupled plant's compiled path (exo_human.compiled) against the numpy reference path:
accelerations and cuff forces on random states (everything on: misalignment, passive moments,
damping, the wearer's effort), and whole closed-loop trials (CT, PD's divergence)."""

from dataclasses import replace

import numpy as np
import pytest

from exo_control.laws import make_law
from exo_dynamics import ExoModel
from exo_gait_player.default import default_reference
from exo_human import CoupledPlant, CoupledSettings, HumanParams, run_trials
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


def test_engine_is_checked():
    with pytest.raises(ParameterError, match="engine: expected one of"):
        CoupledSettings(engine="fast")
