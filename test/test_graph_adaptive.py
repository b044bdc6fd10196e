"""The laws beyond the paper through the node graph (issue #22 items 4-5), real processes,
lock-step: ``adaptive`` and ``sliding_mode`` selected at start give the offline runner's metrics
per cycle over a two-cycle run (``exo-experiment --cycles``'s rows) to 1e-6 deg; the adaptive
estimate travels on ``/exo_controller/law_state`` (exo_control.law_state), is recorded, starts at
the controller's model, is the one the published torque used, and is read per cycle by
exo-analyze; switched at run time, the law starts from its documented initial state at every
switch.

Every wait is on an observed fact (a message seen, a process exit), with a deadline that only
bounds a hang."""

import json

import numpy as np
import pytest

from exo_analysis.analysis import analyze_bags, load_bag
from exo_analysis.estimate import load_estimate
from exo_bag.cdr import decode_joint_trajectory
from exo_bag.reader import read_bag
from exo_bringup.bringup import main as bringup
from exo_control.desired import ReferenceMode
from exo_control.law_state import ADAPTIVE_STATE_NAMES
from exo_control.laws import make_law
from exo_dynamics import ExoModel
from exo_dynamics.joints import JOINT_NAMES
from exo_gait_player.default import default_reference
from exo_ros_common.topics import ControllerStatePoint as Pt
from exo_sim.simulate import SimSettings
from exo_study.experiment import Condition, ExperimentSpec, run_experiment

from graph_harness import DEADLINE_S, Graph, client_node

pytestmark = pytest.mark.ros

SPEED = 1.2
CYCLES = 2
PARITY_KEYS = ["rmse_deg", "max_error_deg", "sse_deg", "torque_rms_nm", "torque_rms_feedback_nm",
               "torque_rms_feedforward_nm", *[f"rmse_{j}_deg" for j in JOINT_NAMES],
               *[f"torque_rms_{j}_nm" for j in JOINT_NAMES]]
LAWS = ("adaptive", "sliding_mode")


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    """One exo-bringup call: adaptive and sliding mode, two cycles each, seed 3 (hermite)."""
    from exo_ros_common.domain import allocate_domain, release_domain

    out = tmp_path_factory.mktemp("adaptive_bags")
    domain = allocate_domain()
    try:
        code = bringup(["--controller", *LAWS, "--subject", "M01", "--speed", str(SPEED), "--seed", "3",
                        "--cycles", str(CYCLES), "--bag-dir", str(out), "--domain-id", str(domain),
                        "--no-analyze"])
    finally:
        release_domain(domain)
    assert code == 0
    found = {p.name.split("_M01_", 1)[-1]: p for p in out.iterdir() if p.is_dir()}
    assert sorted(found) == sorted(LAWS)
    return found


def _offline(cycles=CYCLES):
    spec = ExperimentSpec(
        conditions=(Condition("M01", ExoModel.from_subject("M01"), default_reference(SPEED)),),
        controllers=LAWS, trials=1, seed=3, modes=(SimSettings("sampled", 1000.0),),
        reference_mode=ReferenceMode.HERMITE, reference_rate_hz=100.0, cycles=cycles)
    return {(r["controller"], r.reading.cycle): r for r in run_experiment(spec).rows}


def test_new_laws_graph_equals_offline_per_cycle(bags):
    """Both laws selected at start (the controller parameter, via exo-bringup --controller), two
    cycles in lock-step: each cycle's metrics = the offline runner's ``cycles=2`` row to 1e-6 deg."""
    offline = _offline()
    for law, bag in bags.items():
        rows, _, problems = analyze_bags([bag])
        assert not [p for p in problems[str(bag)] if "split" in p or "missing" in p], problems
        assert [r["cycle"] for r in rows] == list(range(CYCLES))
        for r in rows:
            o = offline[(law, r["cycle"])]
            assert r["controller"] == law and not o.diverged
            for k in PARITY_KEYS:
                assert r[k] == pytest.approx(o[k], abs=1e-6), (law, r["cycle"], k)
    # adaptation acts across cycles: the adaptive law's second cycle tracks better than its first
    assert offline[("adaptive", 1)]["rmse_deg"] < offline[("adaptive", 0)]["rmse_deg"]


def test_estimate_recorded_starts_at_the_model_and_is_the_one_used(bags):
    """The estimate on the law-state topic: named by parameter, first value = theta_hat(0) = the
    controller's model, and at every published stamp the torque the controller published (its
    controller state's output) is the law's at that estimate, to 1e-9 N m."""
    bag = bags["adaptive"]
    est = load_estimate(bag)
    assert est is not None and est.law == "adaptive" and est.names == ADAPTIVE_STATE_NAMES
    law = make_law("adaptive", ExoModel.from_subject("M01"))
    x0 = law.initial_state()
    np.testing.assert_array_equal(est.values[0], x0)
    assert np.abs(est.values[-1] - x0).max() > 1e-6          # the estimate moved
    # one per controller state (every 10th state) and the law's first state
    data = read_bag(bag, raw_topics=["/exo_controller/controller_state"])
    states = [decode_joint_trajectory(d) for _, d in data.raw["/exo_controller/controller_state"]]
    by_stamp = {s.stamp_ns: s for s in states}
    assert set(est.stamp_ns.tolist()) == set(by_stamp)
    order = [list(states[0].joint_names).index(j) for j in JOINT_NAMES]
    checked = 0
    for stamp, x in zip(est.stamp_ns[::7], est.values[::7]):
        s = by_stamp[int(stamp)]
        p = [{f: np.asarray(pt[f], dtype=float)[order] if len(pt[f]) else None for f in pt}
             for pt in s.points]
        ref, fb = p[Pt.REFERENCE], p[Pt.FEEDBACK]
        out = law.torque(x, 0.0, fb["positions"], fb["velocities"], ref["positions"], ref["velocities"],
                         ref["accelerations"], dt=1e-3)
        np.testing.assert_allclose(out.tau, p[Pt.OUTPUT]["effort"], rtol=0, atol=1e-9)
        checked += 1
    assert checked >= 20
    # per cycle (exo-analyze's split): the start of cycle 0 is theta_hat(0); each cycle ends elsewhere
    rows = est.per_cycle()
    assert [(r["cycle"], r["point"]) for r in rows] == [(c, p) for c in range(CYCLES) for p in ("start", "end")]
    assert [rows[0][n] for n in ADAPTIVE_STATE_NAMES] == x0.tolist()


