"""Node-graph behaviour with real processes: run-time switching of the law (and rejection of
invalid values), a dead or stalled controller gets the safe torque without hanging the plant, a
killed recorder leaves a recoverable bag, real-time mode, divergence, malformed messages.

Every wait is on an observed fact (a message seen, a log line, an event, a process exit), with a
deadline that only bounds a hang; every count asserted is relative to what was observed, so the
tests hold on a busy machine."""

import signal
import time

import numpy as np
import pytest

from exo_analysis.analysis import analyze_bags, load_bag
from exo_bag.reader import read_bag
from exo_dynamics import ExoModel

from graph_harness import DEADLINE_S, Graph, client_node

pytestmark = pytest.mark.ros
#: Events that are not the plant's stepping story (the player's, the controller's, the recorder's).
OTHERS = ("law", "recording", "desired_stream", "controller_summary")
KP = np.array([400, 300, 200, 400, 300, 200.0])
KD = np.array([40, 30, 20, 40, 30, 20.0])


def spin_until(ex, pred, what, timeout=DEADLINE_S):
    t0 = time.monotonic()
    while not pred():
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        ex.spin_once(timeout_sec=0.05)


def watch(node, topic, msg_type, store):
    from exo_ros_common.interfaces import RECORD_QOS

    return node.create_subscription(msg_type, topic, lambda m: store.append((time.monotonic(), m)), RECORD_QOS)


def stamp_of(msg):
    s = msg.header.stamp
    return s.sec * 10 ** 9 + s.nanosec


@pytest.mark.parametrize("composed", [False, True], ids=["separate", "composed"])
def test_switch_law_at_run_time(tmp_path, ros_domain, composed):
    """The ``controller`` parameter switches the law once, for good, from the next state; invalid
    values are rejected with a reason. ``composed``: the controller in one process with the plant
    (exo-plant-controller), reached by its name as before."""
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from sensor_msgs.msg import JointState

    bag = tmp_path / "bag"
    # the laws classified below exactly; answering only once the plant and the recorder are matched
    # on the commands (as exo-bringup does), so the recorder's parameter-events reader, subscribed
    # before its others (exo_bag.recorder_node.subscription_order), is matched too
    ctrl = {"controller": "pd", "reference_mode": "exact", "wait_command_subscribers": 2}
    with Graph(ros_domain, tmp_path) as g:
        g.start("recorder", bag_dir=str(bag))
        if not composed:
            g.start("controller", **ctrl)
        g.start("player", cycles=100)                 # far longer than the test lets it run
        plant = "plant_controller" if composed else "plant"
        g.start(plant, per_node={"plant": {}, "controller": ctrl} if composed else None)
        results = {}
        commands = []
        with client_node(ros_domain, "test_param_client") as (node, ex):
            watch(node, "/exo_controller/commands", JointState, commands)
            client = AsyncParameterClient(node, "exo_controller")
            assert client.wait_for_services(timeout_sec=DEADLINE_S)
            spin_until(ex, lambda: len(commands) >= 100, "100 commands of the PD law")

            def call(value):
                fut = client.set_parameters([Parameter("controller", value=value)])
                ex.spin_until_future_complete(fut, timeout_sec=DEADLINE_S)
                return fut.result().results[0]

            results["bad_name"] = call("lqr")
            results["bad_type"] = call(5)
            results["ok"] = call("ct")
            seen_at_switch = len(commands)
            # the run goes on after the switch (its commands observed), then the test ends it: a
            # fixed-length run would either end before the switch or take minutes on a busy machine
            spin_until(ex, lambda: len(commands) >= seen_at_switch + 300, "300 commands after the switch")
        assert g.stop(plant, timeout=DEADLINE_S)[0] == 0, g.log(plant)
        for key in ("player", "recorder") if composed else ("player", "controller", "recorder"):
            code, took = g.stop(key)
            assert code == 0, g.log(key)
    assert not results["bad_name"].successful
    assert "expected one of ['pd', 'pd_g', 'ct', 'adaptive', 'sliding_mode'], got 'lqr'" in results["bad_name"].reason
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
        laws.append("pd" if np.allclose(tau, pd, atol=1e-9) else "ct" if np.allclose(tau, ct, atol=1e-9) else "?")
    assert "?" not in laws
    assert "ct" in laws, f"no CT command in {len(laws)} (the run ended before the switch)"
    k = laws.index("ct")
    assert k >= 99                              # after the 100 PD commands the test saw ...
    assert laws[:k] == ["pd"] * k and laws[k:] == ["ct"] * (len(laws) - k)  # ... once, for good
    # (how soon after the call it acts is a matter of time, which a busy machine stretches: not tested)
    # the switch is recorded: a law event stamped with the last state answered by the old law
    switch = [e for e in load_bag(bag).events if e["event"] == "law"][-1]
    assert switch["controller"] == "ct" and switch["stamp_ns"] == js.stamp_ns[k - 1]
    # the invalid values never reached the law, and the switch is in the parameter events
    from mcap_ros2.reader import read_ros2_messages

    changes = [p.value.string_value for m in read_ros2_messages(str(next(bag.glob("*.mcap"))),
                                                               topics=["/parameter_events"])
               for p in m.ros_msg.changed_parameters if p.name == "controller"]
    assert changes == ["ct"]


