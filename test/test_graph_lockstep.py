"""The node graph end to end (real processes, loopback DDS, a domain of its own):
lock-step loses no step, the desired stream is 100 Hz of simulated time, the bag reads back with
the mcap ROS 2 reader and with rosbags, and the metrics equal the offline runner's (parity)."""

import json

import numpy as np
import pytest

from exo_dynamics.joints import JOINT_NAMES
from exo_gait_player.default import default_reference
from exo_analysis.analysis import analyze_bags
from exo_bag.reader import read_bag
from exo_bringup.bringup import main as bringup
from exo_sim.experiment import Condition, ExperimentSpec, run_experiment
from exo_sim.simulate import SimSettings
from exo_dynamics import ExoModel

pytestmark = pytest.mark.ros

SPEED = 1.2


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    """One bringup call: PD and CT runs of one cycle, seed 3."""
    from exo_ros_common.domain import allocate_domain, release_domain

    out = tmp_path_factory.mktemp("bags")
    domain = allocate_domain()
    try:
        code = bringup(["--controller", "pd", "ct", "--subject", "M01", "--speed", str(SPEED),
                        "--seed", "3", "--bag-dir", str(out), "--domain-id", str(domain), "--no-analyze"])
    finally:
        release_domain(domain)
    assert code == 0
    found = sorted(p for p in out.iterdir() if p.is_dir())
    assert [p.name.rsplit("_", 1)[-1] for p in found] == ["ct", "pd"]
    return {p.name.rsplit("_", 1)[-1]: p for p in found}


def test_lockstep_loses_no_step(bags):
    ref = default_reference(SPEED)
    steps = int(np.ceil(ref.period / 1e-3 - 1e-9))          # control periods of one cycle
    samples = int(np.ceil(ref.period / 0.01 - 1e-9))        # 100 Hz desired samples
    for law, path in bags.items():
        b = read_bag(path)
        assert not b.summary.problems or all(p.kind == "unknown_type" for p in b.summary.problems)
        assert b.summary.complete
        counts = {t: s.message_count for t, s in b.summary.topics.items()}
        assert counts["/joint_states"] == steps + 1         # t = 0 .. steps periods
        assert counts["/exo_controller/commands"] == steps + 1
        assert counts["/exo_controller/controller_state"] == steps // 10 + 1  # every 10th state
        assert counts["/clock"] == steps // 10 + 1 + (steps % 10 != 0)      # 100 Hz and the last
        assert counts["/desired_joint_states"] == samples
        js = b["/joint_states"]
        np.testing.assert_array_equal(np.diff(js.stamp_ns), 1_000_000)  # every step, in order
        meta = b.summary.settings
        assert json.loads(meta["settings_json"])["controller"] == law


def test_desired_stream_is_100_hz_of_simulated_time(bags):
    d = read_bag(bags["ct"])["/desired_joint_states"]
    assert d.names == JOINT_NAMES
    np.testing.assert_array_equal(d.stamp_ns, np.arange(d.count) * 10_000_000)
    ref = default_reference(SPEED)
    q, qd, _ = ref.evaluate(d.stamp_ns * 1e-9)
    np.testing.assert_allclose(d.position, q, atol=1e-12)
    np.testing.assert_allclose(d.velocity, qd, atol=1e-12)


def test_bag_reads_with_mcap_ros2_and_rosbags(bags):
    from mcap_ros2.reader import read_ros2_messages

    path = bags["pd"]
    mcap_file = next(path.glob("*.mcap"))
    ours = read_bag(path)
    n = {}
    first_state = None
    for m in read_ros2_messages(str(mcap_file)):
        n[m.channel.topic] = n.get(m.channel.topic, 0) + 1
        if m.channel.topic == "/joint_states" and first_state is None:
            first_state = m.ros_msg
    assert n == {t: s.message_count for t, s in ours.summary.topics.items() if s.message_count}
    np.testing.assert_array_equal(first_state.position, ours["/joint_states"].position[0])

    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        conn = [c for c in reader.connections if c.topic == "/desired_joint_states"]
        msgs = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(connections=conn)]
    assert counts["/joint_states"] == ours.summary.topics["/joint_states"].message_count
    np.testing.assert_allclose(msgs[5].position, ours["/desired_joint_states"].position[5])


def test_parity_with_offline_runner(bags):
    """Same subject, reference, seed and settings: bag metrics = offline metrics to 1e-6 deg."""
    rows, _, problems = analyze_bags([bags["pd"], bags["ct"]])
    assert len(rows) == 2
    spec = ExperimentSpec(
        conditions=(Condition("M01", ExoModel.from_subject("M01"), default_reference(SPEED)),),
        controllers=("pd", "ct"), trials=1, seed=3, modes=(SimSettings("sampled", 1000.0),))
    offline = {r["controller"]: r for r in run_experiment(spec).rows}
    keys = ["rmse_deg", "max_error_deg", "sse_deg", "torque_rms_nm",
            *[f"rmse_{j}_deg" for j in JOINT_NAMES], *[f"torque_rms_{j}_nm" for j in JOINT_NAMES]]
    for r in rows:
        o = offline[r["controller"]]
        for k in keys:
            assert r[k] == pytest.approx(o[k], abs=1e-6), (r["controller"], k)
        assert r["mode"] == o["mode"] == "sampled@1000Hz"
    ct = [r for r in rows if r["controller"] == "ct"][0]
    assert ct["improvement_vs_pd_percent"] == pytest.approx(offline["ct"]["improvement_vs_pd_percent"], abs=1e-6)
