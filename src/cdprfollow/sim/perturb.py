"""The true robot: the nominal model plus drawn manufacturing errors (truth, not belief).

The controller works with the robot as designed (the nominal :class:`Cdpr`); the simulated
plant is the robot as built, drawn here from the nominal one and the scenario's error
statistics (``robot.errors``, docs/scenario.md).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from cdprfollow.errors import ModelError
from cdprfollow.sim.rng import require_generator
from cdprfollow.model.cdpr import Cdpr


def perturbed_robot(
    nominal: Cdpr,
    rng: np.random.Generator,
    exit_point_std: float,
    anchor_std: float,
    stiffness_rel_std: float,
) -> Cdpr:
    """A copy of ``nominal`` with random geometric and stiffness errors (a "true" robot).

    Every coordinate of every exit point and anchor gets independent Gaussian noise of
    standard deviation ``exit_point_std`` / ``anchor_std`` (m); each EA is multiplied by a
    mean-one log-normal factor whose relative standard deviation is ``stiffness_rel_std``
    (so it stays positive). Mass, centre of mass, tension limits, gravity and the platform
    box are kept. Cable length offsets (winch zero errors) are not geometry and are not
    drawn here: the caller adds them to the commanded lengths.

    The draws are, in this order: the EA factors (m), the exit-point errors (m × 3), the
    anchor errors (m × 3): a seed fixes the robot.

    Args:
        nominal: the robot as designed.
        rng: random generator (``np.random.default_rng(seed)``).
        exit_point_std: σ of the exit-point errors (m).
        anchor_std: σ of the anchor errors (m).
        stiffness_rel_std: relative σ of EA (dimensionless, e.g. 0.05).

    Returns:
        A new :class:`Cdpr`.

    Raises:
        ModelError: ``rng`` not a numpy Generator, or a σ negative or not finite.
    """
    require_generator("perturbed_robot", rng)
    stds = {"exit_point_std": exit_point_std, "anchor_std": anchor_std,
            "stiffness_rel_std": stiffness_rel_std}
    for name, val in stds.items():
        if not (isinstance(val, (int, float, np.floating, np.integer))
                and math.isfinite(float(val)) and float(val) >= 0.0):
            raise ModelError(
                f"perturbed_robot: {name} must be a finite number ≥ 0, got {val!r}"
            )
    m = nominal.n_cables
    sigma = math.sqrt(math.log1p(float(stiffness_rel_std) ** 2))
    factor = np.exp(rng.normal(-0.5 * sigma * sigma, sigma, size=m)) if sigma > 0 else 1.0
    return dataclasses.replace(
        nominal,
        exit_points=nominal.exit_points + rng.normal(0.0, float(exit_point_std), size=(m, 3)),
        anchors=nominal.anchors + rng.normal(0.0, float(anchor_std), size=(m, 3)),
        stiffness=nominal.stiffness * factor,
    )