def test_dead_controller_gets_safe_torque_to_the_end(tmp_path, ros_domain):
    from sensor_msgs.msg import JointState

    bag = tmp_path / "bag"
    with Graph(ros_domain, tmp_path) as g, client_node(ros_domain, "test_watch") as (node, ex):
        commands = []
        sub = watch(node, "/exo_controller/commands", JointState, commands)
        g.start("recorder", bag_dir=str(bag))
        g.start("controller")
        g.start("player", cycles=2)
        spin_until(ex, lambda: sub.get_publisher_count() >= 1, "the test to hear the controller")
        g.start("plant", command_timeout_s=0.3, safe_torque="damping", safe_damping=20.0)
        spin_until(ex, lambda: len(commands) >= 50, "50 commands")
        g.stop("controller", signal.SIGKILL)
        assert g.procs["plant"].wait(timeout=DEADLINE_S) == 0, g.log("plant")
        for key in ("player", "recorder"):
            assert g.stop(key)[0] == 0
    run = load_bag(bag)
    kinds = [e["event"] for e in run.events if e["event"] not in OTHERS]
    assert kinds[0] == "started" and "command_timeout" in kinds and kinds[-1] == "finished"
    b = read_bag(bag)
    assert b.summary.complete
    js = b["/joint_states"]
    marked = np.array([f == "safe_torque" for f in js.frame_id])
    first = int(np.argmax(marked))
    assert marked.any() and marked[first:].all()        # safe torque from the death to the end
    assert first >= 50                                    # after the commands the test saw
    np.testing.assert_array_equal(np.diff(js.stamp_ns), 1_000_000)   # no step lost
    # the safe torque is pure damping of the velocity at the start of each period
    legs = slice(1, 7)
    np.testing.assert_allclose(js.effort[first + 1:, legs], -20.0 * js.velocity[first:-1, legs], atol=1e-9)
    rows, _, problems = analyze_bags([bag])
    assert rows and any("command timeout" in p for p in problems[str(bag)])
    r = rows[0]  # the cycle is reported with and without its safe-torque samples
    assert r["safe_torque_samples"] > 0 and r["commanded_rmse_deg"] is not None
    assert r["commanded_rmse_deg"] != r["rmse_deg"]


