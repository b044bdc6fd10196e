"""Lose nothing: the recorder is part of the lock-step flow control, so a recorder paused for
seconds, a killed gait player and a machine with every core busy cost time, never data; in real
time, where losses are possible by nature, they are counted exactly and written into the bag.
And exo-bringup stops its nodes in order, finishing every bag, and lets the plant run its
safe-torque phase to the end when the controller dies."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from exo_analysis.analysis import load_bag
from exo_bag.reader import read_bag
from exo_bringup.nodes import recorder_publishers
from exo_gait_player.default import default_reference
from exo_sim.stepping import EndReason

from graph_harness import DEADLINE_S, Graph, client_node, ros_env, wait_for

pytestmark = pytest.mark.ros


def busy_loops(n=2):
    """Every core kept busy (as ../shared/tools/under-load does), for the duration of a test."""
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]


def end_step(cycles, speed=1.2):
    import math

    return int(math.ceil(cycles * default_reference(speed).period * 1e9 / 1_000_000 - 1e-9))


def _spin_until(ex, pred, what):
    """Spin the test's client executor until ``pred()`` holds (fails after DEADLINE_S)."""
    t0 = time.monotonic()
    while not pred():
        assert time.monotonic() - t0 < DEADLINE_S, f"timed out waiting for {what}"
        ex.spin_once(timeout_sec=0.05)


def recording(bag):
    return [e for e in load_bag(bag).events if e["event"] == "recording"][-1]


def test_paused_recorder_killed_player_busy_cores_lose_nothing(tmp_path, ros_domain):
    """Lock-step, the four nodes started one by one with their config files (as ros2 run users
    do, with the start gates exo-bringup sets), both cores busy: the recorder is paused for 3 s mid-run (SIGSTOP / SIGCONT), the gait
    player (which published its whole plan at once: lookahead_s 10) is killed mid-run. Every
    state the plant published is in the bag, each once, in order; every command and controller
    state too; the recorder reports nothing lost."""
    from sensor_msgs.msg import TimeReference

    bag = tmp_path / "bag"
    cycles = 3
    loops = busy_loops()
    try:
        with Graph(ros_domain, tmp_path) as g:
            # losing nothing from the first message on, as exo-bringup runs them: the recorder
            # announces when its readers matched every stream's publisher, the plant and the player
            # wait for that, the controller for the recorder on its commands (a writer's match
            # alone lost the first 792 commands once, on a busy machine: exo_bag.ready)
            g.start("recorder", bag_dir=str(bag), wait_for_publishers=recorder_publishers(coupled=False))
            g.wait_log("recorder", "recording ")  # subscribed before anyone publishes
            g.start("controller", wait_command_subscribers=2)
            g.start("player", cycles=cycles, lookahead_s=10.0, wait_for_recorder=True)
            acks = []
            with client_node(ros_domain, "test_watch") as (node, ex):
                from exo_ros_common.interfaces import RECORD_QOS

                sub = node.create_subscription(TimeReference, "/recorder/progress",
                                               lambda m: acks.append(m.time_ref.sec * 10 ** 9 + m.time_ref.nanosec),
                                               RECORD_QOS)

                def spin_until(pred, what):
                    _spin_until(ex, pred, what)

                spin_until(lambda: sub.get_publisher_count() >= 1, "the test to hear the recorder")
                # a small window: the plant meets it within the pause however slow the machine is
                g.start("plant", record_timeout_s=60.0, record_window_steps=50, wait_for_recorder=True)

                spin_until(lambda: acks and acks[-1] >= 300_000_000, "0.3 s of states recorded")
                g.stop("player", signal.SIGKILL)                 # the player dies mid-run
                g.procs["recorder"].send_signal(signal.SIGSTOP)  # the recorder stalls ...
                t_pause = time.monotonic()
                n_acks = None
                while time.monotonic() - t_pause < 3.0:
                    ex.spin_once(timeout_sec=0.05)
                    if n_acks is None and time.monotonic() - t_pause > 0.5:
                        n_acks = len(acks)                        # (one may have been in flight)
                assert len(acks) == n_acks                        # it was stalled
                assert g.procs["plant"].poll() is None            # the plant waits for it
                g.procs["recorder"].send_signal(signal.SIGCONT)  # ... for 3 s
            assert g.procs["plant"].wait(timeout=DEADLINE_S) == 0, g.log("plant")
            for key in ("controller", "recorder"):
                assert g.stop(key)[0] == 0, g.log(key)
    finally:
        for p in loops:
            p.kill()
            p.wait()
    b = read_bag(bag)
    assert b.summary.complete
    n = end_step(cycles)
    js = b["/joint_states"]
    np.testing.assert_array_equal(js.stamp_ns, np.arange(n + 1) * 1_000_000)  # every state, once, in order
    counts = {t: s.message_count for t, s in b.summary.topics.items()}
    assert counts["/exo_controller/commands"] == n + 1       # every state answered, every answer kept
    assert counts["/exo_controller/controller_state"] == n // 10 + 1
    assert counts["/clock"] == n // 10 + 1 + (n % 10 != 0)
    rec = recording(bag)
    # every stream complete; parameter events a node publishes while it is still being discovered
    # (its start-up declarations) may precede the match with the recorder (run-time changes are
    # recorded: test_switch_law_at_run_time)
    lost = {t: c for t, c in rec["topics"].items() if c["lost"] and t != "/parameter_events"}
    assert not lost, lost
    fin = [e for e in load_bag(bag).events if e["event"] == "finished"][-1]
    assert fin["flow_control"] and fin["recorder_waits"] >= 1 and fin["recorder_wait_s"] > 0
    assert fin["safe_steps"] == 0 and fin["steps"] == n


