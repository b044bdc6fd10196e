"""Lock-step waits for a live controller (issue #20 item 5): a controller paused for 2 s mid-run
(SIGSTOP / SIGCONT) leaves the run unchanged, bit for bit, whatever the machine's load; a killed
one (SIGKILL) still gets the safe torque, once its DDS liveliness lease has expired, and the
result says it was gone.

Each run is the four processes started one by one (as ``ros2 run`` users do) with the plant's
default timeouts. Waits are on what the test observes (commands seen, process exits); the pause
itself is the fault, a duration."""

import signal
import time

import numpy as np
import pytest

from exo_analysis.analysis import load_bag
from exo_bag.reader import read_bag
from exo_ros_common.frames import Frame
from exo_sim.stepping import EndReason

from graph_harness import DEADLINE_S, Graph, client_node

pytestmark = pytest.mark.ros
#: The streams a lock-step run determines (the events and parameter events carry wall times).
STREAMS = ("/joint_states", "/exo_controller/commands", "/desired_joint_states")


def spin_until(ex, pred, what):
    t0 = time.monotonic()
    while not pred():
        assert time.monotonic() - t0 < DEADLINE_S, f"timed out waiting for {what}"
        ex.spin_once(timeout_sec=0.05)


def _run(tmp_path, domain, fault=None, pause_s=2.0, cycles=2):
    """One lock-step run; ``fault``: None, "stop" (SIGSTOP the controller for ``pause_s`` once 300
    commands were seen) or "kill" (SIGKILL it then). The bag's path and how the plant exited."""
    from sensor_msgs.msg import JointState

    from exo_ros_common.interfaces import RECORD_QOS

    tmp_path.mkdir(parents=True, exist_ok=True)
    bag = tmp_path / "bag"
    with Graph(domain, tmp_path) as g, client_node(domain, "test_watch") as (node, ex):
        commands = []
        sub = node.create_subscription(JointState, "/exo_controller/commands", commands.append, RECORD_QOS)
        g.start("recorder", bag_dir=str(bag))
        g.start("controller")
        g.start("player", cycles=cycles)
        spin_until(ex, lambda: sub.get_publisher_count() >= 1, "the test to hear the controller")
        g.start("plant")
        if fault is not None:
            spin_until(ex, lambda: len(commands) >= 300, "300 commands")
            if fault == "kill":
                g.stop("controller", signal.SIGKILL)
            else:
                g.procs["controller"].send_signal(signal.SIGSTOP)
                t0 = time.monotonic()
                while time.monotonic() - t0 < pause_s:    # the fault is a duration
                    ex.spin_once(timeout_sec=0.05)
                assert g.procs["plant"].poll() is None     # the plant waited
                g.procs["controller"].send_signal(signal.SIGCONT)
        code = g.procs["plant"].wait(timeout=DEADLINE_S)
        keys = ("player", "recorder") if fault == "kill" else ("player", "controller", "recorder")
        for key in keys:
            assert g.stop(key)[0] == 0, g.log(key)
        return bag, code, g.log("plant")


def _controller_states(bag):
    from mcap_ros2.reader import read_ros2_messages

    out = []
    for m in read_ros2_messages(str(next(bag.glob("*.mcap"))), topics=["/exo_controller/controller_state"]):
        msg = m.ros_msg
        out.append((msg.header.stamp.sec, msg.header.stamp.nanosec, tuple(msg.joint_names),
                    tuple((tuple(p.positions), tuple(p.velocities), tuple(p.accelerations), tuple(p.effort),
                           p.time_from_start.sec, p.time_from_start.nanosec) for p in msg.points)))
    return out


def test_controller_paused_for_2_s_leaves_the_run_bit_for_bit(tmp_path, ros_domain):
    ref_bag, code, log = _run(tmp_path / "ref", ros_domain)
    assert code == 0, log
    bag, code, log = _run(tmp_path / "paused", ros_domain, fault="stop")
    assert code == 0, log
    ref, got = read_bag(ref_bag), read_bag(bag)
    for topic in STREAMS:
        a, b = ref[topic], got[topic]
        assert a.count == b.count > 100, topic
        np.testing.assert_array_equal(a.stamp_ns, b.stamp_ns)
        for name in ("position", "velocity", "effort"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=f"{topic} {name}")
        assert a.frame_id == b.frame_id and a.names == b.names
    np.testing.assert_array_equal(ref["/clock"].clock_ns, got["/clock"].clock_ns)
    assert _controller_states(ref_bag) == _controller_states(bag)
    assert not Frame.mask(got["/joint_states"].frame_id, Frame.SAFE_TORQUE, got["/joint_states"].count).any()
    fin = [e for e in load_bag(bag).events if e["event"] == "finished"][-1]
    assert fin["safe_steps"] == 0 and fin["command_timeouts"] == 0
    assert fin["wall_s"] > 2.0  # it did wait through the pause


def test_killed_controller_gets_the_safe_torque_and_the_result_says_it_was_gone(tmp_path, ros_domain):
    bag, code, log = _run(tmp_path, ros_domain, fault="kill")
    assert code == 0, log
    run = load_bag(bag)
    timeouts = [e for e in run.events if e["event"] == "command_timeout"]
    assert len(timeouts) == 1 and timeouts[0]["controller_alive"] is False, timeouts
    fin = [e for e in run.events if e["event"] == "finished"][-1]
    assert fin["reason"] == EndReason.DONE.value and fin["safe_steps"] > 0 and fin["command_timeouts"] == 1
    js = read_bag(bag)["/joint_states"]
    safe = Frame.mask(js.frame_id, Frame.SAFE_TORQUE, js.count)
    first = int(np.argmax(safe))
    assert first >= 300 and safe[first:].all()          # from the death to the end
    assert fin["safe_steps"] == int(safe.sum())
