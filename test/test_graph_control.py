"""Node-graph behaviour with real processes: run-time switching of the law (and rejection of
invalid values), SIGINT / SIGTERM stops every node with exit code 0 within 2 s (repeated, to catch
races), a dead controller gets the safe torque without hanging the plant, a killed recorder
leaves a recoverable bag, and the real-time mode runs."""

import signal
import threading
import time

import numpy as np
import pytest

from exo_dynamics import ExoModel
from exo_analysis.analysis import analyze_bags, load_bag
from exo_bag.reader import read_bag

from graph_harness import Graph, client_node

pytestmark = pytest.mark.ros
KP = np.array([400, 300, 200, 400, 300, 200.0])
KD = np.array([40, 30, 20, 40, 30, 20.0])


def wait_for(pred, timeout, what):
    t0 = time.monotonic()
    while not pred():
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


def started(g: Graph) -> bool:
    return "event started" in g.log("plant")


def controller_states(bag_dir):
    """(stamp_ns, reference point, feedback point, output effort) of every controller_state."""
    from mcap_ros2.reader import read_ros2_messages

    out = []
    for m in read_ros2_messages(str(next(bag_dir.glob("*.mcap"))), topics=["/exo_controller/controller_state"]):
        r, f, _, o = m.ros_msg.points
        stamp = m.ros_msg.header.stamp.sec * 10 ** 9 + m.ros_msg.header.stamp.nanosec
        out.append((stamp, np.array(r.positions), np.array(r.velocities), np.array(r.accelerations),
                    np.array(f.positions), np.array(f.velocities), np.array(o.effort)))
    return out


def test_switch_law_at_run_time(tmp_path, ros_domain):
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    bag = tmp_path / "bag"
    with Graph(ros_domain, tmp_path) as g:
        g.start("recorder", bag_dir=str(bag))
        g.start("controller", controller="pd")
        g.start("player", cycles=8)
        g.start("plant")
        results = {}
        with client_node(ros_domain, "test_param_client") as (node, ex):
            client = AsyncParameterClient(node, "exo_controller")
            assert client.wait_for_services(timeout_sec=20.0)
            wait_for(lambda: started(g), 30, "the plant to start")
            time.sleep(0.5)

            def call(value):
                fut = client.set_parameters([Parameter("controller", value=value)])
                ex.spin_until_future_complete(fut, timeout_sec=5.0)
                return fut.result().results[0]

            results["bad_name"] = call("lqr")
            results["bad_type"] = call(5)
            t_switch = time.monotonic()
            results["ok"] = call("ct")
            results["elapsed"] = time.monotonic() - t_switch
        assert g.procs["plant"].wait(timeout=60) == 0
        for key in ("player", "controller", "recorder"):
            code, took = g.stop(key)
            assert code == 0, g.log(key)
    assert not results["bad_name"].successful
    assert "expected one of ('pd', 'pd_g', 'ct'), got 'lqr'" in results["bad_name"].reason
    assert not results["bad_type"].successful
    assert results["ok"].successful
    # classify every applied torque by the law that reproduces it from the recorded state: the
    # effort of state i is the command answering state i - 1
    from exo_gait_player.default import default_reference

    ref = default_reference(1.2)
    dyn = ExoModel.from_subject("M01").leg_dynamics()
    js = read_bag(bag)["/joint_states"]
    laws = []
    for i in range(1, js.count):
        q, qd, tau = js.position[i - 1, 1:7], js.velocity[i - 1, 1:7], js.effort[i, 1:7]
        q_d, qd_d, qdd_d = ref.evaluate(js.stamp_ns[i - 1] * 1e-9)
        pd = KP * (q_d - q) + KD * (qd_d - qd)
        ct = dyn.inverse_one(q, qd, qdd_d + KP * (q_d - q) + KD * (qd_d - qd))
        if np.allclose(tau, pd, atol=1e-9):
            laws.append("pd")
        elif np.allclose(tau, ct, atol=1e-9):
            laws.append("ct")
        else:
            laws.append("?")
    assert "?" not in laws
    assert "ct" in laws, f"no CT command in {len(laws)} (switch call took {results['elapsed']:.2f} s)"
    k = laws.index("ct")
    assert 100 < k < len(laws) - 100          # switched mid-run ...
    assert laws[:k] == ["pd"] * k and laws[k:] == ["ct"] * (len(laws) - k)  # ... once, for good
    # the switch is recorded: a law event stamped with the last state answered by the old law
    switch = [e for e in load_bag(bag).events if e["event"] == "law"][-1]
    assert switch["controller"] == "ct" and switch["stamp_ns"] == js.stamp_ns[k - 1]  # pd's last state
    # the invalid values never reached the law, and the switch is in the parameter events
    from mcap_ros2.reader import read_ros2_messages

    changes = [p.value.string_value for m in read_ros2_messages(str(next(bag.glob("*.mcap"))),
                                                               topics=["/parameter_events"])
               for p in m.ros_msg.changed_parameters if p.name == "controller"]
    assert changes == ["ct"]


