"""Send one waypoint (or several) to the running ``pinbarrier`` ROS 2 node, untimed: the node times them.

Run it in the same network namespace and ROS environment as the node (README, section ROS 2)::

    python examples/ros_send_trajectory.py panda 0.5 0.3 0.0 -1.5 0.0 1.9 0.5 [--then q1 ... q7]

The node logs "following a ruckig trajectory of ... s", or the reason it refused the points.
"""

from __future__ import annotations

import argparse
import json

import rclpy
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from pinbarrier.cli import load_robot


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("arm")
    p.add_argument("q", nargs="+", type=float, help="one position per joint, in the robot's order")
    p.add_argument("--then", nargs="+", type=float, action="append", default=[], help="further waypoints")
    args = p.parse_args()
    names = list(load_robot(args.arm).joint_names)
    points = [args.q, *args.then]
    if any(len(q) != len(names) for q in points):
        p.error(f"each waypoint needs {len(names)} positions: {names}")
    rclpy.init()
    node = rclpy.create_node("send_trajectory")
    pub = node.create_publisher(JointTrajectory, "/pinbarrier/joint_trajectory", 10)
    status: list[dict] = []
    node.create_subscription(String, "/pinbarrier/status", lambda m: status.append(json.loads(m.data)), 10)
    while not (status and status[-1]["counts"]["good"] > 0):  # the node is up and reads joint states
        rclpy.spin_once(node, timeout_sec=0.1)
    msg = JointTrajectory(joint_names=names)
    msg.points = [JointTrajectoryPoint(positions=q) for q in points]  # time_from_start 0: untimed
    pub.publish(msg)
    for _ in range(10):  # let the message go out before the process ends
        rclpy.spin_once(node, timeout_sec=0.05)
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