def test_the_recorder_is_ready_once_its_readers_matched_and_then_nothing_is_lost(tmp_path, ros_domain):
    """The recorder announces /recorder/ready only once its own reader has matched the publisher
    it was told to expect (not when the publisher's writer has matched the reader: the other side
    of the match, discovered on its own and seen up to 1.1 s apart on a busy machine). A publisher
    that then waits for both sides loses none of a burst sent at once, with both cores busy."""
    from sensor_msgs.msg import JointState, TimeReference

    from exo_ros_common.interfaces import READY_QOS, RECORDER_READY, STREAM_QOS

    bag = tmp_path / "bag"
    n = 2000
    loops = busy_loops()
    try:
        with Graph(ros_domain, tmp_path) as g:
            g.start("recorder", bag_dir=str(bag), wait_for_publishers=["/joint_states=1"])
            with client_node(ros_domain, "test_ready") as (node, ex):
                ready = []
                sub = node.create_subscription(TimeReference, RECORDER_READY, ready.append, READY_QOS)

                def spin_until(pred, what):
                    _spin_until(ex, pred, what)

                spin_until(lambda: sub.get_publisher_count() >= 1, "the recorder's ready publisher")
                assert not ready  # (no publisher of the states exists yet: it cannot be ready)
                created_ns = time.time_ns()
                pub = node.create_publisher(JointState, "/joint_states", STREAM_QOS)
                spin_until(lambda: ready and pub.get_subscription_count() >= 1, "the recorder's ready")
                stamp = ready[0].header.stamp
                assert stamp.sec * 10 ** 9 + stamp.nanosec >= created_ns  # ready only after the publisher
                for k in range(n):  # at once: no message waits for anything
                    msg = JointState(name=["a"], position=[float(k)])
                    msg.header.stamp.nanosec = k
                    pub.publish(msg)
                from rclpy.duration import Duration

                assert pub.wait_for_all_acked(Duration(seconds=DEADLINE_S))
            assert g.stop("recorder")[0] == 0
    finally:
        for p in loops:
            p.kill()
            p.wait()
    js = read_bag(bag)["/joint_states"]
    np.testing.assert_array_equal(js.stamp_ns, np.arange(n))  # every message, once, in order
    rec = recording(bag)
    assert rec["topics"]["/joint_states"] == {"received": n, "lost": 0}
    assert rec["ready_after_s"] > 0


