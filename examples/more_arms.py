"""Barrier vs Slotine-Li for 1.5 s on eight example-robot-data arms (the scenario of
tests/test_simulation.py): prints a markdown table of worst margins.

    python examples/more_arms.py
"""

import pinbarrier as pb

print(
    "| arm | joints | barrier: worst q margin [rad] | worst dq margin [rad/s] | slotine_li: worst q margin | worst dq margin |"
)
print("|---|---|---|---|---|---|")
for name in ["kinova", "ur5", "panda", "xarm7", "z1", "so100", "ur3", "ur10"]:
    robot = pb.Robot.from_example(name)
    bounds = pb.JointBounds.from_robot(robot, margin=0.05)
    desired = pb.SumOfSines.within(bounds, fraction=0.85, velocity_fraction=0.8, period=3.0)
    cells = []
    for law in ("barrier", "slotine_li"):
        s = pb.track(robot, desired, duration=1.5, bounds=bounds, theta0=0.8 * robot.theta, controller=law).summary()
        cells += [f"{s['worst_position_margin']:+.3g}", f"{s['worst_velocity_margin']:+.3g}"]
    print(f"| {name} | {robot.nv} | " + " | ".join(cells) + " |")