@pytest.mark.parametrize("round_", range(6))
def test_sigint_and_sigterm_stop_every_node(tmp_path, ros_domain, round_):
    """Every node type, idle and connected; half the rounds during a running lock-step loop."""
    sig = signal.SIGINT if round_ % 2 == 0 else signal.SIGTERM
    with Graph(ros_domain, tmp_path) as g:
        g.start("recorder", bag_dir=str(tmp_path / "bag"))
        g.start("controller")
        g.start("player", cycles=20)
        g.start("plant")
        if round_ >= 3:
            wait_for(lambda: started(g), 30, "the plant to start")
            time.sleep(0.2 * (round_ - 2))   # stop in the middle of stepping
        else:
            time.sleep(1.0 + 0.25 * round_)
        stops = {}
        threads = [threading.Thread(target=lambda k=k: stops.__setitem__(k, g.stop(k, sig, timeout=2.0)))
                   for k in ("plant", "controller", "player", "recorder")]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    for key, (code, took) in stops.items():
        assert code == 0, (key, code, g.log(key)[-2000:])
        assert took < 2.0, (key, took)
    assert read_bag(tmp_path / "bag").summary.complete  # the recorder finished its file


def test_dead_controller_gets_safe_torque(tmp_path, ros_domain):
    bag = tmp_path / "bag"
    with Graph(ros_domain, tmp_path) as g:
        g.start("recorder", bag_dir=str(bag))
        g.start("controller")
        g.start("player", cycles=1)
        g.start("plant", command_timeout_s=0.3, safe_torque="damping", safe_damping=20.0)
        wait_for(lambda: started(g), 30, "the plant to start")
        time.sleep(0.3)
        g.stop("controller", signal.SIGKILL)
        assert g.procs["plant"].wait(timeout=30) == 0, g.log("plant")
        for key in ("player", "recorder"):
            assert g.stop(key)[0] == 0
    run = load_bag(bag)
    kinds = [e["event"] for e in run.events if e["event"] != "law"]  # the controller's law events too
    assert kinds[0] == "started" and "command_timeout" in kinds and kinds[-1] == "finished"
    b = read_bag(bag)
    assert b.summary.complete
    js = b["/joint_states"]
    marked = np.array([f == "safe_torque" for f in js.frame_id]) if isinstance(js.frame_id, list) else None
    assert marked is not None and marked.any() and marked[-1]
    first = int(np.argmax(marked))
    assert 50 < first < js.count - 50            # the controller died mid-run
    # the safe torque is pure damping of the velocity at the start of each period
    legs = slice(1, 7)
    np.testing.assert_allclose(js.effort[first + 1:, legs], -20.0 * js.velocity[first:-1, legs], atol=1e-9)
    rows, _, problems = analyze_bags([bag])
    assert rows and any("command timeout" in p for p in problems[str(bag)])


def test_killed_recorder_leaves_a_recoverable_bag(tmp_path, ros_domain):
    from exo_bag.writer import recover_bag

    bag = tmp_path / "bag"
    with Graph(ros_domain, tmp_path) as g:
        g.start("recorder", bag_dir=str(bag), flush_period_s=0.2)
        g.start("controller")
        g.start("player", cycles=4)
        g.start("plant", wait_for_topics=["/joint_states=2", "/exo_controller/controller_state=1"])
        wait_for(lambda: started(g), 30, "the plant to start")
        time.sleep(1.5)
        g.stop("recorder", signal.SIGKILL)
        assert g.procs["plant"].wait(timeout=60) == 0  # the run goes on without its recorder
        for key in ("player", "controller"):
            g.stop(key)
    b = read_bag(bag)
    js = b["/joint_states"]
    assert not b.summary.complete and js.count > 500
    np.testing.assert_array_equal(np.diff(js.stamp_ns), 1_000_000)  # no hole in what was kept
    report = recover_bag(bag)
    assert report.message_count > 0
    again = read_bag(bag)
    assert again.summary.complete and again["/joint_states"].count >= js.count
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        assert sum(c.msgcount for c in reader.connections if c.topic == "/joint_states") == again["/joint_states"].count
    rows, _, _ = analyze_bags([bag])
    assert rows  # the cycles that were recorded are analysed


def test_realtime_mode_runs(tmp_path, ros_domain):
    from exo_bringup.bringup import main as bringup

    assert bringup(["--controller", "ct", "--mode", "realtime", "--bag-dir", str(tmp_path),
                    "--domain-id", str(ros_domain), "--no-analyze", "--realtime-lead", "2.5"]) == 0
    bag = next(p for p in tmp_path.iterdir() if p.is_dir())
    run = load_bag(bag)
    fin = [e for e in run.events if e["event"] == "finished"][0]
    for key in ("achieved_rate_hz", "period_error_us_p50", "period_error_us_p99", "missed_periods"):
        assert key in fin
    rows, _, _ = analyze_bags([bag])
    assert rows[0]["mode"] == "realtime@1000Hz"
    assert rows[0]["rmse_deg"] < 2.0  # CT tracks in real time too (wall-clock timing varies)


