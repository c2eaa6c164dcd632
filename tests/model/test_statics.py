"""Elastic statics on arrays (model.statics): derivatives, energy, equilibrium.

A 7-cable robot that is not ACROBOT (no preset), so the array functions are checked on their
own; tolerances are derived where they are set.
"""

from __future__ import annotations

import numpy as np
import pytest

from cdprfollow.errors import ModelError
from cdprfollow.model import spatial as sp
from cdprfollow.model import statics
from cdprfollow.model.cdpr import Cdpr

LEVEL = np.diag([1.0, -1.0, -1.0])
H = 1e-6  # finite-difference step (m, rad)


@pytest.fixture(scope="module")
def robot() -> Cdpr:
    """Seven cables from a 1.2 m ring of pulleys 1.2 m up to a 0.2 m platform."""
    ang = np.linspace(0.0, 2 * np.pi, 7, endpoint=False)
    exits = np.column_stack([0.6 + 0.6 * np.cos(ang), 0.6 + 0.6 * np.sin(ang), np.full(7, 1.2)])
    anchors = np.column_stack([0.1 * np.cos(ang + 0.4), -0.1 * np.sin(ang + 0.4),
                               np.where(np.arange(7) % 2 == 0, -0.12, 0.0)])
    return Cdpr(exits, anchors, mass=3.0, center_of_mass=[0.0, 0.01, -0.06],
                stiffness=np.linspace(1.5e4, 2.5e4, 7), tension_max=120.0)


@pytest.fixture(scope="module")
def model(robot: Cdpr) -> statics.ElasticModel:
    return statics.elastic_model(robot.exit_points, robot.anchors, robot.stiffness,
                                 robot.mass, robot.center_of_mass, robot.gravity)


def _state(robot: Cdpr, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A pose near the level centre and unstretched lengths giving 5–40 N (one cable slack)."""
    pose = sp.make_pose(sp.so3_exp(rng.normal(size=3) * 0.05) @ LEVEL,
                        [0.6, 0.6, 0.5] + rng.normal(size=3) * 0.02)
    lengths, _ = robot.inverse_kinematics(pose)
    l0 = lengths / (1.0 + rng.uniform(5.0, 40.0, 7) / robot.stiffness)
    l0[int(rng.integers(7))] = lengths.max() + 0.01  # slack by 1 cm ≫ h
    return pose, l0


def _twist(j: int, h: float) -> np.ndarray:
    e = np.zeros(6)
    e[j] = h
    return e


def test_stiffness_is_minus_the_derivative_of_the_net_wrench(robot: Cdpr,
                                                              model: statics.ElasticModel
                                                              ) -> None:
    # Round-off of w ≈ eps Σ EA ≈ 3e-11 N over 2h: 3e-5; truncation h² |w'''| ≲ 1e-6.
    rng = np.random.default_rng(1)
    for _ in range(5):
        pose, l0 = _state(robot, rng)
        k = statics.stiffness_matrix(model, pose, l0)
        fd = np.column_stack([
            -(statics.net_wrench(model, sp.exp_step(pose, _twist(j, H)), l0)
              - statics.net_wrench(model, sp.exp_step(pose, _twist(j, -H)), l0)) / (2 * H)
            for j in range(6)])
        np.testing.assert_allclose(k, fd, rtol=0, atol=1e-3)


def test_net_wrench_is_minus_the_gradient_of_the_energy(robot: Cdpr,
                                                        model: statics.ElasticModel) -> None:
    rng = np.random.default_rng(2)
    for _ in range(5):
        pose, l0 = _state(robot, rng)
        k = robot.stiffness / l0

        def v(p: np.ndarray) -> float:
            return statics.potential_energy(model, p, statics.evaluate(model, p, l0, k)[1])[0]

        w = statics.net_wrench(model, pose, l0)
        # V ≈ 10 J, round-off eps·10/2h ≈ 1e-9 N.
        grad = np.array([(v(sp.exp_step(pose, _twist(j, H)))
                          - v(sp.exp_step(pose, _twist(j, -H)))) / (2 * H) for j in range(6)])
        np.testing.assert_allclose(w, -grad, rtol=0, atol=1e-6)


def test_the_array_functions_are_the_methods(robot: Cdpr, model: statics.ElasticModel) -> None:
    pose, l0 = _state(robot, np.random.default_rng(3))
    lengths, _ = robot.inverse_kinematics(pose)
    t = statics.elastic_tensions(lengths, l0, robot.stiffness)
    np.testing.assert_array_equal(t, robot.elastic_tensions(pose, l0))
    assert np.sum(t == 0.0) == 1 and np.all(t >= 0.0)
    np.testing.assert_array_equal(statics.net_wrench(model, pose, l0),
                                  robot.net_wrench(pose, l0))
    np.testing.assert_array_equal(statics.stiffness_matrix(model, pose, l0),
                                  robot.stiffness_matrix(pose, l0))
    np.testing.assert_allclose(statics.unstretched_lengths(lengths, t, robot.stiffness)[t > 0],
                               l0[t > 0], rtol=4 * np.finfo(float).eps)


def test_elastic_equilibrium_balances_and_is_stable(robot: Cdpr,
                                                    model: statics.ElasticModel) -> None:
    rng = np.random.default_rng(4)
    for _ in range(5):
        pose, l0 = _state(robot, rng)
        start = sp.exp_step(pose, np.concatenate([rng.normal(size=3) * 0.01,
                                                  rng.normal(size=3) * 0.02]))
        eq, t = statics.elastic_equilibrium(model, l0, start)
        w = statics.net_wrench(model, eq, l0)
        # tol 1e-9 relative to m|g| ≈ 29 N (moment: times ρ ≈ 0.12 m).
        assert np.linalg.norm(w[:3]) <= 1e-9 * model.weight * (1 + 1e-9)
        assert np.linalg.norm(w[3:]) <= 1e-9 * model.weight * model.radius * (1 + 1e-9)
        lengths, _ = robot.inverse_kinematics(eq)
        # Two evaluations of l differ by a few eps · l, times EA/L0.
        atol = 8 * np.finfo(float).eps * float(np.max(robot.stiffness / l0 * lengths))
        np.testing.assert_allclose(t, statics.elastic_tensions(lengths, l0, robot.stiffness),
                                   rtol=0, atol=atol)
        k = statics.stiffness_matrix(model, eq, l0)
        assert np.linalg.eigvalsh(0.5 * (k + k.T)).min() > 0.0


def test_a_zero_length_cable_is_refused(robot: Cdpr, model: statics.ElasticModel) -> None:
    """Anchor 1 on its exit point: the direction is undefined, a ModelError, not NaN."""
    pose = sp.make_pose(LEVEL, robot.exit_points[0] - LEVEL @ robot.anchors[0])
    l0 = np.ones(7)
    with pytest.raises(ModelError, match="anchor 1 on its exit point"):
        statics.net_wrench(model, pose, l0)
    with pytest.raises(ModelError, match="anchor 1 on its exit point"):
        statics.stiffness_matrix(model, pose, l0)
