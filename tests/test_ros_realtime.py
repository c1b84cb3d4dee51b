"""pinbarrier/ros/realtime.py: the process settings of the ROS nodes (no ROS needed)."""

from __future__ import annotations

import gc
import os
import struct

import pytest

from pinbarrier.errors import ConfigError
from pinbarrier.ros.realtime import CPU_DMA_LATENCY, CpuLatencyRequest, collect_young, pin_cpu, quiet_gc


def test_quiet_gc_freezes_start_up_and_stops_automatic_passes() -> None:
    was_enabled = gc.isenabled()
    try:
        quiet_gc()
        assert not gc.isenabled() and gc.get_freeze_count() > 0
        junk = []
        junk.append(junk)  # a cycle: only a collection frees it
        del junk
        assert collect_young() >= 1  # the young pass still frees cyclic garbage made after start-up
    finally:
        gc.unfreeze()
        if was_enabled:
            gc.enable()


def test_pin_cpu_refuses_a_cpu_the_process_may_not_use() -> None:
    allowed = os.sched_getaffinity(0)
    with pytest.raises(ConfigError, match="--cpu"):
        pin_cpu(max(allowed) + 1000)
    try:
        pin_cpu(min(allowed))
        assert os.sched_getaffinity(0) == {min(allowed)}
    finally:
        os.sched_setaffinity(0, allowed)


def test_cpu_latency_request_is_held_then_released() -> None:
    with pytest.raises(ConfigError, match="µs"):
        CpuLatencyRequest(-1)
    if os.geteuid() != 0:
        with pytest.raises(ConfigError, match="root"):
            CpuLatencyRequest(0)
        return
    with CpuLatencyRequest(0) as request:
        with open(CPU_DMA_LATENCY, "rb") as f:  # the kernel's effective value: the smallest request held
            assert struct.unpack("i", f.read(4))[0] == 0
        assert request._fd is not None
    assert request._fd is None
    request.release()  # twice is harmless
