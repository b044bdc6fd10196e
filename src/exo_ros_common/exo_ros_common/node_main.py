"""The main loop of every node, and parameter declaration from the node's table.

Spin pattern (shared/spec/ROS2_ON_THIS_MACHINE.md): ``while rclpy.ok():
executor.spin_once(timeout_sec=0.1)`` inside ``try / finally: rclpy.try_shutdown()``. Stop
signals are a flag (:mod:`exo_ros_common.stop`, installed by the entry point before any heavy
import): rclpy's own handlers would shut the context down from inside the signal, possibly while
the EventsExecutor is in ``spin_once`` (that hung a controller in about 1 of 20 stops here). The
loop sees the flag within 0.1 s and winds down from the main thread: the node's ``close()`` (a
recorder finishes its bag), then every publisher waits (bounded) until what it published has
been acknowledged by its reliable subscribers, so that nothing published before the stop is lost
when the process exits; exit code 0.

A node may give ``spin(executor)`` (one iteration of its own loop, for example a recorder taking
messages in batches) and ``close()``. A start-up failure is one line on stderr (``<node>: cannot
start: <reason>``) and exit code 2 for a rejected parameter, 1 otherwise; an exception escaping a
callback is reported and the node goes on.

Several nodes in one process (manual composition, the rclpy equivalent of a component
container): ``run(Composition((PlantSimulator, Controller)))`` builds the nodes in that order on
one context and one executor, with their own names, parameter sections, topics and QoS. The
first node leads: on the way out the nodes are closed in order, then all their publishers are
flushed within the one budget, then each is removed from the executor and destroyed, in order;
the exit code is the first non-zero ``exit_code`` of the nodes, in order (the lead's first).

An OS error escaping the loop (a recorder on a full disk: ``ENOSPC``) ends the node: one line
naming the OS's reason and the file, then the same way out, exit code 1; so does one raised by a
node's ``close()`` (the others still close, flush and go). The entry point's boundary
(:mod:`exo_ros_common.entry`) answers whatever still escapes.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from dataclasses import dataclass
from typing import Any, Callable, Sequence, Union

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy
from rclpy.signals import SignalHandlerOptions

from exo_dynamics.errors import ExoError

from . import stop
from .params import NodeParameters

#: Longest time a stopping node waits for its publishers' messages to be acknowledged, s.
FLUSH_TIMEOUT_S = 1.0
#: After a stop signal, the flush ends at most this long after it, s (the rest of the stop, the
#: node's and the DDS participant's destruction, takes a few hundred ms on a loaded machine).
STOP_FLUSH_BUDGET_S = 0.8
#: The stack's Fast DDS profile (50 ms heartbeats: acknowledgements in tens of ms, not seconds).
FASTDDS_PROFILE = Path(__file__).resolve().with_name("fastdds_profile.xml")


def use_stack_dds_profile() -> None:
    """Point Fast DDS at the stack's profile, unless the environment names one already."""
    if not (os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE") or os.environ.get("FASTDDS_DEFAULT_PROFILES_FILE")):
        os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(FASTDDS_PROFILE)


def declare_all(node: Node, table: NodeParameters) -> dict[str, Any]:
    """Declare every parameter of ``table`` on ``node`` (descriptions, read-only flags) with its
    check, for start-up values and run-time changes alike; return ``{name: value}``.

    The check runs in a set-parameters callback registered before the declarations, so an
    invalid start-up value is rejected too (``InvalidParameterValueException`` with the reason).
    """
    specs = {s.name: s for s in table.specs}

    def callback(params) -> SetParametersResult:
        for p in params:
            spec = specs.get(p.name)
            if spec is not None:
                reason = spec.validate(p.value)
                if reason:
                    return SetParametersResult(successful=False, reason=f"{p.name}: {reason}")
        return SetParametersResult(successful=True)

    def coerce(params):
        # rclpy refuses a type other than the declared one before any check of ours sees it; a
        # whole-number value for a double (array) parameter is the same number, so it becomes
        # that double: ``ros2 param set /exo_controller kp "[500, 300, 200, 400, 300, 200]"``
        # (YAML integers) sets the gains instead of failing on the type
        out = []
        for p in params:
            spec = specs.get(p.name)
            out.append(_as_declared_double(p, spec.default) if spec is not None and not spec.dynamic_typing else p)
        return out

    node.add_pre_set_parameters_callback(coerce)
    node.add_on_set_parameters_callback(callback)
    values = {}
    for s in table.specs:
        descriptor = ParameterDescriptor(description=s.description, read_only=s.read_only,
                                         dynamic_typing=s.dynamic_typing)
        node.declare_parameter(s.name, s.default, descriptor)
        values[s.name] = node.get_parameter(s.name).value
    return values


def _as_declared_double(param, default):
    """``param`` as a double (array) if the declaration is one and its value is a whole number
    (array of them), else unchanged."""
    from rclpy.parameter import Parameter

    t = param.type_
    if isinstance(default, float) and t == Parameter.Type.INTEGER:
        return Parameter(param.name, Parameter.Type.DOUBLE, float(param.value))
    if (isinstance(default, list) and default and all(isinstance(x, float) for x in default)
            and t == Parameter.Type.INTEGER_ARRAY):
        return Parameter(param.name, Parameter.Type.DOUBLE_ARRAY, [float(x) for x in param.value])
    return param


def make_executor(kind: str = "events"):
    """``events`` (rclpy.experimental.EventsExecutor: half the latency and CPU) or ``single``."""
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    return SingleThreadedExecutor()


def flush_publishers(node: Node, timeout_s: float = FLUSH_TIMEOUT_S, *more: Node) -> None:
    """Wait until every publisher's messages are acknowledged by its reliable subscribers (all
    publishers together at most ``timeout_s``; after a stop signal, at most until
    :data:`STOP_FLUSH_BUDGET_S` after it, so that the whole stop fits its 2 s on a loaded machine).

    ``more`` nodes (a composed process) are flushed after ``node``, within the same deadline.
    The latched (transient-local) publishers go first: the events, few and what a bag must hold
    (the plant's ``finished``), are not kept waiting behind a stream's backlog to a recorder that
    is catching up, which can take the whole budget.
    """
    deadline = time.monotonic() + timeout_s
    since = stop.since_signal()
    if since is not None:
        deadline = min(deadline, time.monotonic() + max(0.0, STOP_FLUSH_BUDGET_S - since))
    pubs = [p for n in (node, *more) for p in list(n.publishers)]
    latched = [p for p in pubs if _latched(p)]
    for pub in latched + [p for p in pubs if p not in latched]:
        left = deadline - time.monotonic()
        if left <= 0:
            return
        try:
            pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))
        except Exception:  # noqa: BLE001 - best effort on the way out (a destroyed publisher)
            pass


