"""Issue #20 item 2: in real time the plant's oldest accepted command is the running law's safe age
(exo_study.workspace_stability.safe_command_age_periods). PD at 1 kHz held at its worst pose of the
workspace (where one period of delay is unstable), the controller stalled (SIGSTOP) mid-run: the
plant takes the age 0 from the controller's law event, rides the stall on the safe torque and
finishes without divergence."""

import json
import math
import signal
import time

import numpy as np
import pytest

from exo_control.gains import Gains
from exo_dynamics import ExoModel
from exo_dynamics.joints import clinical_deg_to_model
from exo_gait_player.default import default_reference
from exo_gait_player.reference import GaitReference
from exo_study import workspace_stability as ws
from exo_sim.stepping import EndReason

from graph_harness import DEADLINE_S, Graph, client_node, wait_for

pytestmark = pytest.mark.ros


def held_pose_reference(path, pose_deg):
    """A reference file holding one clinical leg pose (both legs): every harmonic zero."""
    d = default_reference(1.2).to_dict()
    q = clinical_deg_to_model(np.concatenate([pose_deg, pose_deg]))
    coeffs = np.zeros((6, len(d["coefficients_model_rad"][0])))
    coeffs[:, 0] = q
    d["coefficients_model_rad"] = coeffs.tolist()
    d["mean_cycle_clinical_deg"] = [list(np.concatenate([pose_deg, pose_deg]))] * len(d["cycle_percent"])
    d["source"] = f"held pose {list(pose_deg)} deg (test)"
    ref = GaitReference.from_dict(d)
    ref.save(path)
    return ref


class RunWatch:
    """What the test process observes of a real-time run: the events, and the plant's simulated
    time from its states (best effort, the latest only: this test's executor must not fall behind
    the 1 kHz stream). The run lasts until the test stops the plant, so every fault and switch is
    mid-run however slowly this process gets to it (a fixed-length run ended before the switch
    on a busy machine)."""

    def __init__(self, node, ex):
        from rclpy.qos import qos_profile_sensor_data
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String

        from exo_ros_common.interfaces import EVENTS, EVENTS_QOS

        self.ex = ex
        self.events: list[dict] = []
        self.latest_ns = None
        node.create_subscription(String, EVENTS, lambda m: self.events.append(json.loads(m.data)), EVENTS_QOS)
        node.create_subscription(JointState, "/joint_states", self._state, qos_profile_sensor_data)

    def _state(self, msg) -> None:
        self.latest_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec

    def seen(self, kind: str, **match) -> list[dict]:
        self.ex.spin_once(timeout_sec=0.02)
        return [e for e in self.events if e.get("event") == kind and all(e.get(k) == v for k, v in match.items())]

    def run_time_s(self) -> float:
        """The plant's simulated time of the newest state seen (s; -inf before the start)."""
        self.ex.spin_once(timeout_sec=0.02)
        started = [e for e in self.events if e.get("event") == "started"]
        if not started or self.latest_ns is None:
            return -math.inf
        return (self.latest_ns - started[-1]["epoch_ns"]) * 1e-9

    def wait_run_time(self, t_s: float, what: str) -> None:
        wait_for(lambda: self.run_time_s() >= t_s, what)


#: Cycles the player offers: far more than any of these runs lasts (the test stops the plant).
LONG_RUN_CYCLES = 500


def stop_plant_and_finish(g, watch: RunWatch) -> dict:
    """SIGINT the plant (mid-run): its ``finished`` event, the node's exit 0, the others stopped."""
    assert g.stop("plant", timeout=DEADLINE_S)[0] == 0, g.log("plant")
    fin = wait_for(lambda: watch.seen("finished"), "the plant's finished event")[-1]
    for key in ("player", "controller"):
        assert g.stop(key)[0] == 0, g.log(key)
    return fin


