"""Process settings that cut the tail of the ROS nodes' latency, each measured in docs/benchmarks.md.

* :func:`quiet_gc`: the garbage collector is frozen after start-up and its automatic passes are off;
  :func:`collect_young` runs a bounded pass at a moment the caller chooses (the node's status timer,
  the plant's slack after a tick). An automatic pass can land inside a callback: a generation-1 pass
  of the node took 1.3 ms here, a full one scans every object of pinocchio, numba and rclpy.
* :func:`pin_cpu`: keep a process on one CPU (the node on one, the plant on the other), so that it does
  not migrate between them with a cold cache.
* :class:`CpuLatencyRequest`: a PM QoS request on ``/dev/cpu_dma_latency`` (the kernel's interface for
  it, as cyclictest and real-time Linux setups use), held while the node runs. With 0 µs the idle CPU
  polls instead of halting. On this machine (a VM whose idle vCPU halts, ``cpuidle`` haltpoll) the first
  ~0.2 ms of work after a halt ran 4–5 times slower than warm (``ControlCore.on_state``: 45 µs warm,
  ~220 µs after a 2 ms sleep, 56 µs after the same sleep with the request held). The cost: an idle CPU
  of the whole machine spins while the request is held, so it is opt-in.
"""

from __future__ import annotations

import gc
import os
import struct

from ..errors import ConfigError

CPU_DMA_LATENCY = "/dev/cpu_dma_latency"


def quiet_gc() -> None:
    """Collect once, move every object that survived start-up to the permanent generation
    (``gc.freeze``: never scanned again), and turn automatic collection off; call
    :func:`collect_young` periodically outside the hot path."""
    gc.collect()
    gc.freeze()
    gc.disable()


def collect_young() -> int:
    """A pass over the objects allocated since the last one (generations 0 and 1; the frozen start-up
    objects are not scanned): the cyclic garbage of a few hundred milliseconds. Returns what it freed."""
    return gc.collect(1)


def pin_cpu(cpu: int) -> None:
    """Run this process (all its threads created from now on, and the current one) on CPU ``cpu`` only."""
    allowed = os.sched_getaffinity(0)
    if cpu not in allowed:
        raise ConfigError(f"--cpu {cpu}: this process may run on CPUs {sorted(allowed)} only; choose one of them")
    os.sched_setaffinity(0, {cpu})


class CpuLatencyRequest:
    """Hold a PM QoS CPU latency request of ``microseconds`` until :meth:`release` (or the process exits).

    The kernel keeps the smallest request of all holders; closing the file withdraws this one."""

    def __init__(self, microseconds: int = 0) -> None:
        if microseconds < 0:
            raise ConfigError(f"a CPU latency request must be >= 0 µs, got {microseconds}")
        try:
            self._fd: int | None = os.open(CPU_DMA_LATENCY, os.O_WRONLY)
        except OSError as exc:
            raise ConfigError(
                f"cannot open {CPU_DMA_LATENCY} ({exc.strerror}): the CPU latency request needs root "
                "(or write access to that file); run without --cpu-latency-qos"
            ) from exc
        os.write(self._fd, struct.pack("i", int(microseconds)))
        self.microseconds = int(microseconds)

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> CpuLatencyRequest:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()