def _latched(pub) -> bool:
    try:
        return pub.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
    except Exception:  # noqa: BLE001 - a destroyed publisher: no order to keep
        return False


NodeFactory = Callable[[], Node]


def detach_from_executor(node: Node, subscription) -> None:
    """Keep ``subscription`` in the graph and matched to its publishers, but out of every executor
    that ``node`` is added to from now on: its messages are never taken, so they wake no executor
    and run no Python (DDS keeps the newest ones in the reader's history, as its QoS says).

    For a subscription whose messages come another way (a composed node's direct link,
    :mod:`exo_bringup.direct`): the graph still shows it, with its node, topic and QoS, and a
    publisher still counts it as matched (``get_subscription_count``), so what other nodes and
    tools observe is unchanged. Call it before the node is added to an executor (an executor takes
    a node's subscriptions when the node is added). The subscription is destroyed with the node.
    """
    subs = node._subscriptions  # rclpy keeps a node's subscriptions in this list; executors read it
    if subscription not in subs:
        raise ValueError(f"expected a subscription of node {node.get_name()}, got one on "
                         f"{getattr(subscription, 'topic_name', subscription)!r} that is not")
    subs.remove(subscription)
    destroy = node.destroy_node

    def destroy_node():  # back into the node's list, so that rclpy destroys it with the others
        if subscription not in node._subscriptions:
            node._subscriptions.append(subscription)
        return destroy()

    node.destroy_node = destroy_node


@dataclass(frozen=True)
class Composition:
    """Several nodes in one process on one executor (manual composition).

    Attributes
    ----------
    factories : tuple of callables
        Each builds one node (a node class, typically), in this order; the first is the lead (its
        end ends the process, its exit code comes first). On the way out the nodes are closed,
        flushed, removed and destroyed in this order.
    after_build : callable, optional
        Called with the tuple of built nodes before they spin.
    """

    factories: tuple[NodeFactory, ...]
    #: Called with the built nodes (in order) before they spin (for example to link them directly).
    after_build: Callable[[tuple], Any] | None = None

    def __post_init__(self) -> None:
        if not self.factories:
            raise ValueError("expected at least one node factory in a Composition, got none")


def _name(node, factory=None) -> str:
    """The node's name, or its table's (the node may have failed before it had one)."""
    if node is not None:
        return node.get_name()
    return getattr(getattr(factory, "PARAMETERS", None), "node", "node")


def _names(nodes: list) -> str:
    """The process's node names for a message (one node: its name)."""
    return "+".join(n.get_name() for n in nodes)


def _executor_kind(nodes: list, default: str) -> str:
    """The executor the nodes ask for (``executor_kind``; EXO_EXECUTOR overrides); nodes of one
    process must agree."""
    env = os.environ.get("EXO_EXECUTOR")
    if env:
        return env
    kinds = {n.get_name(): n.executor_kind for n in nodes if getattr(n, "executor_kind", None)}
    if len(set(kinds.values())) > 1:
        raise ValueError(f"expected one executor for the nodes of one process, got {kinds}")
    return next(iter(kinds.values()), default)


