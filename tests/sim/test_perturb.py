"""The true robot drawn from the nominal one (sim.perturb): its error statistics."""

from __future__ import annotations

import numpy as np
import pytest

from cdprfollow.errors import ModelError
from cdprfollow.model.cdpr import Cdpr
from cdprfollow.model.robots import acrobot
from cdprfollow.sim.perturb import perturbed_robot


@pytest.fixture(scope="module")
def robot() -> Cdpr:
    return acrobot()


def test_perturbed_robot_draws_the_stated_statistics(robot: Cdpr) -> None:
    rng = np.random.default_rng(17)
    copies = [perturbed_robot(robot, rng, 2e-3, 1e-3, 0.05) for _ in range(200)]
    d_exit = np.stack([c.exit_points - robot.exit_points for c in copies]).ravel()
    d_anchor = np.stack([c.anchors - robot.anchors for c in copies]).ravel()
    ratio = np.stack([c.stiffness / robot.stiffness for c in copies]).ravel()
    # Sample std of n normal draws: relative standard error 1/√(2n); accept 5 of them.
    for sample, sigma in ((d_exit, 2e-3), (d_anchor, 1e-3), (ratio, 0.05)):
        rel = 5.0 / np.sqrt(2 * sample.size)
        assert abs(sample.std() / sigma - 1.0) < rel
    assert abs(ratio.mean() - 1.0) < 5 * 0.05 / np.sqrt(ratio.size)  # mean-one factor
    assert np.all(ratio > 0.0)
    c = copies[0]
    assert c.mass == robot.mass and np.array_equal(c.center_of_mass, robot.center_of_mass)
    assert c.platform_size == robot.platform_size
    assert perturbed_robot(robot, np.random.default_rng(0), 0.0, 0.0, 0.0) == robot
    assert perturbed_robot(robot, np.random.default_rng(1), 1e-3, 1e-3, 0.1) == \
        perturbed_robot(robot, np.random.default_rng(1), 1e-3, 1e-3, 0.1)
    with pytest.raises(ModelError, match="exit_point_std"):
        perturbed_robot(robot, rng, -1.0, 0.0, 0.0)
    with pytest.raises(ModelError, match="rng"):
        perturbed_robot(robot, 0, 0.0, 0.0, 0.0)  # type: ignore[arg-type]


def test_the_draws_keep_their_order(robot: Cdpr) -> None:
    """EA factors, then exit points, then anchors: a seed gives the same true robot."""
    rng = np.random.default_rng(3)
    sigma = np.sqrt(np.log1p(0.1 ** 2))
    factor = np.exp(rng.normal(-0.5 * sigma * sigma, sigma, size=8))
    exits = robot.exit_points + rng.normal(0.0, 2e-3, size=(8, 3))
    anchors = robot.anchors + rng.normal(0.0, 1e-3, size=(8, 3))
    true = perturbed_robot(robot, np.random.default_rng(3), 2e-3, 1e-3, 0.1)
    assert np.array_equal(true.stiffness, robot.stiffness * factor)
    assert np.array_equal(true.exit_points, exits)
    assert np.array_equal(true.anchors, anchors)
