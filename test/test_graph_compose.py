"""The plant and the controller composed in one process (``exo-plant-controller``,
``exo-bringup --compose``; manual composition on one EventsExecutor): the bag is the
separate-process graph's, step for step (lock-step is deterministic), with the offline runner's
metrics; a stop signal at any moment ends the composed process cleanly and the bag is finished;
the plant's exit code (3: diverged) is the process's. (Run-time law switching of the composed
controller: test_graph_control.py, parametrised.)

Every wait is on an observed fact (a process exit, a file); delays come from a seeded generator."""

import signal
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import pytest

from exo_analysis.analysis import analyze_bags, load_bag
from exo_bag.reader import read_bag
from exo_control.desired import ReferenceMode
from exo_dynamics.joints import JOINT_NAMES

from graph_harness import DEADLINE_S, Graph, client_node
from test_graph_lockstep import _bringup, _offline, _problems
from test_graph_signals import ROUNDS, STOP_WITHIN_S, _bag_ok, _signal_later

pytestmark = pytest.mark.ros
#: The topics whose every message is part of the deterministic run (the rest: events at start-up
#: and stop, parameter events during discovery, depend on timing).
STEP_TOPICS = ("/joint_states", "/exo_controller/commands", "/exo_controller/controller_state", "/clock",
               "/desired_joint_states")


@dataclass(frozen=True)
class _Shot:
    """A stop signal for one process of a round: which, what, how long after exec (s)."""

    key: str
    sig: signal.Signals
    delay: float


def _shoot(g: Graph, shot: _Shot) -> tuple[_Shot, int | None, float, str]:
    """Signal the process after the shot's delay; (shot, exit code, s from signal to exit, its log)."""
    out = {}
    _signal_later(g.procs[shot.key], shot.delay, shot.sig, out, shot.key)
    code, took, _, _ = out[shot.key]
    return shot, code, took, g.log(shot.key)


@pytest.fixture(scope="module")
def composed_bags(tmp_path_factory):
    """One exo-bringup --compose call: PD and CT, one cycle, seed 3."""
    return _bringup(tmp_path_factory.mktemp("composed"), ["pd", "ct"], "--compose")


@pytest.fixture(scope="module")
def separate_bags(tmp_path_factory):
    """The same CT run with four separate processes."""
    return _bringup(tmp_path_factory.mktemp("separate"), ["ct"], "--separate")


def test_composed_graph_records_the_separate_graphs_run(composed_bags, separate_bags):
    """Every state, command, controller state, clock and desired sample of the composed CT run
    equals the separate-process run's (bit for bit: the same arithmetic on the same inputs; the
    controller states' serialized bytes too, padding included: exo_ros_common.wire_trajectory)."""
    cs = "/exo_controller/controller_state"
    composed, separate = (read_bag(composed_bags["ct"], raw_topics=[cs]),
                          read_bag(separate_bags["ct"], raw_topics=[cs]))
    assert composed.summary.complete and separate.summary.complete
    for topic in STEP_TOPICS:
        assert composed.summary.topics[topic].message_count == separate.summary.topics[topic].message_count, topic
    for topic in ("/joint_states", "/exo_controller/commands", "/desired_joint_states"):
        a, b = composed[topic], separate[topic]
        np.testing.assert_array_equal(a.stamp_ns, b.stamp_ns)
        for field in ("position", "velocity", "effort"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=f"{topic} {field}")
    assert [d for _, d in composed.raw[cs]] == [d for _, d in separate.raw[cs]]
    kinds = {e["event"] for e in load_bag(composed_bags["ct"]).events}
    assert {"started", "finished", "controller_summary", "desired_stream"} <= kinds  # the controller closed too


def test_composed_graph_parity_with_offline_runner_and_separate_graph(composed_bags, separate_bags):
    """The composed graph's metrics = the offline runner's (hermite, seed 3) and the separate
    graph's, to 1e-6 deg (and N m)."""
    rows, _, problems = analyze_bags([composed_bags["pd"], composed_bags["ct"]])
    assert len(rows) == 2 and not any(_problems(p) for p in problems.values()), problems
    separate = analyze_bags([separate_bags["ct"]])[0][0]
    offline = _offline(["pd", "ct"], ReferenceMode.HERMITE)
    keys = ["rmse_deg", "max_error_deg", "sse_deg", "torque_rms_nm",
            *[f"rmse_{j}_deg" for j in JOINT_NAMES], *[f"torque_rms_{j}_nm" for j in JOINT_NAMES]]
    for r in rows:
        for k in keys:
            assert r[k] == pytest.approx(offline[r["controller"]][k], abs=1e-6), (r["controller"], k)
            if r["controller"] == "ct":
                assert r[k] == pytest.approx(separate[k], abs=1e-6), k


def test_divergence_exit_code_is_the_composed_process_s(tmp_path, ros_domain):
    """PD at 100 Hz diverges: the composed process exits 3 (the plant's code, not the controller's
    0), and exo-bringup reports it."""
    with Graph(ros_domain, tmp_path) as g:
        g.start("recorder", bag_dir=str(tmp_path / "bag"))
        g.start("player", cycles=1)
        p = g.start("plant_controller", per_node={"plant": {"control_rate_hz": 100.0},
                                                  "controller": {"controller": "pd"}})
        assert p.wait(timeout=120) == 3, g.log("plant_controller")
        for key in ("player", "recorder"):
            assert g.stop(key)[0] == 0, g.log(key)
    kinds = [e["event"] for e in load_bag(tmp_path / "bag").events]
    assert "diverged" in kinds and "controller_summary" in kinds
    from exo_bringup.bringup import main as bringup

    assert bringup(["--controller", "pd", "--control-rate", "100", "--compose", "--bag-dir", str(tmp_path / "b"),
                    "--domain-id", str(ros_domain), "--no-analyze"]) == 3


