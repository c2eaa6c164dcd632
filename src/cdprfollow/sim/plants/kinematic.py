"""Kinematic plant: rigid cables, the platform moves by exactly A⁺ l̇."""

from __future__ import annotations

import numpy as np

from cdprfollow.model import spatial
from cdprfollow.model.cdpr import Cdpr
from cdprfollow.sim.plants.base import Plant


class KinematicPlant(Plant):
    """The platform moves by ``v_p = A⁺ l̇`` with the *true* A at the *true* pose (eq. 13).

    The part of the command outside the range of the true A cannot be realised by rigid
    cables; it is dropped and its norm is recorded in :attr:`incompatibility` (with elastic
    cables it would stretch them against each other, see :class:`ElasticPlant`).

    Args:
        robot: the true robot.
        initial_pose: ʷT_p at t = 0.
    """

    def __init__(self, robot: Cdpr, initial_pose: np.ndarray) -> None:
        self.robot = robot
        self._pose = np.array(initial_pose, dtype=float)

    @property
    def pose(self) -> np.ndarray:
        return self._pose

    @property
    def tensions(self) -> np.ndarray:
        return np.full(self.robot.exit_points.shape[0], np.nan)

    def step(self, cable_velocity: np.ndarray, dt: float) -> None:
        u = np.asarray(cable_velocity, dtype=float)
        a = self.robot.jacobian(self._pose)
        twist, *_ = np.linalg.lstsq(a, u, rcond=None)
        self._last_command = u
        self._pose = spatial.integrate_twist(self._pose, twist, dt)
