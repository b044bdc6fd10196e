"""Every run-time parameter of the controller, over ROS (issue #21): an rclpy parameter client
against a running controller in a lock-step graph.

rclpy hands the set-parameters check an ``array.array`` for a double array; the check once
accepted only lists, so every valid ``kp`` / ``kd`` / ``torque_limit`` change was refused. Here
each run-time parameter (``controller``, ``kp``, ``kd``, ``torque_limit``) gets invalid values
(each refused with a reason naming the parameter, what was expected and what was wrong) and
valid ones (each accepted), and every recorded torque is classified by the gains that reproduce
it from the recorded state: the changes act, in order, once, and the refused values never.

Synchronised on what is observed (commands seen, futures completed, the plant's exit).
"""

import math

import numpy as np
import pytest

from exo_bag.reader import read_bag
from exo_analysis.analysis import load_bag

from graph_harness import DEADLINE_S, Graph, client_node
from test_graph_control import KD, KP, spin_until, watch

pytestmark = pytest.mark.ros

KP2 = [500.0, 300.0, 200.0, 400.0, 300.0, 200.0]   # the valid kp
KD2 = [45.0, 35.0, 25.0, 45.0, 35.0, 25.0]
LIMIT_LOOSE = [100.0] * 6                          # the valid torque_limit
LIMIT_TIGHT = [5.0] * 6                            # binds: the clipping shows in the torque

#: (parameter, value, fragments of the refusal's reason)
INVALID = [
    ("kp", [-400.0, 300.0, 200.0, 400.0, 300.0, 200.0], ["kp: expected 6 finite numbers > 0", "-400.0 at l_hip"]),
    ("kp", [400.0, 300.0, 200.0], ["kp: expected 6 finite numbers", "got 3 value(s)"]),
    ("kp", [400.0, 300.0, math.nan, 400.0, 300.0, 200.0], ["non-finite value nan at l_ankle"]),
    ("kp", [math.inf] * 6, ["non-finite value inf at l_hip"]),
    ("kd", [0.0] * 6, ["kd: expected 6 finite numbers > 0", "0.0 at l_hip"]),
    ("torque_limit", [-1.0] * 6, ["torque_limit: expected 6 finite numbers >= 0", "-1.0 at l_hip"]),
    ("kp", [1e9] * 6, ["<= 100000 N m/rad", "1000000000.0 at l_hip"]),
    # our own: an integer array (ROS types), a string, a wrong law name, a read-only parameter
    ("kd", "fast", ["expected 'Type.DOUBLE_ARRAY'", "got 'Type.STRING'"]),  # rclpy's own type check
    ("torque_limit", [1.0, 2.0], ["torque_limit: expected 6 finite numbers", "got 2 value(s)"]),
    ("torque_limit", [5.0, 5.0, 5.0, 5.0, 5.0, -0.5], ["-0.5 at r_ankle"]),
    ("controller", "lqr", ["controller: expected one of ['pd', 'pd_g', 'ct', 'adaptive', 'sliding_mode'], got 'lqr'"]),
]
#: the valid changes, in order; kp as whole numbers, what ``ros2 param set`` sends for "[500, 300, ...]"
VALID = [("kp", [int(x) for x in KP2]), ("kd", KD2), ("torque_limit", LIMIT_LOOSE), ("torque_limit", LIMIT_TIGHT)]


def _stages():
    """The gains in force after each valid change, in order: (kp, kd, limit)."""
    kp, kd, lim = KP, KD, np.zeros(6)
    out = [(kp, kd, lim)]
    for name, value in VALID:
        v = np.asarray(value, dtype=float)
        kp, kd, lim = (v, kd, lim) if name == "kp" else (kp, v, lim) if name == "kd" else (kp, kd, v)
        out.append((kp, kd, lim))
    return out


def test_every_runtime_parameter_over_ros(tmp_path, ros_domain):
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from sensor_msgs.msg import JointState

    bag = tmp_path / "bag"
    with Graph(ros_domain, tmp_path) as g:
        g.start("recorder", bag_dir=str(bag))
        g.start("controller", controller="pd", reference_mode="exact")
        g.start("player", cycles=100)  # far longer than the test lets it run
        g.start("plant")
        commands, refused, accepted = [], [], []
        with client_node(ros_domain, "test_runtime_params") as (node, ex):
            watch(node, "/exo_controller/commands", JointState, commands)
            client = AsyncParameterClient(node, "exo_controller")
            assert client.wait_for_services(timeout_sec=DEADLINE_S)
            spin_until(ex, lambda: len(commands) >= 100, "100 commands of the PD law")

            def call(name, value):
                fut = client.set_parameters([Parameter(name, value=value)])
                ex.spin_until_future_complete(fut, timeout_sec=DEADLINE_S)
                assert fut.done(), f"no answer to setting {name}"
                return fut.result().results[0]

            for name, value, fragments in INVALID:
                refused.append((name, value, fragments, call(name, value)))
            read_only = call("subject", "M02")
            for name, value in VALID:
                before = len(commands)
                accepted.append((name, call(name, value)))
                # the next change only once this one has acted on some commands
                spin_until(ex, lambda: len(commands) >= before + 50, f"50 commands after {name}")
        # every change has acted: the test ends the run (a fixed-length one would take minutes on
        # a busy machine, or end before the last change)
        assert g.stop("plant", timeout=DEADLINE_S)[0] == 0, g.log("plant")
        for key in ("player", "controller", "recorder"):
            code, _ = g.stop(key)
            assert code == 0, g.log(key)

    for name, value, fragments, res in refused:
        assert not res.successful, (name, value)
        for f in fragments:
            assert f in res.reason, (name, value, f, res.reason)
        assert "\n" not in res.reason
    assert not read_only.successful and "read-only" in read_only.reason.lower(), read_only.reason
    for name, res in accepted:
        assert res.successful, (name, res.reason)

    # every applied torque: PD with the gains of one stage (the effort of state i answers state i-1)
    from exo_gait_player.default import default_reference

    ref = default_reference(1.2)
    js = read_bag(bag)["/joint_states"]
    stages = _stages()
    current, seen = 0, set()
    for i in range(1, js.count):
        q, qd, tau = js.position[i - 1, 1:7], js.velocity[i - 1, 1:7], js.effort[i, 1:7]
        q_d, qd_d, _ = ref.evaluate(js.stamp_ns[i - 1] * 1e-9)
        fits = []
        for s, (kp, kd, lim) in enumerate(stages):
            pd = kp * (q_d - q) + kd * (qd_d - qd)
            if lim.any():
                pd = np.clip(pd, -lim, lim)
            if np.allclose(tau, pd, atol=1e-9):
                fits.append(s)
        assert fits, f"state {i}: torque {tau} is no stage's PD"
        if current not in fits:
            later = [s for s in fits if s > current]
            assert later, f"state {i}: back to an earlier stage {fits} after stage {current}"
            current = later[0]
        seen.add(current)
    assert current == len(stages) - 1, f"the run ended in stage {current} of {len(stages) - 1}"
    # each change acted (a torque only its stage, or a later one, reproduces; the loose limit may
    # never bind: stage 3 is then stage 2's twin)
    assert {0, 1, 2, 4} <= seen, seen
    # the bag's law events: the start and each accepted change, never a refused value
    laws = [e for e in load_bag(bag).events if e["event"] == "law"]
    assert [e["gains"]["kp"] for e in laws] == [list(KP)] + [list(s[0]) for s in stages[1:]]
    assert [e["gains"]["torque_limit"] for e in laws][-1] == LIMIT_TIGHT