def test_signals_at_random_moments_stop_the_composed_process_cleanly(tmp_path, ros_domain):
    """20 rounds of the recorder, the player and the composed plant + controller started together,
    each signalled (SIGINT or SIGTERM) at its own random delay in 0-1.5 s after exec (imports,
    construction of either node, discovery, stepping, shutdown); every 5th round a second signal
    during the stop. Every process exits 0 within 2 s of its signal, without a traceback, and the
    bag is finished (or not begun)."""
    rng = np.random.default_rng(17)
    failures = []
    for r in range(ROUNDS):
        rd = tmp_path / f"round{r}"
        rd.mkdir()
        with Graph(ros_domain, rd) as g, ThreadPoolExecutor(3) as pool:
            g.start("recorder", bag_dir=str(rd / "bag"))
            g.start("player", cycles=50)
            g.start("plant_controller")
            shots = [_Shot(key, signal.SIGINT if rng.random() < 0.5 else signal.SIGTERM, float(rng.uniform(0, 1.5)))
                     for key in g.procs]
            pending = {shot.key: pool.submit(_shoot, g, shot) for shot in shots}
            if r % 5 == 4:  # once the composed process is gone, a second signal to whatever still stops
                pending["plant_controller"].result()
                for p in g.procs.values():
                    if p.poll() is None:
                        p.send_signal(signal.SIGTERM)
            ended = [f.result() for f in pending.values()]
        failures += [f"round {r} {shot.key}: {shot.sig.name} at {shot.delay:.2f} s -> exit {code} after {took:.2f} s"
                     f"\n{log[-1500:]}" for shot, code, took, log in ended
                     if code != 0 or took > STOP_WITHIN_S or "Traceback" in log]
        failures += [f"round {r}: {bad}" for bad in [_bag_ok(rd / "bag")] if bad]
    assert not failures, "\n".join(failures)


def test_composed_process_stops_with_its_run_in_bringup(tmp_path, ros_domain):
    """exo-bringup --compose says the composed process ended with the run, the controller with
    the plant (one process, stopped at the plant's stage), and gives both nodes its PID."""
    import subprocess
    import sys

    from graph_harness import ros_env

    text = subprocess.run([sys.executable, "-m", "exo_bringup.entry", "bringup", "--controller", "pd", "--compose",
                           "--bag-dir", str(tmp_path), "--domain-id", str(ros_domain), "--no-analyze"],
                          capture_output=True, text=True, env=ros_env(ros_domain, tmp_path), timeout=300).stdout
    assert "nodes stopped in order: plant_simulator+exo_controller exit 0 (finished the run), gait_player exit 0" \
        in text, text
    logs = text.split("logs in ")[1].split()[0]
    pids = dict(line.split("=") for line in open(f"{logs}/pd_pids.txt").read().split())
    assert pids["plant_simulator"] == pids["exo_controller"] != pids["recorder"]


def test_composed_controller_is_never_taken_as_gone(tmp_path, ros_domain):
    """Fast DDS never asserts a writer's automatic liveliness to a reader of the same participant,
    so the composed controller's liveliness 'expires' one lease (9 s) after its start, however
    alive it is. The composed process stopped for 10 s (SIGSTOP) mid-run: once it runs again that
    expiry is seen, and the plant must not take its own process's controller as gone (no safe
    torque, no timeout)."""
    import time

    from sensor_msgs.msg import JointState

    from exo_ros_common.interfaces import ALIVE_LEASE_S, RECORD_QOS
    from exo_sim.stepping import EndReason

    bag = tmp_path / "bag"
    after = 2000  # states (2 s of simulated time) watched once the expiry is seen
    with Graph(ros_domain, tmp_path) as g:
        g.start("recorder", bag_dir=str(bag))
        g.start("player", cycles=20)  # longer than the test needs: the test ends the run
        p = g.start("plant_controller")
        g.wait_log("plant_controller", "event started")
        p.send_signal(signal.SIGSTOP)
        time.sleep(ALIVE_LEASE_S + 1.0)  # the fault is a duration: longer than the lease
        p.send_signal(signal.SIGCONT)
        g.wait_log("plant_controller", "controller liveliness: 0 alive")
        states = []
        with client_node(ros_domain, "test_watch") as (node, ex):
            node.create_subscription(JointState, "/joint_states", states.append, RECORD_QOS)
            t0 = time.monotonic()
            # a controller taken as gone would have had the safe torque (a timeout) within these
            while len(states) < after and p.poll() is None:
                assert time.monotonic() - t0 < DEADLINE_S, f"{len(states)} of {after} states"
                ex.spin_once(timeout_sec=0.05)
        assert g.stop("plant_controller")[0] == 0, g.log("plant_controller")
        log = g.log("plant_controller")
        for key in ("player", "recorder"):
            assert g.stop(key)[0] == 0, g.log(key)
    assert "controller liveliness: 0 alive" in log and "(in this process)" in log, log[-3000:]
    fin = [e for e in load_bag(bag).events if e["event"] == "finished"][-1]
    assert fin["reason"] in (EndReason.DONE.value, EndReason.STOPPED.value), fin
    assert fin["safe_steps"] == 0 and fin["command_timeouts"] == 0, fin
    assert fin["steps"] >= after, fin
