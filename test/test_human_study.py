"""The human-in-the-loop study's pieces (exo_study.human_study): a stateful law carries its state
through the coupled trial's calls as the law's own stepping says, a point's rows are the trial's
metrics, and the summaries (Monte Carlo band, equal tracking, CT's advantage) give known answers
on hand-made rows, divergence reported as such."""

import numpy as np
import pytest

from exo_control.laws import make_law
from exo_dynamics import ExoModel
from exo_study.human_study import (LAWS, Point, SampledLaw, ct_advantage, equal_tracking, points, run_point,
                                   summarize)

MODEL = ExoModel.from_subject("M01")


def test_sampled_law_advances_the_adaptive_state_and_leaves_stateless_laws_alone():
    rng = np.random.default_rng(0)
    q, qd, q_d, qd_d, qdd_d = (rng.normal(0, 0.1, (3, 6)) for _ in range(5))
    ada = make_law("adaptive", MODEL)
    wrapped = SampledLaw(ada, 3, 1e-3)
    s0 = wrapped.state.copy()
    tau0 = wrapped(q, qd, q_d, qd_d, qdd_d)
    ref = ada.torque(s0, 0.0, q, qd, q_d, qd_d, qdd_d, dt=1e-3, parts=False)
    np.testing.assert_array_equal(tau0, ref.tau)
    np.testing.assert_array_equal(wrapped.state, ref.state)
    assert not np.array_equal(wrapped.state, s0)  # the estimate moved
    tau1 = wrapped(q, qd, q_d, qd_d, qdd_d)
    np.testing.assert_array_equal(tau1, ada.torque(ref.state, 1e-3, q, qd, q_d, qd_d, qdd_d, dt=1e-3, parts=False).tau)
    ct = make_law("ct", MODEL)
    np.testing.assert_array_equal(SampledLaw(ct, 3, 1e-3)(q, qd, q_d, qd_d, qdd_d), ct(q, qd, q_d, qd_d, qdd_d))


def test_run_point_rows_and_pd_divergence():
    """CT on soft cuffs gives finite numbers per trial; PD at 1 kHz on the default cuffs diverges
    in every trial and its rows carry no numbers."""
    ct = run_point(Point("factorial", "ct", 0.25, 10.0, 0.5), trials=2, seed=0)
    assert len(ct) == 2 and not any(r["diverged"] for r in ct)
    assert all(r["force_rms_n"] > 0 and r["human_rmse_deg"] > 0 and r["normal_peak_max_n"] >= 0 for r in ct)
    pd = run_point(Point("factorial", "pd"), trials=2, seed=0)
    assert all(r["diverged"] and r["force_rms_n"] is None and r["diverged_at_s"] < 0.1 for r in pd)


def _row(law, scale, trial, rmse, force, diverged=False, part="gains", rate=1000.0, f=1.0):
    return {"part": part, "law": law, "stiffness_factor": f, "normal_stiffness_kn_m": 4.5 * f, "passive": True,
            "misalignment_mm": 0.0, "effort": 0.0, "gain_scale": scale, "rate_hz": rate, "trial": trial,
            "diverged": diverged, "force_rms_n": None if diverged else force, "normal_peak_max_n": None if diverged else force,
            "human_rmse_deg": None if diverged else rmse, "exo_rmse_deg": None if diverged else rmse,
            "torque_rms_nm": None if diverged else 1.0}


def test_summaries_give_known_answers():
    rows = []
    for t in range(4):  # law a: force 10 at rmse 1, 20 at rmse 3; law b: 5 at 1, 7 at 3 (b loads less)
        rows += [_row("a", 1.0, t, 1.0, 10.0, part="factorial", rate=2000.0), _row("a", 2.0, t, 3.0, 20.0, rate=2000.0),
                 _row("b", 1.0, t, 1.0, 5.0, part="factorial", rate=2000.0), _row("b", 2.0, t, 3.0, 7.0, rate=2000.0),
                 _row("c", 1.0, t, 0.0, 0.0, diverged=True, part="factorial", rate=2000.0),
                 _row("b", 2.0, t, 2.0, 1.0, rate=1000.0)]  # another rate: not part of the comparison
    s = summarize(rows)
    c = next(x for x in s if x["law"] == "c")
    assert c["diverged"] == 4 and c["force_rms_n_mean"] is None  # divergence, never a number
    eq = equal_tracking(s, ("a", "b", "c"), n_targets=3)
    assert [r["human_rmse_deg"] for r in eq] == [1.0, 2.0, 3.0]
    assert eq[1]["a_force_rms_n"] == pytest.approx(15.0) and eq[1]["b_force_rms_n"] == pytest.approx(6.0)
    assert all(r["least_load"] == "b" and r["c_force_rms_n"] is None for r in eq)
    rigid = [{"law": "pd", "rate_hz": 1000.0, "trial": t, "diverged": False, "exo_rmse_deg": 2.0} for t in range(2)]
    rigid += [{"law": "ct", "rate_hz": 1000.0, "trial": t, "diverged": False, "exo_rmse_deg": 0.5} for t in range(2)]
    coupled = [_row("pd", 1.0, t, 0.0, 0.0, diverged=True, part="factorial") for t in range(2)]
    coupled += [_row("ct", 1.0, t, 4.0, 1.0, part="factorial") for t in range(2)]
    coupled += [_row("pd", 1.0, t, 2.0, 1.0, part="factorial", rate=2000.0) for t in range(2)]
    coupled += [_row("ct", 1.0, t, 4.0, 1.0, part="factorial", rate=2000.0) for t in range(2)]
    adv = {(a["plant"], a["rate_hz"]): a for a in ct_advantage(coupled, rigid)}
    assert adv[("rigid", 1000.0)]["ct_improvement_percent"] == pytest.approx(75.0)
    assert adv[("coupled", 1000.0)]["ct_improvement_percent"] is None and adv[("coupled", 1000.0)]["pd_diverged"] == 2
    assert adv[("coupled", 2000.0)]["ct_improvement_percent"] == pytest.approx(-100.0)


def test_the_study_covers_the_issue_grid():
    pts = points()
    fact = [p for p in pts if p.part == "factorial"]
    assert {p.law for p in fact} == set(LAWS)
    assert {p.misalignment_mm for p in fact} == {0.0, 10.0, 20.0} and {p.effort for p in fact} == {0.0, 0.5, 1.0}
    ks = sorted({p.normal_stiffness_kn_m for p in fact})
    assert ks[0] <= 1.2 and ks[-1] >= 40.0  # soft to stiff within the documented 0.5-50 kN/m
