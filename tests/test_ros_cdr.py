"""The CDR reader and writers of the ROS loop (pinbarrier/ros/cdr.py) against rclpy's own serializer."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from pinbarrier.ros.cdr import Float64ArrayWriter, JointStateReader, JointStateWriter, read_float64_array

names_st = st.lists(st.text(st.characters(codec="utf-8", exclude_characters="\x00"), max_size=12), max_size=8)
floats = st.floats(allow_nan=True, allow_infinity=True, width=64)


def _state(names: list[str], pos: list[float], vel: list[float], frame: str, sec: int, nsec: int) -> bytes:
    m = JointState(name=names, position=pos, velocity=vel)
    m.header.frame_id, m.header.stamp.sec, m.header.stamp.nanosec = frame, sec, nsec
    return serialize_message(m)


def _same(a: np.ndarray, b: list[float]) -> bool:
    return np.array_equal(a, np.asarray(b, dtype=float), equal_nan=True)


@settings(max_examples=150, deadline=None)
@given(
    names=names_st,
    frame=st.text(max_size=9),
    pos=st.lists(floats, max_size=8),
    vel=st.lists(floats, max_size=8),
    pos2=st.lists(floats, max_size=8),
    sec=st.integers(0, 2**31 - 1),
    nsec=st.integers(0, 999_999_999),
)
def test_joint_state_reader_reads_what_rclpy_wrote(names, frame, pos, vel, pos2, sec, nsec) -> None:
    reader = JointStateReader()
    for p in (pos, pos2):  # the second message, same names: read from the cached layout
        got = reader.read(_state(names, p, vel, frame, sec, nsec))
        assert got is not None
        assert got[0] == tuple(names) and _same(got[1], p) and _same(got[2], vel)
        assert got[3] == sec + 1e-9 * nsec
    other = reader.read(_state([*names, "extra"], pos, vel, frame + "x", sec, nsec))  # new names: learnt again
    assert other is not None and other[0] == (*names, "extra") and _same(other[1], pos)


@settings(max_examples=100, deadline=None)
@given(names=names_st, pos=st.lists(floats, max_size=8), cut=st.integers(0, 400), data=st.binary(max_size=64))
def test_joint_state_reader_never_guesses(names, pos, cut, data) -> None:
    """Truncated bytes, another encapsulation, garbage: None (the node then uses rclpy), never an exception
    and never numbers read past the end. (The serializer's buffer can run past the message's last
    field, so a cut there alone still leaves the whole message: then the same content.)"""
    raw = _state(names, pos, pos, "", 1, 2)
    reader = JointStateReader()
    full = reader.read(raw)
    assert full is not None  # cached layout, then truncated input must still be refused
    assert JointStateReader().read(raw[: len(raw) // 2]) is None  # half a message: its sequences are cut
    if cut < len(raw):
        cut_short = reader.read(raw[:cut])
        if cut_short is not None:
            assert cut_short[0] == full[0] and _same(cut_short[1], list(full[1])) and _same(cut_short[2], list(full[2]))
    assert JointStateReader().read(b"\x00\x07" + raw[2:]) is None  # XCDR2: not read here
    reader.read(data)  # must not raise


@settings(max_examples=100, deadline=None)
@given(data=st.lists(floats, min_size=1, max_size=9))
def test_float64_array_writer_and_reader_round_trip(data) -> None:
    writer = Float64ArrayWriter(len(data))
    raw = writer.message(np.array(data))
    assert _same(np.asarray(deserialize_message(raw, Float64MultiArray).data), data)
    got = read_float64_array(serialize_message(Float64MultiArray(data=data)))
    assert got is not None and _same(got, data)


def test_float64_array_with_a_layout_falls_back() -> None:
    msg = Float64MultiArray(data=[1.0, 2.0])
    msg.layout.dim = [MultiArrayDimension(label="joints", size=2, stride=2)]
    assert read_float64_array(serialize_message(msg)) is None


@settings(max_examples=60, deadline=None)
@given(names=names_st.filter(bool), sec=st.integers(0, 2**31 - 1), nsec=st.integers(0, 999_999_999), x=floats)
def test_joint_state_writer_round_trip(names, sec, nsec, x) -> None:
    writer = JointStateWriter(names)
    q, dq = np.full(len(names), x), np.arange(len(names), dtype=float)
    m = deserialize_message(writer.message(sec, nsec, q, dq), JointState)
    assert list(m.name) == names and _same(np.asarray(m.position), list(q)) and _same(np.asarray(m.velocity), list(dq))
    assert (m.header.stamp.sec, m.header.stamp.nanosec) == (sec, nsec) and len(m.effort) == 0
