"""trajectory_msgs/JointTrajectory on the wire, packed into a buffer laid out once (the
controller's controller-state message, issue #20: allocate before the loop).

Why by hand: the controller publishes a controller state (six points of six joints) every
``state_every_n``-th period and on its first answer; building the rclpy message from ``tolist()``
lists and letting rclpy serialise it costs about ten times this encoding
(``bench/bench_step_costs.py`` measures both in the same run; numbers in docs/step_costs.md), and
in the composed real-time process it made those periods late (issue #20). The message's shape (joint names, frame_id, which arrays of
which point are filled and with how many values) is the same for every message of the stream,
so it is laid out once into a ``bytearray``, counts, strings and padding in place; an encode then
writes only the stamp, the points' ``time_from_start`` and the numbers into it, through numpy
views of the buffer (one gather from the arrays given, one scatter into their slots), and copies
it out once into the ``bytes`` that ``Publisher.publish`` takes.

Layout after the 4-byte encapsulation header (plain little-endian CDR, XCDR1, as rclpy / Fast DDS
write it; offsets relative to the end of the header, each primitive aligned to its size):
std_msgs/Header {builtin_interfaces/Time stamp {int32 sec, uint32 nanosec}, string frame_id},
string[] joint_names, JointTrajectoryPoint[] points, each point {float64[] positions,
velocities, accelerations, effort; builtin_interfaces/Duration time_from_start {int32 sec,
uint32 nanosec}}. A string is a uint32 length counting a terminating NUL, then the bytes; a
sequence a uint32 count, then the elements; a non-empty float64 sequence pads to 8 after its
count, an empty one adds no padding; a struct adds no alignment of its own. So every float64 sits
at a multiple of 8 and every int32 / uint32 at a multiple of 4 from the header's end, which is
what lets one float64 view and one int32 / uint32 view of the buffer reach every number.

Padding bytes are zeros here; rclpy leaves them (and a few bytes past the message's end: its
buffer is the estimated size) as they were in memory. Tested against rclpy's serialisation both
ways and byte for byte against rosbags' CDR serialiser (``test/test_wire_trajectory.py``).
"""

from __future__ import annotations

import struct
from typing import NamedTuple, Sequence

import numpy as np

from .topics import ControllerStatePoint
from .wire import _LE_HEADER, WireError, _pad, _string

_STAMP = struct.Struct("<iI")
#: The fields of a JointTrajectoryPoint's arrays, in their wire order.
POINT_FIELDS = ("positions", "velocities", "accelerations", "effort")


class PointLayout(NamedTuple):
    """How many float64 each array of one JointTrajectoryPoint holds (0: empty)."""

    positions: int = 0
    velocities: int = 0
    accelerations: int = 0
    effort: int = 0


def controller_state_layout(n: int) -> tuple[PointLayout, ...]:
    """The controller state's six points for ``n`` joints (:mod:`exo_ros_common.interfaces`, in
    :class:`exo_ros_common.topics.ControllerStatePoint` order): reference (positions, velocities,
    accelerations), feedback and error (positions, velocities), output and its feed-forward and
    feedback parts (effort)."""
    full = {ControllerStatePoint.REFERENCE: PointLayout(n, n, n),
            ControllerStatePoint.FEEDBACK: PointLayout(n, n),
            ControllerStatePoint.ERROR: PointLayout(n, n),
            ControllerStatePoint.OUTPUT: PointLayout(effort=n),
            ControllerStatePoint.OUTPUT_FEEDFORWARD: PointLayout(effort=n),
            ControllerStatePoint.OUTPUT_FEEDBACK: PointLayout(effort=n)}
    return tuple(full[p] for p in ControllerStatePoint)


