r"""``pinbarrier_sim``: the project's Pinocchio plant as a ROS 2 node, on the topics of a ros2_control arm.

Every ``1/rate`` seconds (an absolute schedule on the monotonic clock) the node, at tick :math:`k`:

1. takes the newest effort command received *before* that instant from ``/effort_controller/commands``
   (zero-order hold; zero until the first one), saturated at the URDF effort limits;
2. publishes the state :math:`x_k = (q_k, \dot q_k)` on ``/joint_states`` (the robot's joint names),
   stamped with its sampling time;
3. integrates the true robot (the URDF plus ``payload`` kg on the last link, which the controller does
   not know) from :math:`x_k` over one period with RK4 (``substeps`` steps), checking the bounds at
   every substep. This is computed just before step 2, so that the answer to :math:`x_k` does not
   wait behind it. Nothing is integrated before the first command arrives: until then the arm is held
   where it is, as a real arm's brakes hold it before a controller is up (DDS discovery takes a
   second or two).

The command computed from :math:`x_k` arrives after :math:`x_k` was published, so at best it acts
from tick :math:`k+1`: there is **one sample of transport delay** in the loop (the in-process
:func:`pinbarrier.simulate` has none). A command that arrives later than one period acts later still
(the previous one is held); the record counts those ticks.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..bounds import JointBounds
from ..robot import Robot

FloatArray = NDArray[np.float64]

JOINT_STATES, COMMANDS = "/joint_states", "/effort_controller/commands"


def start_position(bounds: JointBounds) -> FloatArray:
    """Middle of each finite range, 0 for a joint without one (where the sim starts by default)."""
    finite = np.isfinite(bounds.q_lower) & np.isfinite(bounds.q_upper)
    return np.where(finite, 0.5 * (np.where(finite, bounds.q_lower, 0) + np.where(finite, bounds.q_upper, 0)), 0.0)


def run_sim(
    robot: Robot,
    *,
    payload: float = 0.0,
    rate: float = 500.0,
    substeps: int = 2,
    q0: ArrayLike | None = None,
    duration: float | None = None,
    stop_after: float | None = None,
    shuffle: bool = False,
    record: Path | None = None,
    cpu: int | None = None,
    cpu_latency_qos: bool = False,
) -> int:
    """Run the plant node until Ctrl-C (or ``duration`` s). ``stop_after`` s: stop publishing states
    (the plant keeps integrating the commands it gets: how a stalled sensor looks to the controller).
    ``shuffle``: publish the joints in reverse order with one unrelated joint added (tests name matching).
    ``cpu``, ``cpu_latency_qos``: as for the controller node (:mod:`.realtime`); the garbage collector
    is frozen after start-up and collected only right after a tick's command has arrived.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from ..plant import RigidBodyPlant
    from .cdr import JointStateWriter, read_float64_array
    from .node import make_executor
    from .realtime import CpuLatencyRequest, collect_young, pin_cpu, quiet_gc

    if not (np.isfinite(rate) and rate > 0):
        raise ValueError(f"rate must be finite and > 0, got {rate}")
    if cpu is not None:
        pin_cpu(cpu)
    latency_request = CpuLatencyRequest(0) if cpu_latency_qos else None
    truth = robot.with_payload(payload) if payload > 0 else robot.copy()
    plant = RigidBodyPlant(truth)
    n, h = robot.nv, 1.0 / rate
    bounds = JointBounds.from_robot(robot)
    q = start_position(bounds) if q0 is None else np.asarray(q0, dtype=float).copy()
    dq = np.zeros(n)
    limit = truth.effort_limit
    names = list(robot.joint_names)
    order = list(range(n))
    if shuffle:
        names, order = [*reversed(names), "unrelated_joint"], [*reversed(order)]

    rclpy.init()
    node = rclpy.create_node("pinbarrier_sim")
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(JointState, JOINT_STATES, qos)
    cmd: dict[str, Any] = {"tau": np.zeros(n), "t": -np.inf, "bad": 0, "count": 0}

    def on_command(raw: bytes) -> None:
        t = time.monotonic()
        tau = read_float64_array(raw)
        if tau is None:  # a layout cdr.py does not read (e.g. with dimensions): rclpy's deserialization
            tau = np.asarray(deserialize_message(raw, Float64MultiArray).data, dtype=float)
        if tau.shape != (n,) or not np.isfinite(tau).all():
            cmd["bad"] += 1  # keep the previous command
            return
        cmd["tau"], cmd["t"] = tau, t
        cmd["count"] += 1

    node.create_subscription(
        Float64MultiArray,
        COMMANDS,
        on_command,
        QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT),
        raw=True,  # bytes, read by cdr.read_float64_array
    )
    executor = make_executor()
    executor.add_node(node)
    logger = node.get_logger()
    logger.info(f"pinbarrier_sim: {robot.name} + {payload:g} kg at {rate:g} Hz on {JOINT_STATES} / {COMMANDS}")

    rows: list[tuple[float, float, float, int]] = []  # (publish time, latency of the answer, command time, published)
    qs, dqs, taus = [], [], []
    ext = np.array([q.copy(), q.copy(), dq.copy(), dq.copy()])  # min q, max q, min dq, max dq over substeps
    t_start = time.monotonic()
    stamp0 = node.get_clock().now().nanoseconds * 1e-9
    next_t = t_start
    overruns, k = 0, 0
    last_pub = -np.inf
    pending: int | None = None  # index of the tick whose answer is awaited
    states = JointStateWriter(names)  # the state's CDR bytes, numbers refilled per tick (cdr.py)
    pad = [0.0] if shuffle else []
    quiet_gc()  # everything built so far is frozen; no automatic passes from here
    try:
        while rclpy.ok():
            while (rem := next_t - time.monotonic()) > 0:
                executor.spin_once(timeout_sec=rem)
                if pending is not None and cmd["t"] > last_pub:
                    rows[pending] = (rows[pending][0], cmd["t"] - last_pub, rows[pending][2], rows[pending][3])
                    pending = None
                    if k % 256 == 0:
                        collect_young()  # the answer is in: the slack before the next tick
            now = time.monotonic()
            elapsed = now - t_start
            if duration is not None and elapsed >= duration:
                break
            tau = np.clip(cmd["tau"], -limit, limit)  # the newest command received before this tick
            cmd_t = cmd["t"]
            q_next, dq_next = q, dq  # brakes on until a controller commands: the state is held
            if cmd["count"]:
                # x_{k+1} from x_k under tau, computed before x_k is published so that the answer to x_k
                # does not wait behind the integration (the physics is the same either way)
                for _ in range(substeps):
                    q_next, dq_next = plant.step(q_next, dq_next, tau, h / substeps)
                    np.minimum(ext[0], q_next, out=ext[0])
                    np.maximum(ext[1], q_next, out=ext[1])
                    np.minimum(ext[2], dq_next, out=ext[2])
                    np.maximum(ext[3], dq_next, out=ext[3])
            publish = stop_after is None or elapsed < stop_after
            if publish:
                # stamped with its sampling time: the plant's time k h from the clock at the start
                stamp = stamp0 + k * h
                if shuffle:
                    pos, vel = np.append(q[order], pad), np.append(dq[order], pad)
                else:
                    pos, vel = q, dq
                pub.publish(states.message(int(stamp), int((stamp % 1.0) * 1e9), pos, vel))
                last_pub = time.monotonic()
            rows.append((last_pub if publish else now, np.nan, cmd_t, int(publish)))
            pending = len(rows) - 1 if publish else None
            qs.append(q.copy())
            dqs.append(dq.copy())
            taus.append(tau)
            q, dq = q_next, dq_next
            if not (np.isfinite(q).all() and np.isfinite(dq).all()):
                logger.error("plant state is not finite: stopping")
                break
            k += 1
            next_t += h
            if next_t < time.monotonic() - h:  # more than a period behind: do not try to catch up
                overruns += 1
                next_t = time.monotonic()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if latency_request is not None:
            latency_request.release()
        if record is not None:
            r = np.array(rows).reshape(-1, 4)
            np.savez(
                record,
                t=r[:, 0] - t_start,
                t_start=t_start,  # the monotonic clock is system-wide: the node's record lines up with this
                latency=r[:, 1],
                command_time=r[:, 2] - t_start,
                published=r[:, 3].astype(bool),
                q=np.array(qs).reshape(-1, n),
                dq=np.array(dqs).reshape(-1, n),
                tau=np.array(taus).reshape(-1, n),
                extremes=ext,
                overruns=overruns,
                bad_commands=cmd["bad"],
                commands=cmd["count"],
                rate=rate,
                payload=payload,
            )
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0
