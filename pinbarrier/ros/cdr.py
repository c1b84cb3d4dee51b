"""The two messages of the control loop read and written as CDR bytes, without rclpy's message objects.

A raw subscription hands the callback the serialized message; converting it into a Python message
(what rclpy does otherwise) built a list of joint-name strings and three ``array.array`` per joint
state, about 11 µs warm here, 5 times that in the loop. The layout is the one of
rmw_fastrtps (classic CDR, little endian, encapsulation ``00 01``; alignment relative to the
payload after the 4-byte encapsulation header):

``sensor_msgs/JointState``
    ``stamp.sec`` int32, ``stamp.nanosec`` uint32, ``frame_id`` (uint32 length incl. NUL, bytes),
    ``name`` (uint32 count, then per string a 4-aligned uint32 length and the bytes), then
    ``position``, ``velocity``, ``effort``: each a 4-aligned uint32 count and 8-aligned float64s.
``std_msgs/Float64MultiArray``
    ``layout.dim`` (uint32 count, then per dimension a label string and two uint32), ``layout.data_offset``
    uint32, ``data`` (uint32 count, 8-aligned float64s).

Anything else (another encapsulation, a length running past the end) is not guessed at: the reader
returns None and the caller falls back to ``rclpy.serialization.deserialize_message``. The writers
start from bytes made by ``rclpy.serialization.serialize_message`` and only overwrite the numbers in
place, so the layout they publish is the serializer's own.
"""

from __future__ import annotations

import struct
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

CDR_LE = b"\x00\x01"
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_HEAD = 4  # encapsulation header; offsets below are absolute in the buffer, alignment relative to _HEAD


def _align(offset: int, k: int) -> int:
    rel = offset - _HEAD
    return _HEAD + rel + (-rel) % k


def _doubles(buf: bytes | bytearray, offset: int) -> tuple[int, int, int] | None:
    """(count, first byte, end) of a float64 sequence whose 4-aligned count starts at ``offset``."""
    offset = _align(offset, 4)
    if offset + 4 > len(buf):
        return None
    (count,) = _U32.unpack_from(buf, offset)
    first = _align(offset + 4, 8) if count else offset + 4
    end = first + 8 * count
    return (count, first, end) if end <= len(buf) else None


class JointStateReader:
    """Parse ``sensor_msgs/JointState`` bytes into ``(names, position, velocity, stamp_seconds)``.

    The offsets of position and velocity depend only on the frame id's length, the names and the
    counts, which a driver does not change between messages: they are cached with the bytes of the
    names, and a message whose names block and counts match is read with two ``np.frombuffer`` calls."""

    def __init__(self) -> None:
        self._key: tuple[int, bytes] | None = None  # (frame_id length, names block bytes)
        self._names: tuple[str, ...] = ()
        self._pos = self._vel = (0, 0)  # (count, first byte) relative to the names block's start
        self._end = 0  # end of the velocities, relative to the names block's start
        self._counts = (0, 0, 0)  # where the position, velocity and effort counts are, relative to the same
        self._efforts = 0

    def read(self, buf: bytes) -> tuple[tuple[str, ...], FloatArray, FloatArray, float] | None:
        """The message's content, or None where these bytes are not the layout above (fall back)."""
        if len(buf) < _HEAD + 12 or buf[:2] != CDR_LE:
            return None
        sec, nanosec = _STAMP.unpack_from(buf, _HEAD)
        (frame_len,) = _U32.unpack_from(buf, _HEAD + 8)
        start = _align(_HEAD + 12 + frame_len, 4)  # the names block: from the name count to the position count
        key = self._key
        if (
            key is None
            or key[0] != frame_len
            or start + self._end > len(buf)
            or buf[start : start + len(key[1])] != key[1]
            or _U32.unpack_from(buf, start + self._counts[0])[0] != self._pos[0]
            or _U32.unpack_from(buf, start + self._counts[1])[0] != self._vel[0]
            or _U32.unpack_from(buf, start + self._counts[2])[0] != self._efforts
        ):
            if not self._learn(buf, frame_len, start):
                return None
        (pc, pf), (vc, vf) = self._pos, self._vel
        pos = np.frombuffer(buf, np.float64, pc, start + pf)
        vel = np.frombuffer(buf, np.float64, vc, start + vf)
        return self._names, pos, vel, sec + 1e-9 * nanosec

    def _learn(self, buf: bytes, frame_len: int, start: int) -> bool:
        """Walk the names and the two sequences once; cache where they are."""
        if start + 4 > len(buf):
            return False
        (n,) = _U32.unpack_from(buf, start)
        offset, names = start + 4, []
        for _ in range(n):
            offset = _align(offset, 4)
            if offset + 4 > len(buf):
                return False
            (length,) = _U32.unpack_from(buf, offset)
            if length < 1 or offset + 4 + length > len(buf):
                return False
            try:
                names.append(buf[offset + 4 : offset + 3 + length].decode())  # without the NUL
            except UnicodeDecodeError:
                return False
            offset += 4 + length
        block_end = _align(offset, 4)
        pos = _doubles(buf, block_end)
        if pos is None:
            return False
        vel = _doubles(buf, pos[2])
        if vel is None:
            return False
        effort = _doubles(buf, vel[2])  # not used, but a message cut short is refused whole
        if effort is None:
            return False
        self._key = (frame_len, bytes(buf[start:block_end]))
        self._names = tuple(names)
        # relative to the block's start: only valid for the same start modulo 8 (the key fixes frame_len)
        self._pos, self._vel = (pos[0], pos[1] - start), (vel[0], vel[1] - start)
        self._end = effort[2] - start
        self._counts = (block_end - start, _align(pos[2], 4) - start, _align(vel[2], 4) - start)
        self._efforts = effort[0]
        return True


