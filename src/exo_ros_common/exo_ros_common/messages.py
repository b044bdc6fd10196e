"""Message <-> array conversion. SI units throughout (rad, rad/s, N m, s)."""

from __future__ import annotations

from typing import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from sensor_msgs.msg import JointState

from exo_dynamics.errors import ExoError
from exo_dynamics.finite import all_finite


class MessageError(ExoError, ValueError):
    """A received message does not have the expected content (the node logs it and goes on)."""


def time_msg(ns: int) -> Time:
    """builtin_interfaces/Time from integer nanoseconds."""
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def stamp_ns(stamp) -> int:
    """Integer nanoseconds of a builtin_interfaces/Time."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def joint_state(ns: int, names: Sequence[str], position=(), velocity=(), effort=(),
                frame_id: str = "") -> JointState:
    msg = JointState()
    msg.header.stamp = time_msg(ns)
    msg.header.frame_id = frame_id
    msg.name = list(names)
    msg.position = [float(x) for x in position]
    msg.velocity = [float(x) for x in velocity]
    msg.effort = [float(x) for x in effort]
    return msg


class NameMap:
    """Picks the wanted joints out of JointState messages by name, whatever their order.

    The index lists are cached for the last name list seen (a stream normally keeps one).
    """

    def __init__(self, wanted: Sequence[str]):
        self.wanted = tuple(wanted)
        self._names: tuple | None = None
        self._index: np.ndarray | None = None

    def index(self, names: Sequence[str]) -> np.ndarray:
        if names is self._names:  # the decoder hands the same tuple for the same name list
            return self._index
        names = tuple(names)
        if names != self._names:
            missing = [w for w in self.wanted if w not in names]
            if missing:
                raise MessageError(f"JointState: expected joints {list(self.wanted)}, missing {missing} "
                                   f"(got names {list(names)})")
            self._names, self._index = names, np.array([names.index(w) for w in self.wanted])
        return self._index

    def pick(self, msg: JointState, need_velocity: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(position, velocity) of the wanted joints; raises MessageError on a malformed message."""
        return self.pick_arrays(msg.name, msg.position, msg.velocity, need_velocity)

    def pick_arrays(self, names, position, velocity, need_velocity: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`pick` on a message's fields (e.g. an :class:`exo_ros_common.wire.JointStateView`)."""
        idx = self.index(names)
        n = len(names)
        if len(position) != n or (need_velocity and len(velocity) != n):
            raise MessageError(f"JointState: expected {n} positions and velocities for {n} names, got "
                               f"{len(position)} and {len(velocity)}")
        q = np.asarray(position, dtype=float)[idx]
        v = np.asarray(velocity, dtype=float)[idx] if need_velocity else np.zeros(len(idx))
        if not all_finite(q, v):
            raise MessageError(f"JointState: expected finite positions and velocities, got {q} {v}")
        return q, v
