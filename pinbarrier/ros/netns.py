"""Run a command in its own network namespace with only loopback, for ROS 2 / DDS.

DDS discovery multicasts on every interface by default. Every ROS 2 process pinbarrier starts for a
test, a benchmark or a demo runs inside ``unshare -n`` (a fresh network namespace, which has only
``lo``), with ``lo`` brought up and ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, so no packet can leave
the machine: there is no other interface to leave by. Creating the namespace needs root (or
CAP_SYS_ADMIN); where it cannot be created, :func:`isolated_command` raises :class:`IsolationError` and
nothing is started. Inside, :func:`assert_isolated` checks that ``lo`` is the only interface.
"""

from __future__ import annotations

import os
import shlex
import shutil
import socket
import subprocess
from collections.abc import Mapping, Sequence

from ..errors import IsolationError

NAMESPACE_MESSAGE = (
    "cannot create a network namespace (`unshare -n` then `ip link set lo up`): ROS 2 runs only inside one, "
    "so that no DDS packet leaves loopback; run as root (CI does) or with CAP_SYS_ADMIN"
)


def ros_environment(domain_id: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """``base`` (default ``os.environ``) with discovery limited to localhost and the given domain."""
    if not 0 <= int(domain_id) <= 101:
        raise IsolationError(f"ROS_DOMAIN_ID must be in [0, 101], got {domain_id}")
    env = dict(os.environ if base is None else base)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(int(domain_id))
    env.pop("ROS_STATIC_PEERS", None)  # no peer other than this host
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    return env


def isolated_command(argv: Sequence[str]) -> list[str]:
    """``argv`` wrapped as ``unshare -n sh -c 'ip link set lo up && exec argv'``; IsolationError if impossible."""
    unshare, ip = shutil.which("unshare"), shutil.which("ip") or "/usr/sbin/ip"
    if unshare is None or not os.path.exists(ip):
        raise IsolationError(f"{NAMESPACE_MESSAGE} (unshare or ip not found)")
    probe = subprocess.run([unshare, "-n", ip, "link", "set", "lo", "up"], capture_output=True, text=True)
    if probe.returncode != 0:
        raise IsolationError(f"{NAMESPACE_MESSAGE}: {probe.stderr.strip()}")
    return [unshare, "-n", "sh", "-c", f"{shlex.quote(ip)} link set lo up && exec {shlex.join(argv)}"]


def run_isolated(
    argv: Sequence[str], domain_id: int, timeout: float | None = None, **kwargs: object
) -> subprocess.CompletedProcess[str]:
    """Run ``argv`` in a new network namespace with the ROS environment; output captured as text."""
    return subprocess.run(
        isolated_command(argv),
        env=ros_environment(domain_id),
        capture_output=True,
        text=True,
        timeout=timeout,
        **kwargs,  # type: ignore[call-overload]
    )


def interfaces() -> list[str]:
    """Network interfaces of this process's namespace (``/sys/class/net`` may show the host's; this does not)."""
    return sorted(name for _, name in socket.if_nameindex())


def assert_isolated() -> None:
    """Raise IsolationError unless this process sees only ``lo`` and discovery is limited to localhost."""
    names = interfaces()
    if names != ["lo"]:
        raise IsolationError(f"ROS 2 must run in a namespace with only loopback, but interfaces are {names}")
    if os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") != "LOCALHOST":
        raise IsolationError("ROS_AUTOMATIC_DISCOVERY_RANGE must be LOCALHOST")