class Float64ArrayWriter:
    """``std_msgs/Float64MultiArray`` bytes with ``n`` values (empty layout), refilled in place."""

    def __init__(self, n: int) -> None:
        from rclpy.serialization import serialize_message
        from std_msgs.msg import Float64MultiArray

        template = serialize_message(Float64MultiArray(data=[0.0] * n))
        self.buf = bytearray(template)
        found = _doubles(self.buf, _HEAD + 8)  # dim count 0, data_offset, then the data
        if self.buf[:2] != CDR_LE or _U32.unpack_from(self.buf, _HEAD)[0] != 0 or found is None or found[0] != n:
            raise RuntimeError(f"unexpected Float64MultiArray serialization: {bytes(self.buf[:24]).hex()}")
        self.values = np.frombuffer(self.buf, np.float64, n, found[1])

    def message(self, values: FloatArray) -> bytes:
        self.values[:] = values
        return bytes(self.buf)


def read_float64_array(buf: bytes) -> FloatArray | None:
    """The ``data`` of ``std_msgs/Float64MultiArray`` bytes with an empty layout (what effort commands carry);
    None otherwise (fall back)."""
    if len(buf) < _HEAD + 12 or buf[:2] != CDR_LE or _U32.unpack_from(buf, _HEAD)[0] != 0:
        return None
    found = _doubles(buf, _HEAD + 8)
    return None if found is None else np.frombuffer(buf, np.float64, found[0], found[1]).copy()


class JointStateWriter:
    """``sensor_msgs/JointState`` bytes for fixed ``names``, with stamp, position and velocity refilled in place."""

    def __init__(self, names: list[str]) -> None:
        from rclpy.serialization import serialize_message
        from sensor_msgs.msg import JointState

        n = len(names)
        self.buf = bytearray(serialize_message(JointState(name=names, position=[0.0] * n, velocity=[0.0] * n)))
        reader = JointStateReader()
        if reader.read(bytes(self.buf)) is None or list(reader._names) != names:
            raise RuntimeError("unexpected JointState serialization")
        frame_len = _U32.unpack_from(self.buf, _HEAD + 8)[0]
        start = _align(_HEAD + 12 + frame_len, 4)
        self.position = np.frombuffer(self.buf, np.float64, n, start + reader._pos[1])
        self.velocity = np.frombuffer(self.buf, np.float64, n, start + reader._vel[1])

    def message(self, sec: int, nanosec: int, position: Any, velocity: Any) -> bytes:
        _STAMP.pack_into(self.buf, _HEAD, sec, nanosec)
        self.position[:] = position
        self.velocity[:] = velocity
        return bytes(self.buf)