def test_stalled_controller_comes_back_in_step(tmp_path, ros_domain):
    """SIGSTOP the controller mid-run, SIGCONT it later: the plant runs on the safe torque, then
    applies only commands answering the current state (no stale answers, no lasting lag)."""
    from mcap_ros2.reader import read_ros2_messages

    bag = tmp_path / "bag"
    with Graph(ros_domain, tmp_path) as g:
        g.start("recorder", bag_dir=str(bag))
        g.start("controller")
        g.start("player", cycles=4)
        g.start("plant", command_timeout_s=0.2)
        wait_for(lambda: started(g), 30, "the plant to start")
        time.sleep(0.5)
        g.procs["controller"].send_signal(signal.SIGSTOP)
        time.sleep(1.0)
        g.procs["controller"].send_signal(signal.SIGCONT)
        assert g.procs["plant"].wait(timeout=60) == 0, g.log("plant")
        for key in ("player", "controller", "recorder"):
            assert g.stop(key)[0] == 0
    run = load_bag(bag)
    kinds = [e["event"] for e in run.events]
    assert "command_timeout" in kinds and "commands_resumed" in kinds
    fin = [e for e in run.events if e["event"] == "finished"][0]
    answers = {}
    for m in read_ros2_messages(str(next(bag.glob("*.mcap"))), topics=["/exo_controller/controller_state"]):
        s = m.ros_msg.header.stamp
        answers[s.sec * 10 ** 9 + s.nanosec] = np.array(m.ros_msg.points[3].effort)
    js = read_bag(bag)["/joint_states"]
    frames = js.frame_id if isinstance(js.frame_id, list) else [js.frame_id] * js.count
    resumed = [e for e in run.events if e["event"] == "commands_resumed"][0]["step"]
    checked = 0
    for i in range(resumed + 2, js.count):
        prev = int(js.stamp_ns[i - 1])  # the effort at state i is the answer to state i - 1
        if frames[i] == "safe_torque" or prev not in answers:  # controller_state is decimated
            continue
        np.testing.assert_allclose(js.effort[i, 1:7], answers[prev], atol=1e-12)
        checked += 1
    assert checked > 50, checked
    assert fin["stale_commands"] >= 0


def test_divergence_ends_the_run_and_is_reported(tmp_path, ros_domain):
    """PD at 100 Hz diverges in the node graph too: a diverged event, no metrics, exit code 0."""
    from exo_bringup.bringup import main as bringup

    assert bringup(["--controller", "pd", "--control-rate", "100", "--bag-dir", str(tmp_path),
                    "--domain-id", str(ros_domain), "--no-analyze"]) == 0
    bag = next(p for p in tmp_path.iterdir() if p.is_dir())
    run = load_bag(bag)
    kinds = [e["event"] for e in run.events if e["event"] != "law"]
    assert kinds[-2:] == ["diverged", "finished"]
    rows, _, _ = analyze_bags([bag])
    assert rows and rows[0]["diverged"] and rows[0]["rmse_deg"] is None
    assert rows[0]["diverged_at_s"] < 0.2


def test_bad_messages_do_not_kill_nodes(tmp_path, ros_domain):
    """A malformed reference (JSON with Infinity, or not JSON) and malformed commands are logged
    and ignored; the run then completes normally."""
    from std_msgs.msg import Float64MultiArray, String

    from exo_ros_common.interfaces import LATCHED_QOS, STREAM_QOS

    bag = tmp_path / "bag"
    with Graph(ros_domain, tmp_path) as g:
        g.start("recorder", bag_dir=str(bag))
        g.start("controller")
        g.start("plant")
        with client_node(ros_domain, "test_bad_publisher") as (node, ex):
            ref = node.create_publisher(String, "/gait_reference", LATCHED_QOS)
            cmd = node.create_publisher(Float64MultiArray, "/exo_controller/commands", STREAM_QOS)
            wait_for(lambda: ref.get_subscription_count() >= 3 and cmd.get_subscription_count() >= 2, 30,
                     "the recorder, controller and plant to subscribe")
            time.sleep(0.5)

            def spin(seconds):
                t0 = time.monotonic()
                while time.monotonic() - t0 < seconds:
                    ex.spin_once(timeout_sec=0.05)

            for text in ('{"format": "exo_gait_reference_msg", "epoch_ns": Infinity, "cycles": 1, "reference": {}}',
                         "not a reference"):
                ref.publish(String(data=text))
                spin(0.5)
            cmd.publish(Float64MultiArray(data=[1.0, 2.0]))
            cmd.publish(Float64MultiArray(data=[float("nan")] * 6))
            spin(0.5)
            for key in ("controller", "plant"):
                assert g.procs[key].poll() is None, g.log(key)  # still alive
        g.start("player")  # now the real reference: the run goes through
        assert g.procs["plant"].wait(timeout=60) == 0, g.log("plant")
        for key in ("player", "controller", "recorder"):
            assert g.stop(key)[0] == 0
    assert g.log("plant").count("ignoring the reference") >= 1
    assert g.log("controller").count("ignoring reference") >= 1
    rows, _, _ = analyze_bags([bag])
    assert rows and not rows[0]["diverged"]
