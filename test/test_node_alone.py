"""Each node usable alone, as ``ros2 run`` users do (issue #19 item 6): the README's two plain-rclpy
examples, extracted from the README itself (so the README cannot drift from what is tested), run
against the plant and the controller started with their config files' defaults and nothing
else but what the README's command line gives.

- "Drive the plant with your own controller": ``exo-plant --ros-args -p duration_s:=0.5`` and the
  README's controller: the plant starts (no gait player, no recorder), every state is answered,
  no safe torque, exit 0.
- "Drive the controller with your own state source": ``exo-controller --ros-args -p
  controller:=pd`` and the README's state source: PD's answer to a state 0.01 rad past the
  desired pose at rest is ``-kp * 0.01`` (a known answer)."""

import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from exo_sim.stepping import EndReason

from graph_harness import DEADLINE_S, client_node, node_command, ros_env

pytestmark = pytest.mark.ros
README = Path(__file__).resolve().parents[1] / "README.md"


def example(name: str) -> str:
    """The python block after ``<!-- example: NAME -->`` in the README."""
    m = re.search(rf"<!-- example: {re.escape(name)} -->\s*```python\n(.*?)```", README.read_text(), re.S)
    assert m, f"README.md: no example {name}"
    return m.group(1)


def _start(cmd, env, log):
    return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)


def _stop(p, sig=signal.SIGINT):
    if p.poll() is None:
        p.send_signal(sig)
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            import os

            os.killpg(p.pid, signal.SIGKILL)
            p.wait()


def test_readme_controller_drives_the_lone_plant(tmp_path, ros_domain):
    from std_msgs.msg import String

    from exo_ros_common.interfaces import EVENTS, EVENTS_QOS

    env = ros_env(ros_domain, tmp_path)
    script = tmp_path / "my_controller.py"
    script.write_text(example("my_controller.py"))
    events = []
    with open(tmp_path / "plant.log", "w") as plant_log, open(tmp_path / "ctrl.log", "w") as ctrl_log, \
            client_node(ros_domain, "test_watch") as (node, ex):
        node.create_subscription(String, EVENTS, lambda m: events.append(json.loads(m.data)), EVENTS_QOS)
        ctrl = _start([sys.executable, str(script)], env, ctrl_log)
        # the plant's defaults, and this test's watcher matched before it starts (it must hear the events)
        plant = _start(node_command("plant") + ["-p", "duration_s:=2.0", "-p",
                                                 'wait_for_topics:=["/joint_states=1", "/exo_sim/events=1"]'],
                       env, plant_log)
        try:
            t0 = time.monotonic()
            while plant.poll() is None:
                assert time.monotonic() - t0 < DEADLINE_S, "the plant did not finish"
                ex.spin_once(timeout_sec=0.05)
            code = plant.returncode
            t1 = time.monotonic()
            while not any(e.get("event") == "finished" for e in events) and time.monotonic() - t1 < 10:
                ex.spin_once(timeout_sec=0.05)
        finally:
            _stop(plant)
            _stop(ctrl, signal.SIGTERM)  # what launch and systemd send
    log = (tmp_path / "plant.log").read_text()
    assert code == 0, log
    ctrl_out = (tmp_path / "ctrl.log").read_text()
    assert ctrl.returncode == 0 and "Traceback" not in ctrl_out, ctrl_out  # a clean stop
    fin = [e for e in events if e.get("event") == "finished"][-1]
    assert fin["reason"] == EndReason.DONE.value and fin["steps"] == 2000, fin
    assert fin["safe_steps"] == 0 and fin["command_timeouts"] == 0 and fin["stale_commands"] == 0, fin
    started = [e for e in events if e.get("event") == "started"][-1]
    assert started["epoch_ns"] == 0                     # its own reference from time 0: no stream


def test_readme_state_source_drives_the_lone_controller(tmp_path, ros_domain):
    env = ros_env(ros_domain, tmp_path)
    script = tmp_path / "my_state_source.py"
    script.write_text(example("my_state_source.py"))
    with open(tmp_path / "ctrl.log", "w") as ctrl_log:
        ctrl = _start(node_command("controller") + ["-p", "controller:=pd"], env, ctrl_log)
        try:
            out = subprocess.run([sys.executable, str(script)], env=env, capture_output=True, text=True,
                                 timeout=DEADLINE_S)
        finally:
            _stop(ctrl)
    assert out.returncode == 0, out.stderr + (tmp_path / "ctrl.log").read_text()
    torque = json.loads(out.stdout.strip().splitlines()[-1])
    joints = ["l_hip", "l_knee", "l_ankle", "r_hip", "r_knee", "r_ankle"]
    kp = np.array([400.0, 300.0, 200.0, 400.0, 300.0, 200.0])  # config/controller.yaml
    np.testing.assert_allclose([torque[j] for j in joints], -kp * 0.01, rtol=0, atol=1e-9)
