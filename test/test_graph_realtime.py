"""Real time (issue #20 items 3-4) in the running graph: the process measures' outcomes are in
the bag (typed), the composed plant answers through the direct link and the separate form does
not, and exo-analyze's loss of a real-time run is typed and agrees with the plant's counts.

Never timed: a real-time run on a loaded machine may be degraded (and often is on this shared
machine); the tests check that it says so consistently, not that it is fast. Every wait is on a
process exit."""

from __future__ import annotations

import json

import pytest

from exo_analysis.analysis import analyze_bags, load_bag
from exo_analysis.cli import main as analyze
from exo_analysis.realtime_loss import RMSE_RATIO_TARGET, realtime_loss
from exo_bringup.bringup import main as bringup
from exo_ros_common.realtime import Measure, Outcome
from exo_sim.stepping import NO_COMMAND_APPLIED, Shortfall

pytestmark = pytest.mark.ros


def _run(out, *extra):
    from exo_ros_common.domain import allocate_domain, release_domain

    domain = allocate_domain()
    try:
        code = bringup(["--controller", "ct", "--seed", "3", "--cycles", "1", "--bag-dir", str(out),
                        "--domain-id", str(domain), "--no-analyze", *extra])
    finally:
        release_domain(domain)
    assert code in (0, 1), code
    bag = next(p for p in sorted(out.iterdir()) if p.is_dir())
    fin = [e for e in load_bag(bag).events if e.get("event") == "finished"]
    # exit 1 only for the documented case: no period ran on a command (a starved machine)
    assert code == 0 or (fin and fin[-1]["reason"] == NO_COMMAND_APPLIED), code
    return bag


@pytest.fixture(scope="module")
def lockstep_bag(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("ls"))


@pytest.fixture(scope="module")
def realtime_bags(tmp_path_factory):
    return {"composed": _run(tmp_path_factory.mktemp("rt_c"), "--mode", "realtime"),
            "separate": _run(tmp_path_factory.mktemp("rt_s"), "--mode", "realtime", "--separate")}


def _events(bag, kind):
    return [e for e in load_bag(bag).events if e.get("event") == kind]


@pytest.mark.parametrize("form", ["composed", "separate"])
def test_the_bag_says_under_which_measures_it_was_recorded(realtime_bags, form):
    bag = realtime_bags[form]
    started, fin = _events(bag, "started")[-1], _events(bag, "finished")[-1]
    for ev in (started, fin, _events(bag, "controller_summary")[-1]):
        rt = ev["realtime"]
        assert set(rt) == {m.value for m in Measure}
        for m in Measure:  # typed: one of the outcomes, whatever this machine permits
            Outcome(rt[m.value]["outcome"])
    assert Outcome(fin["realtime"]["gc"]["outcome"]) is Outcome.APPLIED  # the default: frozen, off in the run
    assert fin["gc"]["mode"] == "freeze_disable" and fin["gc"]["collections"] == 0
    assert started["direct_controller"] is (form == "composed")
    assert _events(bag, "realtime"), "the controller's realtime event"


def test_lockstep_applies_no_realtime_measure(lockstep_bag):
    started = _events(lockstep_bag, "started")[-1]
    assert started["realtime"] is None and "realtime" not in _events(lockstep_bag, "finished")[-1]
    assert started["direct_controller"] is True  # composed by default: linked in lock-step too


@pytest.mark.parametrize("form", ["composed", "separate"])
def test_the_loss_is_typed_and_agrees_with_the_plants_counts(realtime_bags, lockstep_bag, form):
    bag = realtime_bags[form]
    fin = _events(bag, "finished")[-1]
    rows = analyze_bags([bag])[0]
    ref = analyze_bags([lockstep_bag])[0]
    loss = realtime_loss(load_bag(bag).events, rows, ref, str(bag))
    assert loss.sustained is fin["sustained"]
    assert len(loss.shortfalls) == len(fin["not_sustained"]) and all(isinstance(s, Shortfall) for s in loss.shortfalls)
    assert loss.sustained == (not loss.shortfalls)
    assert loss.safe_torque_periods == fin["safe_steps"] and loss.periods == fin["steps"]
    assert loss.safe_torque_share == pytest.approx(fin["safe_steps"] / fin["steps"])
    # the host's share of the CPU time over the run (Linux: /proc/stat), carried into the loss
    assert fin["host_steal_share"] is not None and 0.0 <= fin["host_steal_share"] <= 1.0
    assert loss.host_steal_share == fin["host_steal_share"]
    if loss.rmse_ratio is not None:
        assert loss.within_target == (loss.rmse_ratio <= RMSE_RATIO_TARGET and loss.command_timeouts == 0)
    assert realtime_loss(load_bag(lockstep_bag).events, ref) is None  # lock-step: nothing lost


def test_exo_analyze_reports_the_loss(realtime_bags, lockstep_bag, tmp_path, capsys):
    bag = realtime_bags["composed"]
    assert analyze([str(bag), "--lockstep-reference", str(lockstep_bag), "--no-figures", "--json",
                    "--out", str(tmp_path / "a")]) == 0
    out = json.loads(capsys.readouterr().out)
    loss = out["realtime"][str(bag)]
    assert {"sustained", "shortfalls", "safe_torque_share", "late_share", "rmse_ratio", "within_target"} <= set(loss)
    assert all(Shortfall(s) for s in loss["shortfalls"])
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    assert summary["realtime"][str(bag)]["periods"] == loss["periods"]


def test_exo_analyze_refuses_a_missing_reference(realtime_bags, tmp_path, capsys):
    assert analyze([str(realtime_bags["composed"]), "--lockstep-reference", str(tmp_path / "nope"),
                    "--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err
    assert "--lockstep-reference" in err and "nope" in err and err.count("\n") == 1