class JointTrajectoryEncoder:
    """Serialized JointTrajectories of one fixed shape.

    Parameters
    ----------
    joint_names : sequence of str
    points : sequence of PointLayout
        Each point's array lengths (its ``positions``, ``velocities``, ``accelerations``,
        ``effort``), fixed for every message.
    frame_id : str
        ``header.frame_id``.
    index : sequence of int, optional
        If given, every array handed to :meth:`encode` is read at these positions (for example
        the joints of a command in the model's joint order): every non-empty array of ``points``
        must then have ``len(index)`` values, and the arrays given ``source_size`` values.
    source_size : int, optional
        The length of the arrays given with ``index`` (default: ``len(index)``).

    Attributes
    ----------
    fields : tuple of (int, str)
        The non-empty arrays in the order :meth:`encode` takes their values: (point, field name).
    padding : ndarray (P,) of int
        The positions in the bytes of :meth:`encode` that are alignment padding (zeros).
    """

    def __init__(self, joint_names: Sequence[str], points: Sequence[PointLayout], frame_id: str = "",
                 index: Sequence[int] | None = None, source_size: int | None = None):
        self.joint_names = tuple(joint_names)
        self.points = tuple(PointLayout(*p) for p in points)
        self.frame_id = frame_id
        for i, p in enumerate(self.points):
            if any(isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0 for k in p):
                raise WireError(f"JointTrajectoryEncoder: points[{i}]: expected non-negative integer counts, "
                                f"got {tuple(p)}")
        body = bytearray()
        padding: list[int] = []

        def align(size: int) -> None:
            p = _pad(len(body), size)
            padding.extend(range(4 + len(body), 4 + len(body) + p))
            body.extend(bytes(p))

        body += bytes(8)  # the stamp, written by encode
        for s in [frame_id, None, *self.joint_names]:
            align(4)
            body += struct.pack("<I", len(self.joint_names)) if s is None else _string(s)
        align(4)
        body += struct.pack("<I", len(self.points))
        slots: list[range] = []  # each non-empty array's float64 slots (index into the float64 view)
        fields: list[tuple[int, str]] = []
        tfs: list[int] = []  # each point's time_from_start.sec (index into the int32 view)
        for i, p in enumerate(self.points):
            for name, k in zip(POINT_FIELDS, p):
                align(4)
                body += struct.pack("<I", k)
                if k:
                    align(8)
                    slots.append(range(len(body) // 8, len(body) // 8 + k))
                    fields.append((i, name))
                    body += bytes(8 * k)
            align(4)
            tfs.append(len(body) // 4)
            body += bytes(8)
        self.fields = tuple(fields)
        self.padding = np.asarray(padding, dtype=np.intp)
        self._buf = bytearray(_LE_HEADER) + body
        # views of the buffer after the header (its offsets are relative to the header's end)
        self._f8 = np.frombuffer(self._buf, dtype="<f8", offset=4, count=len(body) // 8)
        self._i4 = np.frombuffer(self._buf, dtype="<i4", offset=4, count=len(body) // 4)
        self._u4 = np.frombuffer(self._buf, dtype="<u4", offset=4, count=len(body) // 4)
        self._sec = np.asarray(tfs, dtype=np.intp)
        self._nsec = self._sec + 1
        self._tfs_sec = np.zeros(len(tfs), dtype=np.int64)
        self._tfs_nsec = np.zeros(len(tfs), dtype=np.int64)
        counts = [len(r) for r in slots]
        if index is None:
            self._lens = tuple(counts)
            gather = np.arange(sum(counts), dtype=np.intp)
        else:
            index = np.asarray(index, dtype=np.intp)
            size = len(index) if source_size is None else int(source_size)
            if index.ndim != 1 or (index.size and (index.min() < 0 or index.max() >= size)):
                raise WireError(f"JointTrajectoryEncoder: index: expected positions in [0, {size}), "
                                f"got {index.tolist()}")
            bad = [(f, k) for f, k in zip(fields, counts) if k != len(index)]
            if bad:
                raise WireError(f"JointTrajectoryEncoder: points: expected {len(index)} values (one per index) in "
                                f"every non-empty array, got {bad[0][1]} in point {bad[0][0][0]}'s {bad[0][0][1]}")
            self._lens = (size,) * len(slots)
            gather = (np.arange(len(slots), dtype=np.intp)[:, None] * size + index[None, :]).ravel()
        self._lens_list = list(self._lens)
        dest = np.asarray([j for r in slots for j in r], dtype=np.intp)
        self._src = np.empty(sum(self._lens))
        if np.array_equal(np.sort(gather), np.arange(len(self._src))):
            # every value given lands in one slot (no index, or a permutation): one scatter
            self._scatter = np.empty_like(dest)
            self._scatter[gather] = dest
            self._gather = None
        else:  # a selection: gather the values read, then scatter them
            self._scatter, self._gather = dest, gather
            self._vals = np.empty(len(gather))

    def encode(self, stamp_ns: int, time_from_start_ns, values: Sequence) -> bytes:
        """One JointTrajectory as CDR bytes.

        Parameters
        ----------
        stamp_ns : int
            ``header.stamp``, ns.
        time_from_start_ns : int or sequence of int
            Every point's ``time_from_start`` (one for all, or one per point), ns.
        values : sequence of array_like
            The non-empty arrays in :attr:`fields` order, each (count,) (or (source_size,) with
            ``index``); rad, rad/s, rad/s^2, N m as the message means them.
        """
        lens = self._lens
        if list(map(len, values)) != self._lens_list:
            if len(values) != len(lens):
                raise WireError(f"JointTrajectory: expected {len(lens)} arrays (one per non-empty field), "
                                f"got {len(values)}")
            i = next(i for i, v in enumerate(values) if len(v) != lens[i])
            point, name = self.fields[i]
            raise WireError(f"JointTrajectory: points[{point}].{name}: expected {lens[i]} values, "
                            f"got {len(values[i])}")
        buf = self._buf
        try:
            _STAMP.pack_into(buf, 4, *divmod(int(stamp_ns), 1_000_000_000))
            if isinstance(time_from_start_ns, (int, np.integer)):
                sec, nsec = divmod(int(time_from_start_ns), 1_000_000_000)
                self._i4[self._sec] = sec
                self._u4[self._nsec] = nsec
            else:
                if len(time_from_start_ns) != len(self.points):
                    raise WireError(f"JointTrajectory: time_from_start_ns: expected one per point "
                                    f"({len(self.points)}), got {len(time_from_start_ns)}")
                np.divmod(np.asarray(time_from_start_ns, dtype=np.int64), 1_000_000_000,
                          out=(self._tfs_sec, self._tfs_nsec))
                if self._sec.size and (self._tfs_sec.min() < -2 ** 31 or self._tfs_sec.max() >= 2 ** 31):
                    raise OverflowError("a second count out of int32")
                self._i4[self._sec] = self._tfs_sec
                self._u4[self._nsec] = self._tfs_nsec
        except (struct.error, OverflowError) as exc:
            raise WireError(f"JointTrajectory: expected stamps whose seconds fit int32, got stamp_ns={stamp_ns}, "
                            f"time_from_start_ns={time_from_start_ns} ({exc})") from None
        if lens:
            try:
                np.concatenate(values, out=self._src)
            except (ValueError, TypeError) as exc:
                raise WireError(f"JointTrajectory: values: expected 1-D arrays of numbers, got "
                                f"{[np.shape(v) for v in values]} ({exc})") from None
            if self._gather is None:
                self._f8[self._scatter] = self._src
            else:
                np.take(self._src, self._gather, out=self._vals)
                self._f8[self._scatter] = self._vals
        return bytes(buf)
