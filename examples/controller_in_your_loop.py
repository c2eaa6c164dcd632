"""The surface-following controller in your own loop.

Replace `read_sensors`, `read_camera` and `send_to_winches` with your robot's I/O; here they
are wired to the built-in simulator so that the script runs as it is:

    python examples/controller_in_your_loop.py
"""

from __future__ import annotations

import numpy as np

from cdprfollow.control.controller import ControllerConfig, Measurements, SurfaceFollowingController
from cdprfollow.study.build import build_experiment, mp_tag_mounting, nominal_robot
from cdprfollow.study.scenario import load_scenario
from cdprfollow.sim.world import world_tag_poses

scenario = load_scenario("acrobot")
world = build_experiment(scenario).world          # stands in for your robot

# What the controller needs to know about your robot: its nominal model, where the distance
# sensors are on the platform (F_p, z_p down), how the camera's tag is mounted on it.
robot = nominal_robot(scenario)
sensor_positions = np.array(scenario.sensors.positions)
controller = SurfaceFollowingController(robot, sensor_positions, mp_tag_mounting(scenario),
                                        ControllerConfig(path_start_time=2.0))


def read_sensors() -> np.ndarray:
    """Distances (m) along z_p; NaN where a sensor has no reading."""
    return world.sensors.measure(world.plant.pose, world.surface)


def read_camera() -> dict[str, np.ndarray]:
    """Tag poses in F_w (4×4) by name: 'mp' (the platform's), 'start', 'target'."""
    return world.camera.observe(world_tag_poses(world))


def send_to_winches(cable_velocity: np.ndarray, dt: float) -> None:
    world.plant.step(cable_velocity, dt)


dt = 1.0 / 30.0
for k in range(int(5.0 / dt)):   # 5 s: settled, on the path, before the crease
    out = controller.update(Measurements(time=k * dt, distances=read_sensors(),
                                         tags=read_camera()))
    send_to_winches(out.cable_velocity, dt)
print(f"after 5 s: phase {out.phase}, max |e1| = {np.max(np.abs(out.e1)) * 1e3:.2f} mm, "
      f"|l̇| ≤ {np.max(np.abs(out.cable_velocity)) * 1e3:.1f} mm/s")
