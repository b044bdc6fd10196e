"""exo_ros_common.node_main.run with a Composition (several nodes in one process): one executor
serves every node; on the way out the nodes are closed, then destroyed, in order; the exit code
is the first non-zero of the nodes, in order; a node that fails to build is named, and the nodes
built before it are destroyed; two nodes with their own loops are refused.

Each case runs in a child process (run() installs the stop handlers of a node process)."""

import subprocess
import sys

import pytest

pytestmark = pytest.mark.ros

CHILD = """
import sys
from types import SimpleNamespace

from rclpy.node import Node
from std_msgs.msg import String

from exo_ros_common.node_main import Composition, run

events = []


class Recording(Node):
    NAME = ""

    def __init__(self):
        super().__init__(self.NAME)
        self.ticks = 0
        self.pub = self.create_publisher(String, "/compose_test", 10)
        self.create_timer(0.01, self.tick)

    def tick(self):
        self.ticks += 1

    def close(self):
        events.append(f"close {self.get_name()} after {'some' if self.ticks else 'no'} ticks")

    def destroy_node(self):
        events.append(f"destroy {self.get_name()}")
        return super().destroy_node()


class Lead(Recording):
    NAME = "lead"
    exit_code = 0

    def tick(self):
        super().tick()
        if self.ticks >= 5:
            self.exit_code = 3


class Follower(Recording):
    NAME = "follower"
    exit_code = 4   # not the process's: the lead's comes first


class Looping(Recording):
    NAME = "looping"

    def spin(self, executor):
        executor.spin_once(timeout_sec=0.1)


class OtherLooping(Looping):
    NAME = "other_looping"


class Broken:
    PARAMETERS = SimpleNamespace(node="broken")

    def __init__(self):
        raise ValueError("expected a working node, got none")


cases = {
    "ok": (Composition((Lead, Follower)), lambda nodes: nodes[0].exit_code == 3 and nodes[1].ticks > 0),
    "broken": (Composition((Lead, Broken)), None),
    "two_loops": (Composition((Looping, OtherLooping)), None),
}
factory, done = cases[sys.argv[1]]
code = run(factory, ["child"], done=done)
print(repr(events))
print(f"code {code}")
"""


def _child(case: str) -> tuple[list[str], int, str]:
    p = subprocess.run([sys.executable, "-c", CHILD, case], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    lines = p.stdout.strip().splitlines()
    return eval(lines[-2]), int(lines[-1].split()[1]), p.stderr  # noqa: S307 - our own repr


def test_composed_nodes_share_the_executor_and_end_in_order():
    events, code, err = _child("ok")
    assert events == ["close lead after some ticks", "close follower after some ticks", "destroy lead",
                      "destroy follower"], err
    assert code == 3  # the lead's exit code, although the follower's is 4


def test_a_node_that_fails_to_build_is_named_and_the_built_ones_are_destroyed():
    events, code, err = _child("broken")
    assert code == 1
    assert "broken: cannot start: expected a working node, got none" in err
    assert events == ["close lead after no ticks", "destroy lead"]


def test_two_nodes_with_their_own_loops_are_refused():
    events, code, err = _child("two_loops")
    assert code == 1
    assert "looping+other_looping: cannot start: expected at most one node with its own loop" in err
    assert events == ["close looping after no ticks", "close other_looping after no ticks", "destroy looping",
                      "destroy other_looping"]


def test_flush_waits_for_the_latched_publishers_first():
    """The events (transient local) are flushed before the streams, whose backlog to a recorder
    catching up could take the whole budget (a real-time bag once lacked the plant's finished)."""
    from types import SimpleNamespace

    from rclpy.qos import DurabilityPolicy

    from exo_ros_common.node_main import flush_publishers

    calls = []

    def pub(name, durability):
        return SimpleNamespace(qos_profile=SimpleNamespace(durability=durability),
                               wait_for_all_acked=lambda timeout, name=name: calls.append(name) or True)

    a = SimpleNamespace(publishers=[pub("clock", DurabilityPolicy.VOLATILE), pub("state", DurabilityPolicy.VOLATILE),
                                    pub("events", DurabilityPolicy.TRANSIENT_LOCAL)])
    b = SimpleNamespace(publishers=[pub("commands", DurabilityPolicy.VOLATILE),
                                    pub("law_events", DurabilityPolicy.TRANSIENT_LOCAL)])
    flush_publishers(a, 1.0, b)
    assert calls == ["events", "law_events", "clock", "state", "commands"]


DETACH_CHILD = """
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from exo_ros_common.node_main import detach_from_executor

rclpy.init()
node = Node("detach_test")
qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
pub = node.create_publisher(String, "/detach_test", qos)
got = {"kept": 0, "detached": 0}
node.create_subscription(String, "/detach_test", lambda m: got.__setitem__("kept", got["kept"] + 1), qos)
sub = node.create_subscription(String, "/detach_test", lambda m: got.__setitem__("detached", got["detached"] + 1), qos)
detach_from_executor(node, sub)
try:
    detach_from_executor(node, sub)
except ValueError as exc:
    print("again:", exc)
ex = EventsExecutor()
ex.add_node(node)
# an entity created after the node was added: the executor looks at the node's entities again
node.create_timer(0.005, lambda: pub.publish(String(data="x")))
while got["kept"] < 20:
    ex.spin_once(timeout_sec=1.0)
print("matched", pub.get_subscription_count(), "graph", node.count_subscribers("/detach_test"))
print("got", got["kept"] >= 20, got["detached"])
ex.remove_node(node)
node.destroy_node()
print("destroyed")
rclpy.try_shutdown()
"""


def test_a_detached_subscription_stays_in_the_graph_and_is_never_taken(ros_domain):
    """exo_ros_common.node_main.detach_from_executor: the subscription stays matched and in the
    graph (the composed nodes' direct link keeps the graph as it was) but its messages run no
    callback, even after the executor re-reads the node's entities; it is destroyed with the node."""
    import os

    env = {**os.environ, "ROS_DOMAIN_ID": str(ros_domain)}
    p = subprocess.run([sys.executable, "-c", DETACH_CHILD], capture_output=True, text=True, timeout=120, env=env)
    assert p.returncode == 0, p.stderr
    out = p.stdout
    assert "again: expected a subscription of node detach_test, got one on '/detach_test' that is not" in out, out
    assert "matched 2 graph 2" in out, out
    assert "got True 0" in out, out
    assert "destroyed" in out, out