def test_losses_are_counted_from_sequence_numbers(tmp_path, ros_domain):
    """A publisher with a 10-message queue sends 20,000 messages while the recorder is stopped
    (SIGSTOP), then one more once it runs again: most are lost (the queue and the transport
    overflow), and received + lost counts every one of them exactly. (A loss at the very end of a
    stream, with no later message, shows in no sequence number: for the states the analysis
    compares with the plant's own count.)"""
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    bag = tmp_path / "bag"
    with Graph(ros_domain, tmp_path) as g:
        g.start("recorder", bag_dir=str(bag))
        with client_node(ros_domain, "test_burst") as (node, ex):
            pub = node.create_publisher(JointState, "/desired_joint_states", QoSProfile(
                history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE))
            t0 = time.monotonic()
            while pub.get_subscription_count() < 1:
                assert time.monotonic() - t0 < DEADLINE_S
                ex.spin_once(timeout_sec=0.05)
            msg = JointState(name=["a"] * 6, position=[0.0] * 6)
            pub.publish(msg)
            g.procs["recorder"].send_signal(signal.SIGSTOP)
            for _ in range(20_000):
                pub.publish(msg)
            g.procs["recorder"].send_signal(signal.SIGCONT)
            time.sleep(0.5)  # (the fault: a burst the stalled recorder cannot hold; then it runs)
            pub.publish(msg)  # the message after the gap that reveals it
            from rclpy.duration import Duration

            pub.wait_for_all_acked(Duration(seconds=5))
        assert g.stop("recorder")[0] == 0
    rec = recording(bag)["topics"]["/desired_joint_states"]
    assert rec["received"] == read_bag(bag).summary.topics["/desired_joint_states"].message_count
    assert rec["lost"] > 0 and rec["received"] + rec["lost"] == 20_002, rec


def test_realtime_losses_are_counted_exactly(tmp_path, ros_domain):
    """Real time does not wait for the recorder: the recorder is paused for 2.5 s at 1 kHz.
    Whatever is lost (the queues may hold it all) is counted per topic from sequence numbers,
    exactly (states: published - recorded), and written into the bag."""
    import yaml
    from sensor_msgs.msg import JointState

    from exo_ros_common.interfaces import RECORD_QOS

    bag = tmp_path / "bag"
    with Graph(ros_domain, tmp_path) as g:
        g.start("recorder", bag_dir=str(bag))
        g.start("controller")
        g.start("player", cycles=5, use_sim_time=False, start_time_s=0.0, realtime_lead_s=2.0)
        g.start("plant", mode="realtime")
        states = []
        with client_node(ros_domain, "test_watch") as (node, ex):
            node.create_subscription(JointState, "/joint_states", states.append, RECORD_QOS)
            t0 = time.monotonic()
            while len(states) < 500:                       # into the run
                assert time.monotonic() - t0 < DEADLINE_S, "no states"
                ex.spin_once(timeout_sec=0.05)
        g.procs["recorder"].send_signal(signal.SIGSTOP)
        time.sleep(2.5)  # the fault itself is a duration: a recorder stalled for 2.5 s
        g.procs["recorder"].send_signal(signal.SIGCONT)
        assert g.procs["plant"].wait(timeout=DEADLINE_S) == 0, g.log("plant")
        for key in ("player", "controller", "recorder"):
            assert g.stop(key)[0] == 0, g.log(key)
    b = read_bag(bag)
    fin = [e for e in load_bag(bag).events if e["event"] == "finished"][-1]
    published = fin["steps"] + 1
    recorded = b.summary.topics["/joint_states"].message_count
    rec = recording(bag)
    assert rec["topics"]["/joint_states"]["lost"] == published - recorded
    assert rec["topics"]["/joint_states"]["received"] == recorded
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    meta = json.loads(info["custom_data"]["recording_json"])
    assert meta["topics"]["/joint_states"]["lost"] == published - recorded
    from mcap.reader import make_reader

    with open(next(bag.glob("*.mcap")), "rb") as f:
        records = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert json.loads(records["exo_recording"]["json"]) == meta


def _bringup(tmp_path, domain, *args):
    cmd = [sys.executable, "-m", "exo_bringup.entry", "bringup", "--domain-id", str(domain), "--no-analyze",
           "--bag-dir", str(tmp_path / "bags"), *args]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=ros_env(domain, tmp_path), start_new_session=True)


def _log_dir(p) -> Path:
    first = p.stdout.readline()
    assert "logs in" in first, first
    return Path(first.split("logs in ")[1].strip())


