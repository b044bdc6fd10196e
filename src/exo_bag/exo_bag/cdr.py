"""CDR layouts of the three message types the exo stack records, without ROS.

ROS 2 Jazzy serialises messages as plain CDR (XCDR1): a 4-byte encapsulation header
(``00 01 00 00`` little endian, ``00 00 00 00`` big endian) followed by the fields, each primitive
aligned to its own size *relative to the end of that header* (so a float64 sits at an offset
``o`` with ``(o - 4) % 8 == 0``). Strings are a uint32 length that counts the terminating NUL,
then the bytes; sequences are a uint32 count, then the elements. An empty float64 sequence adds
no alignment padding (Fast CDR and mcap_ros2 agree on that). Padding bytes are whatever the
serialiser left in its buffer (rclpy leaves garbage there, and may append trailing bytes), so
two byte strings of the same message differ: compare decoded values, never bytes.

This module finds, for one serialised message, the :class:`Layout` that fixes where every value
is (the byte offsets of the stamp and of each float64 array), plus the byte spans that determine
that layout (lengths, counts and string contents, but not padding). Every message whose bytes
agree with another message's on those spans has the same layout, which is what lets
:mod:`exo_bag.reader` decode millions of messages with a handful of numpy gathers.

Supported types: ``sensor_msgs/msg/JointState``, ``std_msgs/msg/Float64MultiArray`` and
``rosgraph_msgs/msg/Clock``. The module also encodes them (zero padding: synthetic data for the
benchmarks and tests) and reads a ``std_msgs/msg/String`` (the analysis' event topics).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import NamedTuple, Sequence

import numpy as np

from .errors import BagFormatError, CdrError

__all__ = [
    "CdrError", "ClockMeta", "DecodedMessage", "Float64MultiArrayMeta", "JointStateMeta", "Layout",
    "SUPPORTED_TYPES", "decode_string", "encode_float64_multiarray", "encode_joint_state",
    "encode_string", "layout_of", "normalize_type_name",
]

HEADER_SIZE = 4
_CDR_BE = 0
_CDR_LE = 1

JOINT_STATE = "sensor_msgs/msg/JointState"
FLOAT64_MULTI_ARRAY = "std_msgs/msg/Float64MultiArray"
CLOCK = "rosgraph_msgs/msg/Clock"
#: Type names (``pkg/msg/Type``) this module understands.
SUPPORTED_TYPES: tuple[str, ...] = (JOINT_STATE, FLOAT64_MULTI_ARRAY, CLOCK)


def normalize_type_name(type_name: str) -> str:
    """Return ``pkg/msg/Type`` for ``pkg/msg/Type`` or the ROS 1 style ``pkg/Type``.

    Parameters
    ----------
    type_name : str
        A ROS message type name.

    Returns
    -------
    str
        The fully qualified name; anything that is neither form is returned unchanged.
    """
    parts = type_name.split("/")
    if len(parts) == 2 and all(parts):
        return f"{parts[0]}/msg/{parts[1]}"
    return type_name


@dataclass(frozen=True)
class JointStateMeta:
    """The non-numeric part of a ``sensor_msgs/msg/JointState`` (fixes its layout)."""

    frame_id: str
    names: tuple[str, ...]


@dataclass(frozen=True)
class Float64MultiArrayMeta:
    """The ``layout`` of a ``std_msgs/msg/Float64MultiArray``.

    Attributes
    ----------
    dims : tuple of (str, int, int)
        ``(label, size, stride)`` of each ``MultiArrayDimension``.
    data_offset : int
        ``MultiArrayLayout.data_offset``.
    """

    dims: tuple[tuple[str, int, int], ...]
    data_offset: int


@dataclass(frozen=True)
class ClockMeta:
    """``rosgraph_msgs/msg/Clock`` has no non-numeric part."""


Meta = JointStateMeta | Float64MultiArrayMeta | ClockMeta


@dataclass(frozen=True)
class Layout:
    """Where the values of one message layout are.

    All offsets are byte offsets from the start of the serialised message (the encapsulation
    header included).

    Attributes
    ----------
    type_name : str
        ``pkg/msg/Type``.
    little_endian : bool
        Byte order of the numbers.
    size : int
        Bytes a message needs to hold this layout (the end of its last field); serialisers may
        append trailing bytes.
    key_spans : tuple of (int, int)
        Half-open byte ranges ``[start, stop)`` whose content fixes this layout: the
        encapsulation kind, string lengths and characters, sequence counts (and, for
        Float64MultiArray, the dimension sizes and strides). Padding is excluded.
    time_offset : int or None
        Offset of a ``builtin_interfaces/Time`` (int32 sec, uint32 nanosec), or None.
    arrays : tuple of (str, int, int)
        ``(field, offset, count)`` of each float64 array (``offset`` is meaningless when
        ``count`` is 0).
    meta : JointStateMeta or Float64MultiArrayMeta or ClockMeta
        The non-numeric content shared by every message of this layout.
    """

    type_name: str
    little_endian: bool
    size: int
    key_spans: tuple[tuple[int, int], ...]
    time_offset: int | None
    arrays: tuple[tuple[str, int, int], ...]
    meta: Meta

    @property
    def key_end(self) -> int:
        """End of the last key span (bytes ``[0, key_end)`` hold every key byte)."""
        return max(stop for _, stop in self.key_spans)

    def key_mask(self) -> np.ndarray:
        """Byte mask of shape ``(key_end,)``: 0xFF on key bytes, 0 on padding and values."""
        mask = np.zeros(self.key_end, dtype=np.uint8)
        for start, stop in self.key_spans:
            mask[start:stop] = 0xFF
        return mask


@dataclass(frozen=True)
class DecodedMessage:
    """One message's values (what :class:`exo_bag.generic.GenericDecoder` returns).

    Attributes
    ----------
    time_ns : int or None
        The header stamp (JointState) or clock (Clock) in integer nanoseconds; None for
        Float64MultiArray.
    arrays : dict of str to ndarray
        Float64 arrays by field (``position``, ``velocity``, ``effort`` or ``data``), shape (n,).
    meta : JointStateMeta or Float64MultiArrayMeta or ClockMeta
        The non-numeric content.
    """

    time_ns: int | None
    arrays: dict[str, np.ndarray]
    meta: Meta


class _Cursor:
    """Reads CDR primitives at CDR alignment, recording the spans that fix the layout."""

    __slots__ = ("data", "pos", "end", "little", "spans", "_u32", "_i32")

    def __init__(self, data: bytes | memoryview, type_name: str) -> None:
        if len(data) < HEADER_SIZE:
            raise CdrError(f"{type_name}: expected at least a 4-byte CDR encapsulation header, "
                           f"got {len(data)} bytes")
        if data[0] != 0 or data[1] not in (_CDR_BE, _CDR_LE):
            raise CdrError(f"{type_name}: expected CDR encapsulation 00 00 or 00 01 (plain CDR), "
                           f"got {bytes(data[:2]).hex(' ')}")
        self.data = data
        self.end = len(data)
        self.little = data[1] == _CDR_LE
        self.pos = HEADER_SIZE
        self.spans: list[tuple[int, int]] = [(0, 2)]
        self._u32 = struct.Struct("<I" if self.little else ">I").unpack_from
        self._i32 = struct.Struct("<i" if self.little else ">i").unpack_from

    def align(self, size: int) -> None:
        rem = (self.pos - HEADER_SIZE) % size
        if rem:
            self.pos += size - rem

    def need(self, nbytes: int, what: str) -> None:
        if self.pos + nbytes > self.end:
            raise CdrError(f"{what}: expected {nbytes} more bytes at offset {self.pos}, "
                           f"got a message of {self.end} bytes")

    def u32(self, what: str, key: bool = True) -> int:
        self.align(4)
        self.need(4, what)
        value = self._u32(self.data, self.pos)[0]
        if key:
            self.spans.append((self.pos, self.pos + 4))
        self.pos += 4
        return value

    def time(self, what: str) -> int:
        """Skip a builtin_interfaces/Time, return its offset (its values are data, not key)."""
        self.align(4)
        self.need(8, what)
        offset = self.pos
        self.pos += 8
        return offset

    def string(self, what: str) -> str:
        start = self.pos + (-(self.pos - HEADER_SIZE) % 4)
        length = self.u32(what, key=False)
        self.need(length, what)
        raw = bytes(self.data[self.pos:self.pos + length])
        self.pos += length
        self.spans.append((start, self.pos))
        if raw.endswith(b"\x00"):
            raw = raw[:-1]
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise CdrError(f"{what}: expected a UTF-8 string, got {raw[:40]!r}") from exc

    def count(self, elem_size: int, what: str) -> int:
        n = self.u32(what)
        if n * elem_size > self.end - self.pos:
            raise CdrError(f"{what}: expected at most {(self.end - self.pos) // elem_size} "
                           f"elements in the remaining {self.end - self.pos} bytes, got count {n}")
        return n

    def f64_array(self, field: str, what: str) -> tuple[str, int, int]:
        n = self.count(8, what)
        if n == 0:
            return (field, self.pos, 0)
        self.align(8)
        self.need(8 * n, what)
        offset = self.pos
        self.pos += 8 * n
        return (field, offset, n)

    def merged_spans(self) -> tuple[tuple[int, int], ...]:
        out: list[list[int]] = []
        for start, stop in sorted(self.spans):
            if out and start <= out[-1][1]:
                out[-1][1] = max(out[-1][1], stop)
            else:
                out.append([start, stop])
        return tuple((a, b) for a, b in out)


def _joint_state_layout(data: bytes | memoryview) -> Layout:
    cur = _Cursor(data, JOINT_STATE)
    t_off = cur.time("JointState.header.stamp")
    frame_id = cur.string("JointState.header.frame_id")
    n_names = cur.count(4, "JointState.name")
    names = tuple(cur.string(f"JointState.name[{i}]") for i in range(n_names))
    arrays = tuple(cur.f64_array(f, f"JointState.{f}") for f in ("position", "velocity", "effort"))
    return Layout(JOINT_STATE, cur.little, cur.pos, cur.merged_spans(), t_off, arrays,
                  JointStateMeta(frame_id, names))


def _float64_multiarray_layout(data: bytes | memoryview) -> Layout:
    cur = _Cursor(data, FLOAT64_MULTI_ARRAY)
    n_dims = cur.count(12, "Float64MultiArray.layout.dim")
    dims = []
    for i in range(n_dims):
        label = cur.string(f"Float64MultiArray.layout.dim[{i}].label")
        size = cur.u32(f"Float64MultiArray.layout.dim[{i}].size")
        stride = cur.u32(f"Float64MultiArray.layout.dim[{i}].stride")
        dims.append((label, size, stride))
    data_offset = cur.u32("Float64MultiArray.layout.data_offset")
    arrays = (cur.f64_array("data", "Float64MultiArray.data"),)
    return Layout(FLOAT64_MULTI_ARRAY, cur.little, cur.pos, cur.merged_spans(), None, arrays,
                  Float64MultiArrayMeta(tuple(dims), data_offset))


def _clock_layout(data: bytes | memoryview) -> Layout:
    cur = _Cursor(data, CLOCK)
    t_off = cur.time("Clock.clock")
    return Layout(CLOCK, cur.little, cur.pos, cur.merged_spans(), t_off, (), ClockMeta())


_LAYOUT_PARSERS = {
    JOINT_STATE: _joint_state_layout,
    FLOAT64_MULTI_ARRAY: _float64_multiarray_layout,
    CLOCK: _clock_layout,
}


def layout_of(type_name: str, data: bytes | memoryview) -> Layout:
    """Find the layout of one serialised message.

    Parameters
    ----------
    type_name : str
        One of :data:`SUPPORTED_TYPES` (``pkg/Type`` is accepted too).
    data : bytes-like
        The serialised message, encapsulation header included.

    Returns
    -------
    Layout

    Raises
    ------
    CdrError
        If the bytes are not a plain-CDR serialisation of that type, or the type is unsupported.
    """
    parser = _LAYOUT_PARSERS.get(normalize_type_name(type_name))
    if parser is None:
        raise CdrError(f"layout_of: expected one of {', '.join(SUPPORTED_TYPES)}, "
                       f"got {type_name!r}")
    return parser(data)


class _Encoder:
    """Little-endian plain-CDR writer with zero padding."""

    def __init__(self) -> None:
        self.buf = bytearray(b"\x00\x01\x00\x00")

    def align(self, size: int) -> None:
        rem = (len(self.buf) - HEADER_SIZE) % size
        if rem:
            self.buf += bytes(size - rem)

    def u32(self, value: int) -> None:
        self.align(4)
        self.buf += struct.pack("<I", value)

    def time(self, sec: int, nanosec: int) -> None:
        self.align(4)
        self.buf += struct.pack("<iI", sec, nanosec)

    def string(self, value: str) -> None:
        raw = value.encode("utf-8") + b"\x00"
        self.u32(len(raw))
        self.buf += raw

    def f64_array(self, values: Sequence[float] | np.ndarray) -> None:
        arr = np.asarray(values, dtype="<f8").ravel()
        self.u32(arr.size)
        if arr.size:
            self.align(8)
            self.buf += arr.tobytes()


def _split_ns(stamp_ns: int) -> tuple[int, int]:
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return sec, nsec


def encode_joint_state(stamp_ns: int, names: Sequence[str], position: Sequence[float] = (),
                       velocity: Sequence[float] = (), effort: Sequence[float] = (),
                       frame_id: str = "") -> bytes:
    """Serialise a ``sensor_msgs/msg/JointState`` (little-endian CDR, zero padding).

    Parameters
    ----------
    stamp_ns : int
        Header stamp, integer nanoseconds.
    names : sequence of str, length J
    position, velocity, effort : array_like, shape (J,) or (0,)
        rad or m, rad/s or m/s, N m or N.
    frame_id : str

    Returns
    -------
    bytes
    """
    enc = _Encoder()
    enc.time(*_split_ns(stamp_ns))
    enc.string(frame_id)
    enc.u32(len(names))
    for name in names:
        enc.string(name)
    for values in (position, velocity, effort):
        enc.f64_array(values)
    return bytes(enc.buf)


def encode_float64_multiarray(data: Sequence[float] | np.ndarray,
                              dims: Sequence[tuple[str, int, int]] = (),
                              data_offset: int = 0) -> bytes:
    """Serialise a ``std_msgs/msg/Float64MultiArray`` (little-endian CDR, zero padding).

    Parameters
    ----------
    data : array_like, shape (K,)
    dims : sequence of (label, size, stride)
    data_offset : int

    Returns
    -------
    bytes
    """
    enc = _Encoder()
    enc.u32(len(dims))
    for label, size, stride in dims:
        enc.string(label)
        enc.u32(size)
        enc.u32(stride)
    enc.u32(data_offset)
    enc.f64_array(data)
    return bytes(enc.buf)


def encode_string(text: str) -> bytes:
    """Serialise a ``std_msgs/msg/String`` (little-endian CDR)."""
    raw = text.encode("utf-8") + b"\x00"
    return b"\x00\x01\x00\x00" + len(raw).to_bytes(4, "little") + raw


def decode_string(data: bytes) -> str:
    """The ``data`` field of a CDR-serialised ``std_msgs/msg/String``.

    Raises
    ------
    BagFormatError
        If the bytes are not such a message.
    """
    if len(data) < 8 or data[0] != 0 or data[1] not in (0, 1):
        raise BagFormatError(f"std_msgs/msg/String: expected a CDR encapsulation header, got "
                             f"{bytes(data[:4])!r}")
    n = int.from_bytes(data[4:8], "little" if data[1] == 1 else "big")
    if n < 1 or 8 + n > len(data):
        raise BagFormatError(f"std_msgs/msg/String: expected a string of {n} bytes, got "
                             f"{len(data) - 8} bytes after the length")
    return bytes(data[8:8 + n - 1]).decode("utf-8", errors="replace")


JOINT_TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"


@dataclass(frozen=True)
class TrajectoryMessage:
    """A decoded trajectory_msgs/JointTrajectory: ``stamp_ns``, ``joint_names`` and per point a
    dict of float64 arrays ``positions``, ``velocities``, ``accelerations``, ``effort``."""

    stamp_ns: int
    joint_names: tuple[str, ...]
    points: tuple[dict, ...]


def decode_joint_trajectory(data: bytes | memoryview) -> TrajectoryMessage:
    """One CDR-serialised trajectory_msgs/msg/JointTrajectory (the controller state's message;
    read one at a time: it is a low-rate topic).

    Raises
    ------
    CdrError
        If the bytes are not such a message (``what: expected ..., got ...``).
    """
    cur = _Cursor(data, JOINT_TRAJECTORY)
    off = cur.time("header.stamp")
    sec = struct.unpack_from("<i" if cur.little else ">i", data, off)[0]
    nanosec = cur._u32(data, off + 4)[0]
    cur.string("header.frame_id")
    names = tuple(cur.string("joint_names") for _ in range(cur.count(4, "joint_names")))
    points = []
    dtype = "<f8" if cur.little else ">f8"
    for i in range(cur.count(4, "points")):
        point = {}
        for field in ("positions", "velocities", "accelerations", "effort"):
            _, at, n = cur.f64_array(field, f"points[{i}].{field}")
            point[field] = np.frombuffer(bytes(data[at:at + 8 * n]), dtype=dtype).astype(np.float64)
        cur.time(f"points[{i}].time_from_start")
        points.append(point)
    return TrajectoryMessage(sec * 1_000_000_000 + nanosec, names, tuple(points))


class WrenchMessage(NamedTuple):
    """One decoded geometry_msgs/WrenchStamped: stamp (ns), frame_id, force and torque (3,) each
    (N, N m)."""

    stamp_ns: int
    frame_id: str
    force: np.ndarray
    torque: np.ndarray


def decode_wrench_stamped(data: bytes | memoryview) -> WrenchMessage:
    """A serialized ``geometry_msgs/msg/WrenchStamped`` (CDR, either byte order).

    Raises
    ------
    BagFormatError
        The bytes are not such a message (too short, a bad string).
    """
    buf = bytes(data)
    if len(buf) < 4 + 8 + 4 + 48:
        raise BagFormatError(f"WrenchStamped: expected at least 64 bytes, got {len(buf)}")
    endian = "<" if buf[1] == 1 else ">"
    sec, nsec, n = struct.unpack_from(f"{endian}iII", buf, 4)
    end = 16 + n
    if n < 1 or end > len(buf) or buf[end - 1] != 0:
        raise BagFormatError(f"WrenchStamped: expected a NUL-terminated frame_id of {n} bytes within the "
                             f"{len(buf)}-byte message, got none")
    frame = buf[16:end - 1].decode("utf-8", "replace")
    off = end - 4
    off += (-off) % 8
    if 4 + off + 48 > len(buf):
        raise BagFormatError(f"WrenchStamped: expected 6 float64 after the header, got {len(buf) - 4 - off} bytes")
    values = np.array(struct.unpack_from(f"{endian}6d", buf, 4 + off))
    return WrenchMessage(sec * 1_000_000_000 + nsec, frame, values[:3], values[3:])