def test_realtime_pd_at_its_worst_pose_with_a_stalled_controller_does_not_diverge(tmp_path, ros_domain):
    dyn = ExoModel.from_subject("M01").leg_dynamics()
    pose, rho = ws.worst_pose(dyn, Gains.default(), "pd", 1000.0, 1)
    assert rho > 1.0                                       # one period of delay is unstable here
    ref_file = tmp_path / "held.json"
    held_pose_reference(ref_file, pose)
    with Graph(ros_domain, tmp_path) as g, client_node(ros_domain, "test_events") as (node, ex):
        watch = RunWatch(node, ex)
        g.start("controller", controller="pd")
        g.start("plant", mode="realtime",  # no recorder: the controller and this test listen
                wait_for_topics=["/joint_states=2", "/exo_controller/commands=1", "/exo_sim/events=1"])
        wait_for(lambda: watch.seen("command_age", controller="pd"), "the plant's command age for PD")
        # the plant and the controller are up: the run starts 2 s after the player sees its subscribers
        g.start("player", cycles=LONG_RUN_CYCLES, use_sim_time=False, start_time_s=0.0, realtime_lead_s=2.0,
                reference_file=str(ref_file))
        watch.wait_run_time(0.5, "half a second of the run")
        g.procs["controller"].send_signal(signal.SIGSTOP)
        time.sleep(0.5)  # the fault itself is a duration: a controller stalled for 0.5 s
        g.procs["controller"].send_signal(signal.SIGCONT)
        resumed = watch.run_time_s()
        watch.wait_run_time(resumed + 1.0, "a second of the run after the stall")
        fin = stop_plant_and_finish(g, watch)
    age = [e for e in watch.events if e.get("event") == "command_age" and e.get("controller") == "pd"][-1]
    assert age["max_command_age_periods"] == 0 and age["safe_periods"] == 0
    assert fin["reason"] == EndReason.STOPPED.value and fin["max_command_age"] == 0
    assert fin["safe_steps"] >= 300                        # the stall rode on the safe torque
    assert not [e for e in watch.events if e.get("event") == "diverged"]


def test_realtime_law_switch_mid_run_sets_the_new_laws_age(tmp_path, ros_domain):
    """CT (safe age capped at 1) switched to PD mid-run at PD's worst pose: the plant's command age
    follows the controller's law event to 0, and the run goes on without divergence."""
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    dyn = ExoModel.from_subject("M01").leg_dynamics()
    pose, _ = ws.worst_pose(dyn, Gains.default(), "pd", 1000.0, 1)
    ref_file = tmp_path / "held.json"
    held_pose_reference(ref_file, pose)
    with Graph(ros_domain, tmp_path) as g, client_node(ros_domain, "test_switch") as (node, ex):
        watch = RunWatch(node, ex)
        client = AsyncParameterClient(node, "exo_controller")
        g.start("controller", controller="ct")
        g.start("plant", mode="realtime",
                wait_for_topics=["/joint_states=2", "/exo_controller/commands=1", "/exo_sim/events=1"])
        wait_for(lambda: watch.seen("command_age", controller="ct"), "the plant's command age for CT")
        g.start("player", cycles=LONG_RUN_CYCLES, use_sim_time=False, start_time_s=0.0, realtime_lead_s=2.0,
                reference_file=str(ref_file))
        watch.wait_run_time(0.1, "a tenth of a second of the run")  # the switch is mid-run
        assert client.wait_for_services(timeout_sec=DEADLINE_S)
        fut = client.set_parameters([Parameter("controller", value="pd")])
        ex.spin_until_future_complete(fut, timeout_sec=DEADLINE_S)
        assert fut.result().results[0].successful
        pd_age = wait_for(lambda: watch.seen("command_age", controller="pd"), "the plant's command age for PD")[-1]
        watch.wait_run_time(pd_age["t_s"] + 1.0, "a second of PD after the switch")
        fin = stop_plant_and_finish(g, watch)
    ages = {e["controller"]: e for e in watch.events if e.get("event") == "command_age"}
    assert ages["ct"]["max_command_age_periods"] == 1 and ages["ct"]["safe_periods"] >= 1
    assert ages["pd"]["max_command_age_periods"] == 0 and ages["pd"]["safe_periods"] == 0
    assert ages["pd"]["t_s"] > 0.0                          # mid-run
    assert fin["reason"] == EndReason.STOPPED.value and fin["max_command_age"] == 0
    assert not [e for e in watch.events if e.get("event") == "diverged"]
