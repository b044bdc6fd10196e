"""Per-message costs of the control loop's messages: rclpy's message objects and serialisation
against the hand-written CDR codecs (exo_ros_common.wire, wire_buffer, wire_trajectory), ratios
in the same run.

Sections (each a function of the loop, timed on the same inputs, in rounds interleaved so that a
change of the machine's load hits every variant alike):

- the command / state (sensor_msgs/JointState): building the rclpy message and
  ``serialize_message`` against ``JointStateEncoder.encode`` and
  ``BufferedJointStateEncoder.encode``; ``deserialize_message`` and picking the joints by name
  against ``JointStateDecoder.decode`` and ``NameMap.pick_arrays``;
- the controller state (trajectory_msgs/JointTrajectory, six points of six joints, every
  ``state_every_n``-th period): the controller's own two paths, ``Controller._state_msg`` +
  ``serialize_message`` (what ``rt_preallocate: false`` publishes, rclpy serialising it inside
  ``publish``) against ``Controller._state_bytes`` (``JointTrajectoryEncoder``);
- with ``--publish``: ``Publisher.publish`` of the rclpy message against ``publish`` of the
  bytes, on a publisher without subscribers (loopback, a ROS domain of its own), i.e. the
  conversion to C, serialisation and DDS write of each.

Times are medians over ``--rounds`` rounds of ``--calls`` calls each, per call, wall clock
(``time.perf_counter``) and the thread's CPU time (``time.thread_time``); on a loaded machine
the CPU time is the steadier. Usage: ``python bench/bench_step_costs.py [--rounds 15]
[--calls 2000] [--publish]``
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import tempfile
import time
from types import SimpleNamespace

import numpy as np


def _ros_env() -> None:
    from exo_ros_common.domain import allocate_domain

    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ["ROS_DOMAIN_ID"] = str(allocate_domain())
    os.environ["ROS_LOG_DIR"] = tempfile.mkdtemp(prefix="exo_bench_roslog_")


def _timed(fn, calls: int) -> tuple[float, float]:
    """(wall, CPU) seconds per call of ``fn`` over ``calls`` calls."""
    w0, c0 = time.perf_counter(), time.thread_time()
    for _ in range(calls):
        fn()
    return (time.perf_counter() - w0) / calls, (time.thread_time() - c0) / calls


def _run(section: str, variants: dict, rounds: int, calls: int) -> list[str]:
    """Interleaved rounds of every variant; lines of the table (the first variant is the reference)."""
    for fn in variants.values():  # warm: first calls cost more
        for _ in range(50):
            fn()
    wall = {k: [] for k in variants}
    cpu = {k: [] for k in variants}
    for _ in range(rounds):
        for k, fn in variants.items():
            w, c = _timed(fn, calls)
            wall[k].append(w)
            cpu[k].append(c)
    ref = next(iter(variants))
    rc = statistics.median(cpu[ref])
    lines = [f"\n{section}", f"  {'variant':58s} {'wall us':>9s} {'CPU us':>9s} {'ref/this (CPU)':>15s}"]
    for k in variants:
        w, c = statistics.median(wall[k]), statistics.median(cpu[k])
        lines.append(f"  {k:58s} {w * 1e6:9.2f} {c * 1e6:9.2f} {rc / c:15.1f}x")
    return lines


def joint_state_variants(rng) -> tuple[dict, dict]:
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState

    from exo_dynamics.joints import COORDINATE_NAMES, JOINT_NAMES
    from exo_ros_common.messages import NameMap, joint_state
    from exo_ros_common.wire import JointStateDecoder, JointStateEncoder
    from exo_ros_common.wire_buffer import BufferedJointStateEncoder

    q, qd, tau = rng.normal(size=9), rng.normal(size=9), rng.normal(size=9)
    stamp = 1_734_000_000_123_456_789
    enc, benc = JointStateEncoder(COORDINATE_NAMES), BufferedJointStateEncoder(COORDINATE_NAMES)
    encode = {
        "rclpy: JointState(...) + serialize_message": lambda: serialize_message(
            joint_state(stamp, COORDINATE_NAMES, q, qd, tau)),
        "JointStateEncoder.encode": lambda: enc.encode(stamp, q, qd, tau),
        "BufferedJointStateEncoder.encode": lambda: benc.encode(stamp, q, qd, tau),
    }
    data = serialize_message(joint_state(stamp, COORDINATE_NAMES, q, qd, tau))
    names, dec = NameMap(JOINT_NAMES), JointStateDecoder()

    def rclpy_decode():
        m = deserialize_message(data, JointState)
        return names.pick_arrays(tuple(m.name), np.asarray(m.position), np.asarray(m.velocity))

    def hand_decode():
        v = dec.decode(data)
        return names.pick_arrays(v.names, v.position, v.velocity)

    decode = {"rclpy: deserialize_message + pick the joints by name": rclpy_decode,
              "JointStateDecoder.decode + pick the joints by name": hand_decode}
    return encode, decode


def controller_state_variants(rng):
    """The controller's two paths on one state, and (for --publish) the message and the bytes."""
    from rclpy.serialization import serialize_message

    from exo_control.controller_node import Controller
    from exo_dynamics.joints import JOINT_NAMES
    from exo_ros_common.messages import time_msg
    from exo_ros_common.wire_trajectory import JointTrajectoryEncoder, controller_state_layout

    joints = list(JOINT_NAMES)
    order = [JOINT_NAMES.index(j) for j in joints]
    ctrl = SimpleNamespace(order=order, joints=joints,
                           state_encoder=JointTrajectoryEncoder(joints, controller_state_layout(6), index=order))
    ns, t = 1_734_000_000_123_456_789, 12.345
    desired = (rng.normal(size=6), rng.normal(size=6), rng.normal(size=6))
    qa, qda, tau, ff, fb = (rng.normal(size=6) for _ in range(5))
    msg = lambda: Controller._state_msg(ctrl, time_msg(ns), t, desired, qa, qda, tau, (ff, fb))  # noqa: E731
    raw = lambda: Controller._state_bytes(ctrl, ns, t, desired, qa, qda, tau, (ff, fb))  # noqa: E731
    variants = {"rclpy: Controller._state_msg + serialize_message": lambda: serialize_message(msg()),
                "rclpy: Controller._state_msg alone (no serialising)": msg,
                "Controller._state_bytes (JointTrajectoryEncoder)": raw}
    return variants, msg, raw