def _pids(logs) -> dict | None:
    """exo-bringup's ``<law>_pids.txt`` (node=PID lines, written once every process is started)."""
    files = list(logs.glob("*_pids.txt"))
    text = files[0].read_text() if files else ""
    pids = {k: int(v) for k, _, v in (line.partition("=") for line in text.split()) if v.isdigit()}
    return pids if {"gait_player", "exo_controller"} <= set(pids) and text.endswith("\n") else None


def test_bringup_stops_in_order_on_sigterm_and_every_bag_is_finished(tmp_path, ros_domain):
    p = _bringup(tmp_path, ros_domain, "--controller", "pd", "ct", "--cycles", "20", "--separate")
    try:
        logs = _log_dir(p)
        wait_for(lambda: (logs / "pd_plant_simulator.log").exists() and
                 "event started" in (logs / "pd_plant_simulator.log").read_text(), "the pd run to start")
        p.send_signal(signal.SIGTERM)
        out, _ = p.communicate(timeout=DEADLINE_S)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    assert p.returncode == 0, out
    assert "stopped by a signal" in out and "KILLED" not in out
    line = [x for x in out.splitlines() if "nodes stopped in order" in x][0]
    order = [n for n in ("plant_simulator", "gait_player", "exo_controller", "recorder") if n in line]
    assert order == ["plant_simulator", "gait_player", "exo_controller", "recorder"]
    bags = list((tmp_path / "bags").iterdir())
    assert len(bags) == 1                                   # the ct run never started
    from rosbags.highlevel import AnyReader

    with AnyReader(bags) as reader:                         # finished: no recovery needed
        assert sum(c.msgcount for c in reader.connections if c.topic == "/joint_states") > 0
    fin = [e for e in load_bag(bags[0]).events if e["event"] == "finished"][-1]
    assert fin["reason"] == EndReason.STOPPED.value


def test_controller_death_under_bringup_lets_the_plant_finish_on_safe_torque(tmp_path, ros_domain):
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import JointState

    p = _bringup(tmp_path, ros_domain, "--controller", "ct", "--cycles", "2", "--separate")
    try:
        logs = _log_dir(p)
        with client_node(ros_domain, "test_watch") as (node, ex):   # subscribes only: not a foreign graph
            # the controller must die mid-run: after its first answer, before the run's end (a
            # 2-cycle lock-step run can take less than this client's discovery). The gait player
            # is held before its first sample (it waits for the recorder's readiness first,
            # seconds after its start) until this client's subscription has matched the commands'
            # publisher; then the first command this client hears stops the player again, which
            # holds the run (in lock-step the controller answers a state only once the samples
            # around it have arrived, and the plant waits for the answer)
            pids = wait_for(lambda: _pids(logs), "the nodes' PIDs")
            player = pids["gait_player"]
            heard = []

            def first_command(_msg) -> None:
                if not heard:
                    os.kill(player, signal.SIGSTOP)
                    heard.append(True)

            os.kill(player, signal.SIGSTOP)
            try:
                sub = node.create_subscription(JointState, "/exo_controller/commands", first_command,
                                               qos_profile_sensor_data)
                wait_for(lambda: ex.spin_once(timeout_sec=0.02) or sub.get_publisher_count() >= 1,
                         "this client to match the controller's commands")
                os.kill(player, signal.SIGCONT)
                t0 = time.monotonic()
                while not heard and time.monotonic() - t0 < DEADLINE_S:
                    ex.spin_once(timeout_sec=0.05)
                assert heard, "the controller never answered"
                os.kill(pids["exo_controller"], signal.SIGKILL)
            finally:
                os.kill(player, signal.SIGCONT)
        out, _ = p.communicate(timeout=DEADLINE_S)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    assert p.returncode == 1, out
    assert "exo_controller died" in out and "the plant goes on to the end of the run" in out
    bag = next((tmp_path / "bags").iterdir())
    run = load_bag(bag)
    kinds = [e["event"] for e in run.events]
    assert "command_timeout" in kinds
    fin = [e for e in run.events if e["event"] == "finished"][-1]
    assert fin["reason"] == EndReason.DONE.value and fin["steps"] == end_step(2) and fin["safe_steps"] > 0
    js = read_bag(bag)["/joint_states"]
    assert js.count == end_step(2) + 1 and js.frame_id[-1] == "safe_torque"