def _loop(nodes: list):
    """One iteration of the process's loop: the node's own ``spin(executor)`` (at most one node of
    a process may have one), else one event."""
    own = [n for n in nodes if getattr(n, "spin", None) is not None]
    if len(own) > 1:
        raise ValueError(f"expected at most one node with its own loop in a process, got {_names(own)}")
    return own[0].spin if own else (lambda e: e.spin_once(timeout_sec=0.1))


def run(node_factory: Union[NodeFactory, Composition], args: list[str] | None = None, executor: str = "events",
        done: Callable[[Any], bool] | None = None) -> int:
    """Init rclpy, build the node (or a :class:`Composition`'s nodes), spin until a stop signal or
    ``done``; return the exit code.

    ``done`` gets the node (a Composition: the tuple of its nodes). The exit code is the node's
    ``exit_code`` attribute (0 if it has none; a Composition: the first non-zero one, in order)
    after a normal end or a stop signal; 2 if a parameter was rejected at start-up; 1 for any other
    start-up failure.
    """
    composed = isinstance(node_factory, Composition)
    factories: Sequence[NodeFactory] = node_factory.factories if composed else (node_factory,)
    stop.install()  # the entry point did already; harmless again (in-process use)
    argv = list(args if args is not None else sys.argv)
    user = argv[1:argv.index("--ros-args")] if "--ros-args" in argv else argv[1:]
    if "-h" in user or "--help" in user:
        docs = [sys.modules.get(getattr(f, "__module__", ""), None) for f in factories]
        print("\n".join(m.__doc__ for m in docs if m is not None and m.__doc__) +
              "\nUsage: <executable> [--ros-args --params-file FILE -p name:=value ...]")
        return 0
    if stop.requested():
        return 0
    use_stack_dds_profile()
    stop.resources_acquired()
    if stop.requested():
        return 0
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    nodes: list[Node] = []
    building: NodeFactory | None = factories[0]
    ex = None
    code = 0

    def who() -> str:
        return _name(None, building) if building is not None or not nodes else _names(nodes)

    def exit_code() -> int:
        return next((c for c in (getattr(n, "exit_code", 0) for n in nodes) if c), 0)

    failed = 0
    try:
        for building in factories:
            nodes.append(building())
        building = None  # every node is built: a later failure names them
        if composed and node_factory.after_build is not None:
            node_factory.after_build(tuple(nodes))
        built = tuple(nodes) if composed else nodes[0]
        ex = make_executor(_executor_kind(nodes, executor))
        for node in nodes:
            ex.add_node(node)
        spin = _loop(nodes)
        errors = 0
        while rclpy.ok() and not stop.requested():
            try:
                spin(ex)
            except ExternalShutdownException:
                break
            except OSError as exc:  # a full disk, a lost permission: the node cannot go on
                from exo_dynamics.boundary import describe_os_error

                print(f"{_names(nodes)}: error: {describe_os_error(exc)}; stopping", file=sys.stderr, flush=True)
                failed = 1
                break
            except Exception as exc:  # noqa: BLE001 - one bad callback must not kill the node
                errors += 1
                if errors <= 5 or errors % 1000 == 0:
                    import traceback

                    print(f"{_names(nodes)}: error in a callback ({errors} so far), going on: "
                          f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=3)}",
                          file=sys.stderr, flush=True)
            if done is not None and done(built):
                break
        code = failed or exit_code()
    except ExternalShutdownException:
        code = exit_code()
    except ParameterException as exc:
        print(f"{who()}: cannot start: invalid parameter: {exc}".replace("\n", " "),
              file=sys.stderr, flush=True)
        code = 2
    except (ExoError, OSError, ValueError) as exc:
        print(f"{who()}: cannot start: {exc}".replace("\n", " "), file=sys.stderr, flush=True)
        code = 1
    except Exception as exc:  # noqa: BLE001 - an unexpected failure: the whole story
        import traceback

        traceback.print_exc()
        print(f"{who()}: fatal: {exc}", file=sys.stderr, flush=True)
        code = 1
    finally:
        for node in nodes:
            close = getattr(node, "close", None)
            if close is not None:
                try:
                    close()
                except Exception as exc:  # noqa: BLE001 - one line; the others still close and go
                    from exo_dynamics.boundary import describe_os_error, one_line

                    what = describe_os_error(exc) if isinstance(exc, OSError) else f"{type(exc).__name__}: {one_line(exc)}"
                    print(f"{node.get_name()}: error while closing: {what}", file=sys.stderr, flush=True)
                    code = code or 1
        if nodes and rclpy.ok():
            flush_publishers(nodes[0], FLUSH_TIMEOUT_S, *nodes[1:])
        for node in nodes:
            if ex is not None:  # detach before destroying (a node still in an executor can block
                try:            # its destruction in native code)
                    ex.remove_node(node)
                except Exception:  # noqa: BLE001 - the node goes anyway
                    pass
            node.destroy_node()
        rclpy.try_shutdown()
    return code
