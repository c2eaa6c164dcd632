"""A robot of your own geometry: another frame, other pulleys, another platform.

The controller only needs the robot's nominal model (exit points in F_w, anchors in F_p,
mass, stiffness, tension limits). Here a wider and taller frame than ACROBOT's, with a larger
platform, follows the paper's surface (the scenario's tags, camera and sensors):

    python examples/custom_robot_geometry.py
"""

from __future__ import annotations

import dataclasses

import numpy as np

from cdprfollow import Cdpr, SurfaceFollowingController, acrobot, load_scenario, simulate
from cdprfollow.study.build import build_experiment, controller_config, mp_tag_mounting
from cdprfollow.sim.plants import ElasticPlant
from cdprfollow.model.spatial import make_pose

# 1. The geometry (m). Pulleys in pairs at the four top corners of a 1.5 × 1.4 m frame,
#    1.4 m high (F_w: z up).
exit_points = np.array([
    [-0.10, -0.05, 1.40], [-0.05, 0.00, 1.40],   # corner (0, 0)
    [-0.05, 1.20, 1.40], [-0.10, 1.25, 1.40],    # corner (0, 1)
    [1.30, 1.25, 1.40], [1.35, 1.20, 1.40],      # corner (1, 1)
    [1.35, 0.00, 1.40], [1.30, -0.05, 1.40],     # corner (1, 0)
])
# Anchors on a 0.24 × 0.24 × 0.15 m platform (F_p: origin at the bottom-face centre, z down,
# so the top face is at z_p = −0.15): ACROBOT's crossing pattern (cables 1, 3, 5, 7 to the top
# face, 2, 4, 6, 8 to the bottom face) on a platform a third wider.
h = 0.15
anchors = acrobot().anchors * np.array([0.24 / 0.18, 0.24 / 0.18, 1.0])
robot = Cdpr(exit_points=exit_points, anchors=anchors, mass=5.0,
             center_of_mass=np.array([0.0, 0.0, -h / 2]), stiffness=20000.0,
             tension_min=0.0, tension_max=120.0)

# 2. Is the workspace right? The tension margin at the start and at the end of the path.
scenario = load_scenario("acrobot", ["simulation.duration=16"])
level = np.diag([1.0, -1.0, -1.0])  # z_p down
for name, xy in (("start", scenario.tags.start.xy), ("target", scenario.tags.target.xy)):
    margin = robot.tension_feasibility(make_pose(level, [xy[0], xy[1], 0.25])).margin
    print(f"tension margin above the {name} tag: {margin:.1f} N")

# 3. The simulated world of the scenario, with this robot as the true robot (perfectly built:
#    the model errors of the scenario are left out here) ...
exp = build_experiment(scenario)
t0 = make_pose(level, scenario.initial.position)
plant = ElasticPlant(robot, t0, robot.tension_feasibility(t0).tensions)
world = dataclasses.replace(exp.world, plant=plant)

# 4. ... and the controller with this robot as its nominal model.
controller = SurfaceFollowingController(robot, np.array(scenario.sensors.positions),
                                        mp_tag_mounting(scenario), controller_config(scenario))
log = simulate(world, controller, scenario.simulation.duration, exp.rates)

dist_err = log["dist_err"]
final = dist_err[np.isfinite(dist_err)][-1]
print(f"after {scenario.simulation.duration:g} s: true distance error {final * 1e3:+.2f} mm, "
      f"tensions {np.min(log['tension']):.1f} … {np.max(log['tension']):.1f} N")