def test_dead_player_hold_then_safe_torque(tmp_path, ros_domain):
    """The desired stream stops mid-run (the gait player is killed): the controller sees the
    stream's publisher leave, so it does not wait for samples that will never come (the plant
    would wait its 30 s bound for a live controller): it tracks the newest sample held for
    stream_timeout_s, then stops commanding (desired_stream_lost); the plant, told so, goes on
    with the safe torque after command_timeout_s and runs on it to the end of the run;
    everything is in the bag."""
    from sensor_msgs.msg import JointState

    bag = tmp_path / "bag"
    with Graph(ros_domain, tmp_path) as g, client_node(ros_domain, "test_watch") as (node, ex):
        commands = []
        sub = watch(node, "/exo_controller/commands", JointState, commands)
        g.start("recorder", bag_dir=str(bag))
        g.start("controller", stream_timeout_s=0.05)
        g.start("player", cycles=2)
        spin_until(ex, lambda: sub.get_publisher_count() >= 1, "the test to hear the controller")
        g.start("plant", command_timeout_s=0.3)  # live_command_timeout_s: its default, 30 s
        spin_until(ex, lambda: len(commands) >= 100, "100 commands")
        g.stop("player", signal.SIGKILL)
        assert g.procs["plant"].wait(timeout=DEADLINE_S) == 0, g.log("plant")
        for key in ("controller", "recorder"):
            assert g.stop(key)[0] == 0, g.log(key)
    run = load_bag(bag)
    kinds = [e["event"] for e in run.events]
    assert "desired_stream_lost" in kinds and "command_timeout" in kinds and kinds.count("finished") == 1
    timeout = next(e for e in run.events if e["event"] == "command_timeout")
    assert timeout["controller_alive"] is False       # the controller said so: no wait for a live one
    assert kinds.index("desired_stream_lost") < kinds.index("command_timeout")
    summary = [e for e in run.events if e["event"] == "controller_summary"][-1]
    assert summary["unanswered_states"] >= 1
    assert any(p.startswith("the controller lost the desired stream at t = ") for p in run.problems)
    assert any(p.startswith("controller: ") and "unanswered states" in p for p in run.problems)
    b = read_bag(bag)
    assert b.summary.complete
    js = b["/joint_states"]
    np.testing.assert_array_equal(np.diff(js.stamp_ns), 1_000_000)   # no step lost
    desired = b["/desired_joint_states"]
    newest = int(desired.stamp_ns.max())
    safe = np.array([f == "safe_torque" for f in js.frame_id])
    assert safe.any() and safe[-1]                                    # safe torque at the end
    assert not safe[js.stamp_ns < 100_000_000].any()                   # not before the death
    cmd = b["/exo_controller/commands"]
    held = np.array([f == "desired_hold" for f in cmd.frame_id]) if isinstance(cmd.frame_id, list) else \
        np.full(cmd.count, cmd.frame_id == "desired_hold")
    # a held command answers a state past the newest sample, at most stream_timeout_s past it
    assert held.any() and (cmd.stamp_ns[held] >= newest).all()
    assert (cmd.stamp_ns[held] <= newest + 50_000_000).all()
    assert cmd.stamp_ns.max() <= newest + 50_000_000                  # nothing commanded beyond


def test_killed_recorder_leaves_a_recoverable_bag(tmp_path, ros_domain):
    """Every state the recorder had acknowledged as written more than two flush periods before
    its SIGKILL is in the recovered bag; the run goes on without the recorder."""
    from sensor_msgs.msg import TimeReference

    from exo_bag.recovery import recover_bag

    bag = tmp_path / "bag"
    flush = 0.2
    with Graph(ros_domain, tmp_path) as g:
        g.start("recorder", bag_dir=str(bag), flush_period_s=flush)
        g.start("controller")
        g.start("player", cycles=4)
        acks = []
        with client_node(ros_domain, "test_watch") as (node, ex):
            sub = watch(node, "/recorder/progress", TimeReference, acks)
            spin_until(ex, lambda: sub.get_publisher_count() >= 1, "the test to hear the recorder")
            g.start("plant", record_timeout_s=1.0)
            spin_until(ex, lambda: acks and time.monotonic() - acks[0][0] > 5 * flush
                       and stamp_of_ref(acks[-1][1]) > 1.0e9,
                       "the recorder to acknowledge 1 s of states, over more than 5 flush periods")
            t_kill = time.monotonic()
            g.stop("recorder", signal.SIGKILL)
        assert g.procs["plant"].wait(timeout=DEADLINE_S) == 0, g.log("plant")  # goes on without it
        for key in ("player", "controller"):
            assert g.stop(key)[0] == 0
    promised = max(stamp_of_ref(m) for t, m in acks if t <= t_kill - 2 * flush)
    b = read_bag(bag)
    js = b["/joint_states"]
    assert not b.summary.complete
    np.testing.assert_array_equal(np.diff(js.stamp_ns), 1_000_000)  # no hole in what was kept
    assert js.stamp_ns[0] == js.stamp_ns.min() and js.stamp_ns.max() >= promised
    report = recover_bag(bag)
    assert report.message_count > 0
    again = read_bag(bag)
    assert again.summary.complete and again["/joint_states"].count >= js.count
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        assert sum(c.msgcount for c in reader.connections if c.topic == "/joint_states") == again["/joint_states"].count
    rows, _, _ = analyze_bags([bag])
    assert rows  # the cycles that were recorded are analysed


