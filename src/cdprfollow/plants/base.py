"""The interface every plant implements."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from cdprfollow.cdpr import Cdpr


class Plant(ABC):
    """A simulated CDPR: true geometry, true state, moved by cable velocities.

    Attributes:
        robot: the *true* robot (differs from the controller's nominal model).
    """

    robot: Cdpr

    @property
    @abstractmethod
    def pose(self) -> np.ndarray:
        """True platform pose ʷT_p (4×4)."""

    @property
    @abstractmethod
    def tensions(self) -> np.ndarray:
        """True cable tensions (N), shape (m,); NaN where the plant has no tension model."""

    @property
    def cable_lengths(self) -> np.ndarray:
        """True geometric cable lengths (exit point to anchor, m), shape (m,)."""
        return self.robot.cable_vectors(self.pose)[0]

    @property
    def incompatibility(self) -> float:
        """Norm of the part of the last command outside the range of the true A (m/s)."""
        return self._incompatibility

    _incompatibility: float = 0.0

    @abstractmethod
    def step(self, cable_velocity: np.ndarray, dt: float) -> None:
        """Apply cable velocities (m/s, shape (m,)) for ``dt`` seconds."""

    def _record_incompatibility(self, cable_velocity: np.ndarray) -> None:
        a = self.robot.jacobian(self.pose)
        q, _ = np.linalg.qr(a)
        residual = cable_velocity - q @ (q.T @ cable_velocity)
        self._incompatibility = float(np.linalg.norm(residual))
