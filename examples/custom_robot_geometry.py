"""A robot of your own geometry: another frame, other pulleys, another platform.

The controller only needs the robot's nominal model (exit points in F_w, anchors in F_p,
mass, stiffness, tension limits); the simulation also draws its platform box. Adding a robot
is one registry entry (:func:`cdprfollow.model.robots.register`): a builder that takes the
scenario's platform mass and cable EA. Here a wider and taller frame than ACROBOT's, with a
larger platform, follows the paper's surface (the scenario's tags, camera and sensors):

    python examples/custom_robot_geometry.py
"""

from __future__ import annotations

import numpy as np

from cdprfollow import Cdpr, acrobot, load_scenario, simulate
from cdprfollow.model import robots
from cdprfollow.model.spatial import make_pose
from cdprfollow.study.build import build_experiment, nominal_robot

# 1. The geometry (m). Pulleys in pairs at the four top corners of a 1.5 × 1.4 m frame,
#    1.4 m high (F_w: z up).
EXIT_POINTS = np.array([
    [-0.10, -0.05, 1.40], [-0.05, 0.00, 1.40],   # corner (0, 0)
    [-0.05, 1.20, 1.40], [-0.10, 1.25, 1.40],    # corner (0, 1)
    [1.30, 1.25, 1.40], [1.35, 1.20, 1.40],      # corner (1, 1)
    [1.35, 0.00, 1.40], [1.30, -0.05, 1.40],     # corner (1, 0)
])
# Anchors on a 0.24 × 0.24 × 0.15 m platform (F_p: origin at the bottom-face centre, z down,
# so the top face is at z_p = −0.15): ACROBOT's crossing pattern (cables 1, 3, 5, 7 to the top
# face, 2, 4, 6, 8 to the bottom face) on a platform a third wider.
PLATFORM = (0.24, 0.24, 0.15)
ANCHORS = acrobot().anchors * np.array([0.24 / 0.18, 0.24 / 0.18, 1.0])


def wide_frame(mass: float = 5.0, stiffness: float = 20000.0) -> Cdpr:
    """The robot with the scenario's platform mass (kg) and cable EA (N)."""
    return Cdpr(exit_points=EXIT_POINTS, anchors=ANCHORS, mass=mass,
                center_of_mass=np.array([0.0, 0.0, -PLATFORM[2] / 2]), stiffness=stiffness,
                tension_min=0.0, tension_max=120.0, platform_size=PLATFORM)


# 2. One registry entry; a scenario then names it (robot.preset), like the built-in ACROBOT.
robots.register(robots.RobotPreset(
    name="wide_frame", build=wide_frame,
    source="examples/custom_robot_geometry.py: a 1.5 × 1.4 × 1.4 m frame, 0.24 m platform"),
    replace=True)
scenario = load_scenario("acrobot", ["robot.preset=wide_frame", "robot.tension_max=120",
                                     "simulation.duration=16"])
robot = nominal_robot(scenario)  # the controller's model: wide_frame, the scenario's limits

# 3. Is the workspace right? The tension margin at the start and at the end of the path.
level = np.diag([1.0, -1.0, -1.0])  # z_p down
for name, xy in (("start", scenario.tags.start.xy), ("target", scenario.tags.target.xy)):
    margin = robot.tension_feasibility(make_pose(level, [xy[0], xy[1], 0.25])).margin
    print(f"tension margin above the {name} tag: {margin:.1f} N")

# 4. The experiment: the true robot is wide_frame built with the scenario's manufacturing
#    errors (robot.errors), the controller uses the nominal one.
exp = build_experiment(scenario)
log = simulate(exp.world, exp.controller, scenario.simulation.duration, exp.rates)

dist_err = log["dist_err"]
final = dist_err[np.isfinite(dist_err)][-1]
print(f"after {scenario.simulation.duration:g} s: true distance error {final * 1e3:+.2f} mm, "
      f"tensions {np.min(log['tension']):.1f} … {np.max(log['tension']):.1f} N")