def publish_variants(msg, raw):
    import rclpy
    from trajectory_msgs.msg import JointTrajectory

    from exo_ros_common.interfaces import STREAM_QOS

    rclpy.init()
    node = rclpy.create_node("exo_bench_step_costs")
    pub = node.create_publisher(JointTrajectory, "/exo_bench/controller_state", STREAM_QOS)

    def close():
        node.destroy_node()
        rclpy.shutdown()

    return {"rclpy: publish(Controller._state_msg(...))": lambda: pub.publish(msg()),
            "publish(Controller._state_bytes(...))": lambda: pub.publish(raw())}, close


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=15, help="interleaved rounds per section")
    ap.add_argument("--calls", type=int, default=2000, help="calls per variant and round")
    ap.add_argument("--publish", action="store_true",
                    help="also time Publisher.publish of the controller state's message against its bytes")
    args = ap.parse_args(argv)
    if args.rounds < 1 or args.calls < 1:
        ap.error(f"--rounds, --calls: expected integers >= 1, got {args.rounds}, {args.calls}")
    _ros_env()
    from importlib.metadata import PackageNotFoundError, version

    try:
        rclpy_version = version("rclpy")
    except PackageNotFoundError:
        rclpy_version = "?"
    load = os.getloadavg()
    print(f"per-message costs, {args.rounds} rounds x {args.calls} calls; {platform.node()} "
          f"{os.cpu_count()} CPUs, load average {load[0]:.1f}; Python {sys.version.split()[0]}, numpy "
          f"{np.__version__}, rclpy {rclpy_version}")
    rng = np.random.default_rng(0)
    encode, decode = joint_state_variants(rng)
    out = _run("JointState (9 joints: position, velocity, effort), encode", encode, args.rounds, args.calls)
    out += _run("JointState (9 joints), decode and pick the 6 joints", decode, args.rounds, args.calls)
    cs, msg, raw = controller_state_variants(rng)
    out += _run("controller state (JointTrajectory: 6 points x 6 joints)", cs, args.rounds, args.calls)
    if args.publish:
        pv, close = publish_variants(msg, raw)
        try:
            out += _run("controller state, Publisher.publish (no subscriber)", pv, args.rounds, args.calls)
        finally:
            close()
    print("\n".join(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
