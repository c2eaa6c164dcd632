"""Follow a surface of your own, given as a height map (a grid of heights, e.g. from a scan).

``cdprfollow.sim.surfaces.HeightMap`` interpolates the grid with a bicubic spline; the simulated
distance sensors cast their beams on it, the tags are stuck on it, and the controller follows
it without knowing it:

    python examples/surface_from_height_map.py
"""

from __future__ import annotations

import dataclasses

import numpy as np

from cdprfollow import HeightMap, load_scenario, simulate
from cdprfollow.study.build import build_experiment, tag_pose_on_surface

# 1. The height map (m): a floor with a smooth 6 cm bump across the path, on a 2 cm grid.
x = np.arange(0.2, 1.0001, 0.02)
y = np.arange(0.1, 1.0001, 0.02)
gx, gy = np.meshgrid(x, y, indexing="ij")
z = 0.06 * np.exp(-((gy - 0.55) / 0.08) ** 2)
surface = HeightMap(x, y, z)

# 2. The paper's experiment, on this surface: the tags are stuck on it, the beams hit it.
scenario = load_scenario("acrobot", ["simulation.duration=20"])
exp = build_experiment(scenario)
tags = {name: tag_pose_on_surface(surface, tag.xy, tag.yaw_deg)
        for name, tag in (("start", scenario.tags.start), ("target", scenario.tags.target))}
world = dataclasses.replace(exp.world, surface=surface, tag_poses=tags)
log = simulate(world, exp.controller, scenario.simulation.duration, exp.rates)

# 3. Over the bump, the platform keeps its distance (true beams on the true surface).
err = log["dist_err"] * 1e3
on_path = (log["t"] >= scenario.trajectory.start_time) & np.isfinite(err)
print(f"over the bump: true distance error within {np.min(err[on_path]):+.1f} … "
      f"{np.max(err[on_path]):+.1f} mm; at the end {err[np.isfinite(err)][-1]:+.2f} mm; "
      f"largest tilt {np.degrees(np.nanmax(log['tilt'][on_path])):.1f}°")