def stamp_of_ref(msg):
    return msg.time_ref.sec * 10 ** 9 + msg.time_ref.nanosec


def test_realtime_mode_runs(tmp_path, ros_domain):
    from exo_bringup.bringup import main as bringup

    assert bringup(["--controller", "ct", "--mode", "realtime", "--bag-dir", str(tmp_path),
                    "--domain-id", str(ros_domain), "--no-analyze"]) == 0
    bag = next(p for p in tmp_path.iterdir() if p.is_dir())
    run = load_bag(bag)
    kinds = [e["event"] for e in run.events]
    assert "calibration" in kinds and "diverged" not in kinds
    fin = [e for e in run.events if e["event"] == "finished"][0]
    for key in ("achieved_rate_hz", "period_error_us_p50", "period_error_us_p99", "missed_periods",
                "latency_ms_p50", "stalls", "safe_steps", "sustained", "not_sustained"):
        assert key in fin
    js = read_bag(bag)["/joint_states"]
    np.testing.assert_array_equal(np.diff(js.stamp_ns), 1_000_000)  # every period's state
    assert js.count == fin["steps"] + 1
    safe = sum(f == "safe_torque" for f in js.frame_id)
    assert safe == fin["safe_steps"]
    rows, _, problems = analyze_bags([bag])
    assert rows[0]["mode"] == "realtime@1000Hz" and not rows[0]["diverged"]
    # the verdict is always there, and a run that did not keep its rate says so
    assert isinstance(fin["sustained"], bool) and fin["requested_rate_hz"] == 1000.0
    assert fin["sustained"] == (not any(p.startswith("real time NOT sustained: ") for p in problems[str(bag)]))


def test_stalled_controller_comes_back_in_step(tmp_path, ros_domain):
    """SIGSTOP the controller mid-run, SIGCONT it once the plant reports the timeout: the plant
    runs on the safe torque meanwhile, then applies only commands answering the current state."""
    from mcap_ros2.reader import read_ros2_messages
    from sensor_msgs.msg import JointState

    bag = tmp_path / "bag"
    with Graph(ros_domain, tmp_path) as g:
        g.start("recorder", bag_dir=str(bag))
        g.start("controller")
        g.start("player", cycles=4)
        commands = []
        with client_node(ros_domain, "test_watch") as (node, ex):
            sub = watch(node, "/exo_controller/commands", JointState, commands)
            spin_until(ex, lambda: sub.get_publisher_count() >= 1, "the test to hear the controller")
            g.start("plant", command_timeout_s=0.2)
            spin_until(ex, lambda: len(commands) >= 100, "100 commands")
        g.procs["controller"].send_signal(signal.SIGSTOP)
        g.wait_log("plant", "event command_timeout")
        g.procs["controller"].send_signal(signal.SIGCONT)
        g.wait_log("plant", "event commands_resumed")
        assert g.procs["plant"].wait(timeout=DEADLINE_S) == 0, g.log("plant")
        for key in ("player", "controller", "recorder"):
            assert g.stop(key)[0] == 0
    run = load_bag(bag)
    kinds = [e["event"] for e in run.events]
    assert kinds.index("command_timeout") < kinds.index("commands_resumed")
    answers = {}
    for m in read_ros2_messages(str(next(bag.glob("*.mcap"))), topics=["/exo_controller/controller_state"]):
        answers[stamp_of(m.ros_msg)] = np.array(m.ros_msg.points[3].effort)
    js = read_bag(bag)["/joint_states"]
    np.testing.assert_array_equal(np.diff(js.stamp_ns), 1_000_000)
    resumed = [e for e in run.events if e["event"] == "commands_resumed"][0]["step"]
    safe = np.array([f == "safe_torque" for f in js.frame_id])
    assert safe[:100].sum() == 0 and safe.any() and not safe[resumed + 1:].any()
    checked = 0
    for i in range(resumed + 1, js.count):
        prev = int(js.stamp_ns[i - 1])  # the effort at state i is the answer to state i - 1
        if prev in answers:             # (controller_state is decimated: every 10th)
            np.testing.assert_allclose(js.effort[i, 1:7], answers[prev], atol=1e-12)
            checked += 1
    assert checked >= (js.count - resumed - 1) // 10 - 1 and checked > 0


