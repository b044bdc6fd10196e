"""Model mismatch of the controller (issue #12 item 3)."""

import json

import numpy as np
import pytest

from exo_dynamics import ExoModel, ParameterError
from exo_gait_player.default import default_reference
from exo_sim.experiment import Condition, ExperimentSpec, run_experiment
from exo_sim.experiment_cli import main
from exo_sim.mismatch import ModelMismatch


@pytest.fixture(scope="module")
def cond():
    return (Condition("M01 (1.2 m/s)", ExoModel.from_subject("M01"), default_reference(1.2), speed_m_s=1.2),)


def rows(cond, mismatch=None):
    kw = {} if mismatch is None else {"model_mismatch": mismatch}
    return run_experiment(ExperimentSpec(conditions=cond, trials=3, seed=2, **kw))


def test_mismatch_zero_is_the_exact_model_bitwise(cond):
    exact, zero = rows(cond), rows(cond, ModelMismatch(0.0, True))
    for a, b in zip(exact.rows, zero.rows):
        assert a.metrics == b.metrics and a.diverged == b.diverged
    for key, tr in exact.traces.items():
        for k in ("q_deg", "tau", "tau_ff", "tau_fb"):
            assert np.array_equal(getattr(tr, k), getattr(zero.traces[key], k), equal_nan=True), (key, k)
    # the rebuilt model has the same parameters
    m = cond[0].plant
    assert ModelMismatch().controller_model(m).subject.masses == m.subject.masses


def test_mismatch_changes_model_based_laws_only(cond):
    exact = rows(cond)
    wrong = rows(cond, ModelMismatch(0.3, False))
    by = {(r.controller, r.trial): r for r in exact.rows}
    for r in wrong.rows:
        e = by[(r.controller, r.trial)]
        d = r.to_dict()
        assert d["controller_mass_error"] == 0.3 and d["controller_exoskeleton_known"] is False
        if r.controller == "pd":  # PD uses no model
            assert r.metrics == e.metrics
        else:
            assert r.rmse_deg != e.rmse_deg
    m = cond[0].plant
    c = ModelMismatch(0.3, False).controller_model(m)
    human = m.subject.without_exoskeleton().masses
    assert c.subject.masses == pytest.approx(tuple(1.3 * x for x in human), rel=1e-15)
    assert c.subject.lengths == m.subject.lengths


def test_validated_and_cli(tmp_path, capsys):
    for bad in (-1.0, float("inf"), True):
        with pytest.raises(ParameterError, match="mass_error: expected"):
            ModelMismatch(bad)
    out = tmp_path / "exp"
    assert main(["--subject", "M01", "--speed", "1.2", "--trials", "1", "--controller", "ct",
                 "--controller-mass-error", "-0.1", "--controller-without-exoskeleton",
                 "--out", str(out), "--no-figures", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["settings"]["model_mismatch"] == {"controller_mass_error": -0.1,
                                                 "controller_exoskeleton_known": False}
    assert json.loads((out / "results.json").read_text())[0]["controller_mass_error"] == -0.1
