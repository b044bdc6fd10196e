"""Taking recorded messages in batches, with their publication sequence numbers.

Why not an executor callback: the recorder must (1) keep up with several thousand messages per
second on a busy 2-core machine and (2) count what it lost, which needs each message's
publication sequence number. ``EventsExecutor`` is the cheapest executor but cannot pass the
message info (a two-argument callback fails with ``SystemError``); ``SingleThreadedExecutor``
with the info costs several times more per message; this module costs less than either (the
CPU time per message of the three, measured, is in docs/step_costs.md): one wait set over the
recorded subscriptions, then every ready subscription drained with ``take_message`` until empty.

The subscriptions are rcl subscriptions of the recorder's own node (they show in the graph like
any other) but are not registered with the node's executor, which keeps serving the node's
timers, parameters and publishers. This is the one module that uses rclpy's implementation
layer (``rclpy.impl.implementation_singleton``, the same calls rclpy's executors make).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.type_support import check_is_valid_msg_type


@dataclass
class SequenceTracker:
    """Messages lost on one topic, from the publishers' sequence numbers (1, 2, 3, ... per
    publisher). Several publishers interleave their sequences; each message extends the
    sequence it continues (the one whose last number is the largest below it) and a jump over
    numbers counts them as lost. A sequence that starts above 1 (a publisher that was already
    publishing when the recording began) counts its earlier messages as lost too."""

    lasts: list = field(default_factory=list)
    received: int = 0
    lost: int = 0
    unordered: int = 0

    def add(self, seq: int | None) -> None:
        self.received += 1
        if seq is None or seq <= 0:
            return
        best = -1
        for i, last in enumerate(self.lasts):
            if last < seq and (best < 0 or last > self.lasts[best]):
                best = i
        if best < 0:  # below every open sequence: a new publisher (or a repeat)
            if any(last == seq for last in self.lasts):
                self.unordered += 1
            self.lasts.append(seq)
            self.lost += seq - 1
            return
        self.lost += seq - self.lasts[best] - 1
        self.lasts[best] = seq


class BatchTaker:
    """Raw subscriptions of ``node``, taken in batches by :meth:`take`.

    Parameters
    ----------
    node : rclpy.node.Node
        The owner (its handle); the subscriptions are not in its executor.
    """

    def __init__(self, node: Node):
        self.node = node
        self._subs: list = []          # rcl subscription handles
        self._types: list = []
        self.trackers: list[SequenceTracker] = []
        self.topics: list[str] = []

    def subscribe(self, topic: str, msg_type, qos: QoSProfile) -> int:
        """Add a raw subscription; returns its index (the ``index`` of :meth:`take`'s items)."""
        check_is_valid_msg_type(msg_type)  # imports the type support, as create_subscription does
        with self.node.handle:
            handle = _rclpy.Subscription(self.node.handle, msg_type, topic, qos.get_c_qos_profile())
        self._subs.append(handle)
        self._types.append(msg_type)
        self.trackers.append(SequenceTracker())
        self.topics.append(topic)
        return len(self._subs) - 1

    def take(self, timeout_s: float):
        """Wait up to ``timeout_s`` for messages, then take everything ready.

        Returns
        -------
        list of (index, bytes, received_ns)
            In the order taken (per subscription, the order of arrival); ``received_ns`` is the
            middleware's reception time (ns, system clock).
        """
        if not self._subs:
            return []
        out = []
        ctx = self.node.context
        with contextlib.ExitStack() as stack:
            for h in self._subs:
                stack.enter_context(h)
            stack.enter_context(ctx.handle)
            ws = _rclpy.WaitSet(len(self._subs), 0, 0, 0, 0, 0, ctx.handle)
            ws.clear_entities()
            for h in self._subs:
                ws.add_subscription(h)
            ws.wait(max(0, int(timeout_s * 1e9)))
            ready = ws.get_ready_entities("subscription")
            for i, h in enumerate(self._subs):
                if h.pointer not in ready:
                    continue
                while True:
                    got = h.take_message(self._types[i], True)
                    if got is None:
                        break
                    data, info = got
                    self.trackers[i].add(info.get("publication_sequence_number"))
                    out.append((i, data, int(info.get("received_timestamp") or 0)))
        return out

    def losses(self) -> dict[str, dict[str, int]]:
        """Per topic: ``received`` and ``lost`` (from sequence numbers)."""
        return {t: {"received": tr.received, "lost": tr.lost} for t, tr in zip(self.topics, self.trackers)}

    def publisher_counts(self) -> list[int]:
        """Per subscription, in order: the publishers its reader has matched (the reader's side of
        each match, :mod:`exo_bag.ready`)."""
        return [h.get_publisher_count() for h in self._subs]

    def destroy(self) -> None:
        for h in self._subs:
            h.destroy_when_not_in_use()
        self._subs.clear()