def test_divergence_ends_the_run_and_is_reported(tmp_path, ros_domain):
    """PD at 100 Hz diverges in the node graph too: a diverged event, no metrics, exit code 3."""
    from exo_bringup.bringup import main as bringup

    assert bringup(["--controller", "pd", "--control-rate", "100", "--bag-dir", str(tmp_path),
                    "--domain-id", str(ros_domain), "--no-analyze"]) == 3
    bag = next(p for p in tmp_path.iterdir() if p.is_dir())
    run = load_bag(bag)
    kinds = [e["event"] for e in run.events if e["event"] not in OTHERS]
    assert kinds[-2:] == ["diverged", "finished"]
    rows, _, _ = analyze_bags([bag])
    assert rows and rows[0]["diverged"] and rows[0]["rmse_deg"] is None
    assert rows[0]["diverged_at_s"] < 0.2


def test_bad_messages_do_not_kill_nodes(tmp_path, ros_domain):
    """Malformed desired samples (unknown joints, not finite, out of order), a malformed
    desired_stream event and malformed commands are logged, counted and ignored; the run then
    completes normally with the gait player's stream."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    from exo_dynamics.joints import JOINT_NAMES
    from exo_ros_common.interfaces import EVENTS_QOS, STREAM_QOS
    from exo_ros_common.messages import joint_state

    bag = tmp_path / "bag"
    with Graph(ros_domain, tmp_path) as g:
        g.start("recorder", bag_dir=str(bag))
        g.start("controller")
        g.start("plant")
        with client_node(ros_domain, "test_bad_publisher") as (node, ex):
            des = node.create_publisher(JointState, "/desired_joint_states", STREAM_QOS)
            ev = node.create_publisher(String, "/exo_sim/events", EVENTS_QOS)
            cmd = node.create_publisher(JointState, "/exo_controller/commands", STREAM_QOS)
            spin_until(ex, lambda: des.get_subscription_count() >= 3 and cmd.get_subscription_count() >= 2
                       and ev.get_subscription_count() >= 2, "the recorder, controller and plant to subscribe")
            des.publish(joint_state(0, ["a", "b", "c", "d", "e", "f"], [0.0] * 6, [0.0] * 6))
            des.publish(joint_state(0, JOINT_NAMES, [float("nan")] * 6, [0.0] * 6))
            des.publish(joint_state(0, JOINT_NAMES, [0.0] * 6, [0.0] * 3))
            spin_until(ex, lambda: g.log("plant").count("skipping desired sample") >= 1
                       and g.log("controller").count("skipping desired sample") >= 1, "both to reject them")
            ev.publish(String(data='{"event": "desired_stream", "epoch_ns": -1}'))
            spin_until(ex, lambda: "ignoring the desired_stream event" in g.log("plant"), "the plant to reject it")
            cmd.publish(joint_state(0, JOINT_NAMES[:2], effort=[1.0, 2.0]))
            cmd.publish(joint_state(0, JOINT_NAMES, effort=[float("nan")] * 6))
            cmd.publish(joint_state(0, JOINT_NAMES, effort=[1.0] * 3))
            spin_until(ex, lambda: "ignoring command" in g.log("plant"), "the plant to reject the commands")
            for key in ("controller", "plant"):
                assert g.procs[key].poll() is None, g.log(key)  # still alive
        g.start("player")  # now the real stream: the run goes through
        assert g.procs["plant"].wait(timeout=DEADLINE_S) == 0, g.log("plant")
        for key in ("player", "controller", "recorder"):
            assert g.stop(key)[0] == 0
    rows, _, _ = analyze_bags([bag])
    assert rows and not rows[0]["diverged"]
    run = load_bag(bag)
    summary = [e for e in run.events if e["event"] == "controller_summary"][-1]
    assert summary["rejected_samples"] == 3 and summary["held_states"] == 0 and summary["unanswered_states"] == 0
