"""Starting and stopping real node processes in tests (not a test module).

Each process: ``python -m <module> --ros-args --params-file config/<node>.yaml --params-file
<overrides.yaml>``, its own session (start_new_session) so the whole group can be killed, the
test's isolated environment (loopback discovery, the test's ROS_DOMAIN_ID, a log folder).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import yaml

from exo_dynamics.config import config_path

NODES = {  # key: (module, ROS node name, parameter file)
    "recorder": ("exo_bag.recorder_node", "recorder", "recorder.yaml"),
    "controller": ("exo_control.controller_node", "exo_controller", "controller.yaml"),
    "player": ("exo_gait_player.player_node", "gait_player", "gait_player.yaml"),
    "plant": ("exo_sim.plant_node", "plant_simulator", "plant.yaml"),
}


def ros_env(domain: int, tmp: Path) -> dict:
    env = dict(os.environ)
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(domain),
               ROS_LOG_DIR=str(tmp / "roslog"))
    return env


class Graph:
    """A set of node processes; always stopped (SIGKILL as last resort) by :meth:`close`."""

    def __init__(self, domain: int, tmp: Path):
        self.env = ros_env(domain, tmp)
        self.tmp = tmp
        self.procs: dict[str, subprocess.Popen] = {}

    def start(self, key: str, **params) -> subprocess.Popen:
        module, node, pfile = NODES[key]
        over = self.tmp / f"{key}_params.yaml"
        over.write_text(yaml.safe_dump({node: {"ros__parameters": params}}))
        cmd = [sys.executable, "-m", module, "--ros-args", "--params-file", str(config_path(pfile)),
               "--params-file", str(over)]
        log = open(self.tmp / f"{key}.log", "w")
        p = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=self.env,
                             start_new_session=True)
        log.close()
        self.procs[key] = p
        return p

    def log(self, key: str) -> str:
        return (self.tmp / f"{key}.log").read_text()

    def stop(self, key: str, sig=signal.SIGINT, timeout: float = 5.0) -> tuple[int, float]:
        """Signal a node; return (exit code, seconds it took to exit)."""
        p = self.procs[key]
        t0 = time.monotonic()
        if p.poll() is None:
            p.send_signal(sig)
        try:
            p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
            return -9, time.monotonic() - t0
        return p.returncode, time.monotonic() - t0

    def close(self) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                p.wait()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


@contextlib.contextmanager
def client_node(domain: int, name: str):
    """An rclpy node of the test process on the graph's domain: yields (node, executor)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node(name, context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    try:
        yield node, ex
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
