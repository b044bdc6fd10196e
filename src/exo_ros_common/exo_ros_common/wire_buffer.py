"""Serialized JointStates packed into buffers laid out before the loop (issue #20: allocate
before the loop).

:class:`BufferedJointStateEncoder` gives the same bytes as
:class:`exo_ros_common.wire.JointStateEncoder` (tested byte for byte, ``test/test_wire_buffer.py``),
but every message shape it meets (a frame_id, which of position / velocity / effort are present)
is laid out once into a ``bytearray`` with the names and the padding in place; an encode then
only packs the stamp and the numbers into it (``struct.pack_into``) and copies it out once into
the ``bytes`` the publisher takes. So the hot path builds no list of parts, no padding blocks and
no join.
"""

from __future__ import annotations

import struct
from typing import Sequence

from .wire import JointStateEncoder, WireError, _pad

_STAMP = struct.Struct("<iI")


class _Layout:
    __slots__ = ("buf", "offsets")

    def __init__(self, buf: bytearray, offsets: tuple):
        self.buf = buf
        self.offsets = offsets  # per field: the offset of its doubles in buf, or None (empty)


class BufferedJointStateEncoder(JointStateEncoder):
    """:class:`JointStateEncoder` with each message shape's bytes preallocated."""

    def __init__(self, names: Sequence[str]):
        super().__init__(names)
        self._layouts: dict[tuple, _Layout] = {}

    def _layout(self, frame_id: str, present: tuple) -> _Layout:
        prefix, off = self._prefix(frame_id)
        parts = [b"\x00\x01\x00\x00", bytes(8), prefix]
        size = 4 + 8 + len(prefix)
        offsets = []
        for has in present:
            p = _pad(off, 4)
            off += p + 4
            if not has:
                parts.append(bytes(p) + b"\x00\x00\x00\x00")
                size += p + 4
                offsets.append(None)
                continue
            p8 = _pad(off, 8)
            parts.append(bytes(p) + struct.pack("<I", self.n) + bytes(p8))
            size += p + 4 + p8
            offsets.append(size)
            parts.append(bytes(8 * self.n))
            size += 8 * self.n
            off += p8 + 8 * self.n
        layout = _Layout(bytearray(b"".join(parts)), tuple(offsets))
        self._layouts[(frame_id, present)] = layout
        return layout

    def encode(self, stamp_ns: int, position=(), velocity=(), effort=(), frame_id: str = "") -> bytes:
        """One JointState as CDR bytes (the same as :meth:`JointStateEncoder.encode`)."""
        n = self.n
        lp, lv, le = len(position), len(velocity), len(effort)
        for k in (lp, lv, le):
            if k not in (0, n):
                raise WireError(f"JointState: expected {n} values (one per name) or none, got {k}")
        present = (lp != 0, lv != 0, le != 0)
        layout = self._layouts.get((frame_id, present)) or self._layout(frame_id, present)
        buf = layout.buf
        _STAMP.pack_into(buf, 4, *divmod(int(stamp_ns), 1_000_000_000))
        pack = self._f.pack_into
        o = layout.offsets
        if o[0] is not None:
            pack(buf, o[0], *position)
        if o[1] is not None:
            pack(buf, o[1], *velocity)
        if o[2] is not None:
            pack(buf, o[2], *effort)
        return bytes(buf)
