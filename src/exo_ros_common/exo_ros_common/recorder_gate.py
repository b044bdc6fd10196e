"""A node's start gate on the recorder's ready (``/recorder/ready``, :mod:`exo_bag.ready`).

Why a node waits for it: a writer that has matched the recorder's reader may still publish into a
reader that has not matched the writer yet (each side of a match is discovered on its own), and
the recorder's readers are volatile, so those first messages would be lost. The recorder says
when its readers have matched; a node with ``wait_for_recorder`` true
(:func:`exo_ros_common.params.wait_for_recorder_spec`) (exo-bringup: the plant
and the gait player) sends its first message only after that, besides its own writer-side gate.
"""

from __future__ import annotations

from rclpy.node import Node
from sensor_msgs.msg import TimeReference

from .interfaces import READY_QOS, RECORDER_READY


class RecorderGate:
    """Whether the recorder's ready has been heard (latched: also when it was sent before this
    node matched the recorder).

    Parameters
    ----------
    node : rclpy.node.Node
    wait : bool
        ``wait_for_recorder``; False: :attr:`missing` is always None and nothing is subscribed.
    """

    def __init__(self, node: Node, wait: bool):
        self.heard = not wait
        if wait:
            node.create_subscription(TimeReference, RECORDER_READY, self._on_ready, READY_QOS)

    def _on_ready(self, _msg: TimeReference) -> None:
        self.heard = True

    @property
    def missing(self) -> str | None:
        """What the gate still waits for (a ``wait_for_topics``-style entry), or None."""
        return None if self.heard else f"the recorder's ready on {RECORDER_READY}"