def test_exo_analyze_writes_the_estimate(bags, tmp_path):
    from exo_analysis.cli import main as analyze

    out = tmp_path / "analysis"
    assert analyze([str(bags["adaptive"]), str(bags["sliding_mode"]), "--out", str(out)]) == 0
    lines = (out / "estimate_cycles.csv").read_text().splitlines()
    assert lines[0].split(",")[:5] == ["bag", "law", "cycle", "point", "t_s"]
    assert len(lines) == 1 + 2 * CYCLES                     # the sliding-mode bag has no estimate
    assert (out / "estimate_0.png").stat().st_size > 0 and not (out / "estimate_1.png").exists()


def recorded(bag, topic: str) -> int:
    """Messages of ``topic`` the recorder has on disk (its metadata.yaml, rewritten at every flush)."""
    import yaml

    try:
        info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    except (OSError, KeyError, TypeError, yaml.YAMLError):
        return 0
    return sum(t["message_count"] for t in info["topics_with_message_count"] if t["topic_metadata"]["name"] == topic)


def test_switch_to_adaptive_restarts_the_estimate_from_the_model(tmp_path, ros_domain):
    """Switched at run time pd -> adaptive -> sliding_mode -> adaptive: the estimate published
    after each switch to adaptive starts at theta_hat(0) = the controller's model (the documented
    rule: a law starts from its initial state at every switch), the sliding-mode stretch publishes
    none, and the law events record the switches."""
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from sensor_msgs.msg import JointState

    from test_graph_control import spin_until, watch

    bag = tmp_path / "bag"
    # the controller's start gate waits for the recorder on its commands, as exo-bringup sets it:
    # without it, a recorder that discovered the controller late (under load: 0.8 s of commands,
    # the whole first adaptive stretch) missed what it published before
    ctrl = {"controller": "pd", "reference_mode": "exact", "wait_command_subscribers": 2}
    with Graph(ros_domain, tmp_path) as g:
        g.start("recorder", bag_dir=str(bag))
        g.start("controller", **ctrl)
        g.start("player", cycles=20)
        g.start("plant")
        estimates, commands = [], []
        with client_node(ros_domain, "test_param_client") as (node, ex):
            watch(node, "/exo_controller/commands", JointState, commands)
            watch(node, "/exo_controller/law_state", JointState, estimates)
            client = AsyncParameterClient(node, "exo_controller")
            assert client.wait_for_services(timeout_sec=DEADLINE_S)

            def switch(value):
                fut = client.set_parameters([Parameter("controller", value=value)])
                ex.spin_until_future_complete(fut, timeout_sec=DEADLINE_S)
                assert fut.result().results[0].successful

            spin_until(ex, lambda: len(commands) >= 100, "100 commands of the PD law")
            # the recorder has the controller's commands on disk, so it has matched the law-state
            # writer too (created before the commands'): a recorder that discovered the controller
            # late (under load: the first 0.8-1.1 s of the run) misses what came before
            spin_until(ex, lambda: recorded(bag, "/exo_controller/commands") > 0, "the recorder's first commands")
            switch("adaptive")
            spin_until(ex, lambda: len(estimates) >= 20, "20 estimates of the adaptive law")
            switch("sliding_mode")
            n = len(commands)
            spin_until(ex, lambda: len(commands) >= n + 200, "200 commands after the switch to sliding mode")
            switch("adaptive")
            k = len(estimates)
            spin_until(ex, lambda: len(estimates) >= k + 20, "20 estimates after the second switch")
        for key in ("plant", "player", "controller", "recorder"):
            code, _ = g.stop(key)
            assert code == 0, g.log(key)
    x0 = make_law("adaptive", ExoModel.from_subject("M01")).initial_state()
    est = load_estimate(bag)
    assert est is not None
    switches = [e for e in load_bag(bag).events if e["event"] == "law"]
    assert [e["controller"] for e in switches] == ["pd", "adaptive", "sliding_mode", "adaptive"]
    starts = [e["stamp_ns"] for e in switches]
    # the estimates of each adaptive stretch: after its switch, before the next
    first = est.stamp_ns > starts[1]
    stretch1 = first & (est.stamp_ns <= starts[2])
    stretch2 = est.stamp_ns > starts[3]
    assert stretch1.sum() >= 2 and stretch2.sum() >= 2
    assert not (first & (est.stamp_ns > starts[2]) & (est.stamp_ns <= starts[3])).any()   # none under SMC
    for sel in (stretch1, stretch2):
        vals = est.values[sel]
        np.testing.assert_array_equal(vals[0], x0)           # restarted from the controller's model
        assert np.abs(vals[-1] - x0).max() > 0                # then adapted
    # the first estimate of a stretch is the state right after the switch (the law's first answer)
    js = read_bag(bag)["/joint_states"]
    for start, sel in ((starts[1], stretch1), (starts[3], stretch2)):
        after = js.stamp_ns[js.stamp_ns > start]
        assert est.stamp_ns[sel][0] == after[0]
    assert json.loads(json.dumps(switches[-1]))["gains"]
