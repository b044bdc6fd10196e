"""sensor_msgs/JointState on the wire, encoded and decoded in microseconds (the control loop's
hot path).

Why by hand: a lock-step step carries a JointState each way, and on this machine building an
rclpy message and letting rclpy serialise it costs about 40 us, deserialising one and picking the
joints by name about 50 us, several times the DDS publish itself (``bench/bench_step_costs.py``
measures each in the same run). Publishers accept the serialized bytes (``Publisher.publish``
takes ``bytes``) and raw subscriptions deliver them, so the nodes exchange bytes built and read
here: plain little-endian CDR (XCDR1) as rclpy / Fast DDS write it, big-endian read too.

Layout of sensor_msgs/msg/JointState after the 4-byte encapsulation header (offsets relative to
the end of the header, each primitive aligned to its size): Header {stamp {int32 sec, uint32
nanosec}, string frame_id}, string[] name, float64[] position, float64[] velocity, float64[]
effort. A string is a uint32 length counting a terminating NUL, then the bytes; a sequence a
uint32 count, then the elements (an empty float64 sequence adds no padding).

Tested against rclpy's own serialisation both ways (``test/test_wire.py``).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from exo_dynamics.errors import ExoError

_LE_HEADER = b"\x00\x01\x00\x00"


class WireError(ExoError, ValueError):
    """Bytes that are not a serialized JointState (the node logs it and goes on)."""


def _pad(n: int, size: int) -> int:
    """Padding before an item of ``size`` at offset ``n`` (relative to the header's end)."""
    return -n % size


def _string(value: str) -> bytes:
    raw = value.encode("utf-8") + b"\x00"
    return struct.pack("<I", len(raw)) + raw


class JointStateEncoder:
    """Serialized JointStates for one fixed list of joint names.

    The names (and each frame_id used) are laid out once; :meth:`encode` then only packs the
    stamp and the numbers.

    Parameters
    ----------
    names : sequence of str
    """

    def __init__(self, names: Sequence[str]):
        self.names = tuple(names)
        # the names section starts 4-aligned, so its inner padding is fixed
        blob = struct.pack("<I", len(self.names))
        for n in self.names:
            blob += bytes(_pad(len(blob), 4)) + _string(n)
        self._names_blob = blob
        self._prefixes: dict[str, bytes] = {}
        self.n = len(self.names)
        self._f = struct.Struct(f"<{self.n}d")

    def _prefix(self, frame_id: str) -> tuple[bytes, int]:
        """Bytes from frame_id through the names, and the offset after them (relative)."""
        cached = self._prefixes.get(frame_id)
        if cached is None:
            body = _string(frame_id)
            # the stamp is 8 bytes at offset 0; frame_id follows at 8 (aligned to 4)
            off = 8 + len(body)
            body += bytes(_pad(off, 4))
            body += self._names_blob
            cached = body
            self._prefixes[frame_id] = cached
        return cached, 8 + len(cached)

    def encode(self, stamp_ns: int, position=(), velocity=(), effort=(), frame_id: str = "") -> bytes:
        """One JointState as CDR bytes.

        Parameters
        ----------
        stamp_ns : int
            Header stamp, ns.
        position, velocity, effort : sequence of float, length len(names) or 0
            rad or m, rad/s or m/s, N m or N.
        frame_id : str
        """
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        prefix, off = self._prefix(frame_id)
        parts = [_LE_HEADER, struct.pack("<iI", sec, nsec), prefix]
        for values in (position, velocity, effort):
            k = len(values)
            p = _pad(off, 4)
            off += p + 4
            if k == 0:
                parts.append(bytes(p) + b"\x00\x00\x00\x00")
                continue
            if k != self.n:
                raise WireError(f"JointState: expected {self.n} values (one per name) or none, got {k}")
            p8 = _pad(off, 8)
            parts.append(bytes(p) + struct.pack("<I", k) + bytes(p8) + self._f.pack(*values))
            off += p8 + 8 * k
        return b"".join(parts)


@dataclass(frozen=True)
class JointStateView:
    """A decoded JointState: stamp (ns), frame_id, names, and the float64 arrays (rad, rad/s,
    N m; each of length len(names) or 0)."""

    stamp_ns: int
    frame_id: str
    names: tuple
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


_U32 = {True: struct.Struct("<I").unpack_from, False: struct.Struct(">I").unpack_from}
_STAMP = {True: struct.Struct("<iI").unpack_from, False: struct.Struct(">iI").unpack_from}
_F8 = {True: np.dtype("<f8"), False: np.dtype(">f8")}
_EMPTY = np.zeros(0)
_EMPTY.setflags(write=False)


class JointStateDecoder:
    """Decodes serialized JointStates; the names section of the last message is remembered, so a
    stream with one name list (the normal case) is read with a byte comparison and three
    ``frombuffer`` calls. The arrays returned are read-only views of the bytes."""

    def __init__(self):
        self._names_key: bytes = b""
        self._names: tuple = ()

    def decode(self, data: bytes) -> JointStateView:
        """Raises :class:`WireError` on bytes that are not a JointState."""
        try:
            return self._decode(data)
        except (struct.error, IndexError, UnicodeDecodeError, ValueError) as exc:
            raise WireError(f"JointState: expected a serialized sensor_msgs/msg/JointState, got {len(data)} "
                            f"bytes that do not parse ({type(exc).__name__}: {exc})") from None

    def _decode(self, data: bytes) -> JointStateView:
        if len(data) < 16 or data[0] != 0 or data[1] not in (0, 1):
            raise ValueError("no plain-CDR encapsulation header")
        little = data[1] == 1
        u32 = _U32[little]
        sec, nsec = _STAMP[little](data, 4)
        n = u32(data, 12)[0]
        frame_id = data[16:16 + n].rstrip(b"\x00").decode("utf-8")
        pos = 16 + n
        pos += -(pos - 4) % 4
        key = self._names_key
        if key and data[pos:pos + len(key)] == key:   # the same names as the last message
            pos += len(key)
            names = self._names
        else:
            start = pos
            count = u32(data, pos)[0]
            pos += 4
            out = []
            for _ in range(count):
                pos += -(pos - 4) % 4
                k = u32(data, pos)[0]
                out.append(data[pos + 4:pos + 4 + k].rstrip(b"\x00").decode("utf-8"))
                pos += 4 + k
            names = tuple(out)
            self._names_key, self._names = data[start:pos], names
        arrays = []
        dt = _F8[little]
        for _ in range(3):
            pos += -(pos - 4) % 4
            k = u32(data, pos)[0]
            pos += 4
            if k:
                pos += -(pos - 4) % 8
                if pos + 8 * k > len(data):
                    raise ValueError(f"an array of {k} float64 past the end of the message")
                arrays.append(np.frombuffer(data, dtype=dt, count=k, offset=pos))
                pos += 8 * k
            else:
                arrays.append(_EMPTY)
        return JointStateView(sec * 1_000_000_000 + nsec, frame_id, names, *arrays)
