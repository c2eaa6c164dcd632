"""The CDPR model: geometry, kinematics (eq. 13–14), statics and elastic equilibrium.

Tolerances are derived in place from the numbers that bound them (step h, machine epsilon,
cable stiffness, solver tolerance), never tuned to pass.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize

from cdprfollow.model import spatial as sp
from cdprfollow.model.cdpr import Cdpr, TensionFeasibility
from cdprfollow.errors import ConvergenceError, InfeasibleError, ModelError
from cdprfollow.model.robots import (
    ACROBOT_CASPR_PLATFORM_POINTS,
    ACROBOT_EXIT_POINTS,
    acrobot,
    caspr_to_platform,
)

EPS = np.finfo(float).eps
LEVEL = np.diag([1.0, -1.0, -1.0])  # ʷR_p of the level platform (z_p down)
H = 1e-6  # finite-difference step (m, rad)


@pytest.fixture(scope="module")
def robot() -> Cdpr:
    return acrobot()


def level_pose(x: float = 0.6, y: float = 0.57, z: float = 0.45) -> np.ndarray:
    return sp.make_pose(LEVEL, [x, y, z])


def random_pose(rng: np.random.Generator, max_angle: float = 0.15) -> np.ndarray:
    """A pose in the central workspace: x, y in 0.4–0.75 m, z in 0.3–0.55 m, tilt ≲ 9°."""
    p = rng.uniform([0.4, 0.4, 0.3], [0.75, 0.75, 0.55])
    w = rng.normal(size=3)
    w *= rng.uniform(0.0, max_angle) / np.linalg.norm(w)
    return sp.make_pose(sp.so3_exp(w) @ LEVEL, p)


def feasible_poses(robot: Cdpr, n: int, seed: int, margin: float = 1.0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out: list[np.ndarray] = []
    while len(out) < n:
        t = random_pose(rng)
        if robot.tension_feasibility(t).margin >= margin:
            out.append(t)
    return out


def perturb(pose: np.ndarray, rng: np.random.Generator, lin: float, ang: float) -> np.ndarray:
    return sp.integrate_twist(pose, np.concatenate([rng.normal(size=3) * lin,
                                                    rng.normal(size=3) * ang]), 1.0)


# ----------------------------------------------------------------------------- the robot


def test_acrobot_keeps_caspr_exit_points_and_crossing_pattern(robot: Cdpr) -> None:
    np.testing.assert_array_equal(robot.exit_points, ACROBOT_EXIT_POINTS)
    b = robot.anchors
    top = np.isclose(b[:, 2], -0.15)
    bottom = np.isclose(b[:, 2], 0.0)
    assert top.tolist() == [True, False, True, False, True, False, True, False]
    assert np.all(top | bottom)
    # On the 0.18 × 0.18 m platform; CASPR's y = 0.354 lies 4 mm past its 0.35 m platform,
    # which the linear map carries to |y_p| = 0.0921 m.
    assert np.all(np.abs(b[:, 0]) <= 0.09 + 1e-12)
    assert np.all(np.abs(b[:, 1]) <= (0.354 / 0.35 - 0.5) * 0.18 + 1e-12)
    # Cable 1: CASPR (0.306, 0.000, top) → x across the platform, y_p = −y at the low-y edge.
    np.testing.assert_allclose(b[0], [(0.306 / 0.33 - 0.5) * 0.18, 0.09, -0.15])
    # The map keeps each point on its side of the platform centre (the crossing pattern).
    caspr = ACROBOT_CASPR_PLATFORM_POINTS
    assert np.array_equal(np.sign(b[:, 0]), np.sign(caspr[:, 0] - 0.165))
    assert np.array_equal(np.sign(b[:, 1]), -np.sign(caspr[:, 1] - 0.175))
    np.testing.assert_array_equal(caspr_to_platform(caspr), b)
    assert robot.mass == 2.5 and np.all(robot.stiffness == 20000.0)
    np.testing.assert_allclose(robot.center_of_mass, [0.0, 0.0, -0.075])


def test_level_pose_is_wrench_feasible_and_margin_obeys_vertical_balance(robot: Cdpr) -> None:
    pose = level_pose()
    feas = robot.tension_feasibility(pose)
    assert feas.feasible and feas.margin > 0.0
    # All exit points are above the platform, so Σ t_i (−u_i)·z_w = m g: with every
    # t_i ≥ s this bounds the margin by m g / Σ (−u_i·z_w).
    _, u_w = robot.cable_vectors(pose)
    assert feas.margin <= robot.weight / np.sum(-u_w[:, 2]) + 1e-7


# ----------------------------------------------------------------------------- validation


def _kwargs(**over: object) -> dict:
    base = dict(
        exit_points=ACROBOT_EXIT_POINTS,
        anchors=caspr_to_platform(ACROBOT_CASPR_PLATFORM_POINTS),
        mass=2.5,
        center_of_mass=np.zeros(3),
        stiffness=2e4,
    )
    base.update(over)
    return base


def test_shared_exit_points_are_allowed_with_a_note(caplog: pytest.LogCaptureFixture) -> None:
    """Published models give a pair of cables one corner pulley: A stays full rank."""
    import logging

    from cdprfollow.model.cdpr import shared_exit_points

    a = ACROBOT_EXIT_POINTS.copy()
    a[7] = a[0]  # cables 1 and 8 leave from one point
    with caplog.at_level(logging.INFO, logger="cdprfollow.model.cdpr"):
        robot = Cdpr(**_kwargs(exit_points=a))
    assert shared_exit_points(a) == [(1, 8)]
    assert "cables 1&8 share an exit point" in caplog.text
    pose = np.eye(4)
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])
    pose[:3, 3] = [0.6, 0.57, 0.45]
    assert np.linalg.matrix_rank(robot.jacobian(pose)) == 6


@pytest.mark.parametrize(
    ("override", "match"),
    [
        (dict(exit_points=np.zeros((8, 2))), "exit_points: expected shape"),
        (dict(exit_points=ACROBOT_EXIT_POINTS[:5],
              anchors=caspr_to_platform(ACROBOT_CASPR_PLATFORM_POINTS)[:5]), "at least 6"),
        (dict(anchors=caspr_to_platform(ACROBOT_CASPR_PLATFORM_POINTS)[:7]), "one anchor per"),
        (dict(exit_points=np.where(np.eye(8, 3, dtype=bool), np.nan, ACROBOT_EXIT_POINTS)),
         "finite"),
        (dict(anchors=np.vstack([caspr_to_platform(ACROBOT_CASPR_PLATFORM_POINTS)[:7],
                                 caspr_to_platform(ACROBOT_CASPR_PLATFORM_POINTS)[2:3]])),
         "anchors: cables 3 and 8 share"),
        (dict(mass=0.0), "mass"),
        (dict(mass=float("inf")), "mass"),
        (dict(center_of_mass=[0.0, 0.0]), "center_of_mass"),
        (dict(stiffness=-1.0), "stiffness"),
        (dict(stiffness=np.ones(7)), r"stiffness: expected a scalar or shape \(8,\)"),
        (dict(tension_min=-1.0), "tension_min"),
        (dict(tension_min=80.0, tension_max=80.0), "tension_min < tension_max"),
        (dict(gravity=[0.0, 0.0]), "gravity"),
    ],
)
def test_invalid_models_raise_model_error(override: dict, match: str) -> None:
    with pytest.raises(ModelError, match=match):
        Cdpr(**_kwargs(**override))


def test_arrays_are_read_only_copies_and_stiffness_broadcasts() -> None:
    exits = ACROBOT_EXIT_POINTS.copy()
    model = Cdpr(**_kwargs(exit_points=exits))
    exits[0, 0] = 99.0
    assert model.exit_points[0, 0] == 0.095
    for arr in (model.exit_points, model.anchors, model.center_of_mass, model.stiffness,
                model.gravity):
        assert arr.dtype == float and not arr.flags.writeable
    assert model.stiffness.shape == (8,) and np.all(model.stiffness == 2e4)
    np.testing.assert_array_equal(model.gravity, [0.0, 0.0, -9.81])


def test_bad_pose_and_lengths_are_rejected(robot: Cdpr) -> None:
    with pytest.raises(ModelError, match="4×4"):
        robot.jacobian(np.eye(3))
    skewed = level_pose()
    skewed[:3, :3] *= 1.01
    with pytest.raises(ModelError, match="rotation"):
        robot.inverse_kinematics(skewed)
    mirrored = level_pose()
    mirrored[:3, :3] = np.diag([1.0, 1.0, -1.0])
    with pytest.raises(ModelError, match="det"):
        robot.inverse_kinematics(mirrored)
    with pytest.raises(ModelError, match="unstretched_lengths"):
        robot.elastic_equilibrium(np.ones(7), level_pose())
    with pytest.raises(ModelError, match="unstretched_lengths must be > 0"):
        robot.elastic_equilibrium(-np.ones(8), level_pose())
    with pytest.raises(ModelError, match="tensions must be ≥ 0"):
        robot.unstretched_for(level_pose(), -np.ones(8))
    with pytest.raises(ModelError, match="lengths"):
        robot.forward_kinematics(np.full(8, np.nan), level_pose())


# ----------------------------------------------------------------------------- kinematics


def test_cable_vectors_are_straight_lines_from_exit_points_to_anchors(robot: Cdpr) -> None:
    rng = np.random.default_rng(0)
    for _ in range(5):
        pose = random_pose(rng)
        lengths, u_w = robot.cable_vectors(pose)
        anchors_w = pose[:3, 3] + robot.anchors @ pose[:3, :3].T
        vec = anchors_w - robot.exit_points
        np.testing.assert_allclose(lengths, np.linalg.norm(vec, axis=1), rtol=0, atol=1e-15)
        np.testing.assert_allclose(u_w * lengths[:, None], vec, rtol=0, atol=1e-15)
        lengths_p, u_p = robot.inverse_kinematics(pose)
        np.testing.assert_array_equal(lengths_p, lengths)
        np.testing.assert_allclose(u_p, u_w @ pose[:3, :3], rtol=0, atol=1e-15)


def test_jacobian_rows_are_u_and_b_cross_u(robot: Cdpr) -> None:
    pose = random_pose(np.random.default_rng(1))
    a = robot.jacobian(pose)
    _, u = robot.inverse_kinematics(pose)
    np.testing.assert_allclose(a, np.hstack([u, np.cross(robot.anchors, u)]), atol=1e-15)


def test_jacobian_matches_central_differences(robot: Cdpr) -> None:
    # Central differences: truncation h²/6 |l'''| with |l'''| ≲ 3 (1 + ρ)³ / l_min² ≈ 60 m⁻²
    # (ρ ≈ 0.13 m platform radius, l_min ≈ 0.4 m) gives 1e-11; round-off eps·l/h ≈ 3e-10.
    tol = 1e-8
    rng = np.random.default_rng(2)
    for _ in range(6):
        pose = random_pose(rng, max_angle=0.5)
        a = robot.jacobian(pose)
        fd = np.empty_like(a)
        for j, e in enumerate(np.eye(6)):
            plus, _ = robot.inverse_kinematics(sp.integrate_twist(pose, e, H))
            minus, _ = robot.inverse_kinematics(sp.integrate_twist(pose, e, -H))
            fd[:, j] = (plus - minus) / (2 * H)
        np.testing.assert_allclose(a, fd, rtol=0, atol=tol)


@settings(max_examples=40, deadline=None)
@given(
    xyz=st.tuples(st.floats(0.3, 0.85), st.floats(0.3, 0.85), st.floats(0.2, 0.6)),
    rot=st.tuples(*[st.floats(-0.35, 0.35)] * 3),
    offset=st.tuples(*[st.floats(-0.02, 0.02)] * 6),
)
def test_forward_kinematics_inverts_inverse_kinematics(
    xyz: tuple, rot: tuple, offset: tuple
) -> None:
    robot = acrobot()
    pose = sp.make_pose(sp.so3_exp(rot) @ LEVEL, xyz)
    lengths, _ = robot.inverse_kinematics(pose)
    guess = sp.integrate_twist(pose, np.array(offset), 1.0)
    found = robot.forward_kinematics(lengths, guess)
    # Gauss–Newton converges quadratically on compatible lengths: the pose is exact to
    # round-off (eps · 1 m, amplified by cond(A) ≲ 1e2).
    np.testing.assert_allclose(found, pose, rtol=0, atol=1e-11)
    np.testing.assert_allclose(robot.inverse_kinematics(found)[0], lengths, rtol=0, atol=1e-12)


def test_forward_kinematics_of_incompatible_lengths_is_least_squares(robot: Cdpr) -> None:
    rng = np.random.default_rng(3)
    pose = random_pose(rng)
    lengths = robot.inverse_kinematics(pose)[0] + rng.normal(size=8) * 2e-3
    found = robot.forward_kinematics(lengths, pose)
    residual = robot.inverse_kinematics(found)[0] - lengths
    assert np.linalg.norm(residual) > 1e-4  # 8 lengths, 6 DoF: not all can be met
    # Stationarity of ½‖l(T) − L‖²: Aᵀ r = 0, to the step tolerance times ‖AᵀA‖ ≈ 10.
    a = robot.jacobian(found)
    assert np.linalg.norm(a.T @ residual) < 1e-9


def test_forward_kinematics_reports_non_convergence(robot: Cdpr) -> None:
    pose = level_pose()
    lengths, _ = robot.inverse_kinematics(pose)
    guess = sp.integrate_twist(pose, [0.05, -0.04, 0.03, 0.1, 0.0, 0.1], 1.0)
    with pytest.raises(ConvergenceError, match="residual"):
        robot.forward_kinematics(lengths, guess, max_iter=1)


# ----------------------------------------------------------------------------- statics


def test_wrench_matrix_is_the_cable_pull_on_the_platform(robot: Cdpr) -> None:
    rng = np.random.default_rng(4)
    pose = random_pose(rng)
    t = rng.uniform(0.0, 80.0, size=8)
    r, p = pose[:3, :3], pose[:3, 3]
    _, u_w = robot.cable_vectors(pose)
    forces_w = -t[:, None] * u_w  # each cable pulls its anchor towards its exit point
    anchors_w = p + robot.anchors @ r.T
    moment_w = np.cross(anchors_w - p, forces_w).sum(axis=0)
    expected = np.concatenate([r.T @ forces_w.sum(axis=0), r.T @ moment_w])
    w = robot.wrench_matrix(pose)
    np.testing.assert_allclose(w @ t, expected, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(w, -robot.jacobian(pose).T)


def test_gravity_wrench_is_the_weight_at_the_centre_of_mass(robot: Cdpr) -> None:
    pose = random_pose(np.random.default_rng(5), max_angle=0.6)
    r = pose[:3, :3]
    f_w = robot.mass * robot.gravity
    expected = np.concatenate([r.T @ f_w, r.T @ np.cross(r @ robot.center_of_mass, f_w)])
    np.testing.assert_allclose(robot.gravity_wrench(pose), expected, rtol=0, atol=1e-14)


def test_internal_tension_basis_spans_the_self_stress(robot: Cdpr) -> None:
    pose = random_pose(np.random.default_rng(6))
    n = robot.internal_tension_basis(pose)
    assert n.shape == (8, 2)
    np.testing.assert_allclose(n.T @ n, np.eye(2), atol=1e-14)
    np.testing.assert_allclose(robot.wrench_matrix(pose) @ n, 0.0, atol=1e-14)


def test_tension_distribution_balances_within_limits_and_is_optimal(robot: Cdpr) -> None:
    for pose in feasible_poses(robot, 4, seed=7):
        w, g = robot.wrench_matrix(pose), robot.gravity_wrench(pose)
        for reference in (None, np.full(8, 5.0)):
            t = robot.tension_distribution(pose, reference)
            ref = np.full(8, 40.0) if reference is None else reference
            assert np.linalg.norm(w @ t + g) < 1e-10 * robot.weight
            assert np.all(t >= robot.tension_min) and np.all(t <= robot.tension_max)
            # Cross-check the active-set projection with a general-purpose solver.
            res = minimize(
                lambda x: 0.5 * np.sum((x - ref) ** 2), t + 1.0, jac=lambda x: x - ref,
                method="SLSQP", bounds=[(robot.tension_min, robot.tension_max)] * 8,
                constraints=[{"type": "eq", "fun": lambda x: w @ x + g, "jac": lambda x: w}],
                options={"ftol": 1e-14, "maxiter": 500},
            )
            assert res.success
            cost = 0.5 * np.sum((t - ref) ** 2)
            assert cost <= res.fun + 1e-7 * max(1.0, res.fun)
        np.testing.assert_array_equal(
            robot.tension_distribution(pose), robot.tension_distribution(pose, np.full(8, 40.0))
        )


def test_tension_feasibility_margin_and_distribution(robot: Cdpr) -> None:
    pose = level_pose()
    feas = robot.tension_feasibility(pose)
    assert isinstance(feas, TensionFeasibility)
    t, s = feas.tensions, feas.margin
    w, g = robot.wrench_matrix(pose), robot.gravity_wrench(pose)
    # HiGHS' primal feasibility tolerance is 1e-7 (relative); tensions are tens of N.
    assert np.linalg.norm(w @ t + g) < 1e-6
    assert np.all(t >= robot.tension_min + s - 1e-6) and np.all(t <= robot.tension_max - s + 1e-6)
    assert robot.tension_feasibility(pose, margin=s - 0.01).feasible
    assert not robot.tension_feasibility(pose, margin=s + 0.01).feasible


def test_overweight_platform_is_infeasible() -> None:
    heavy = acrobot(mass=100.0)  # 981 N: more than 8 cables × 80 N can lift
    pose = level_pose()
    feas = heavy.tension_feasibility(pose)
    assert not feas.feasible and feas.margin < 0.0
    with pytest.raises(InfeasibleError, match="not wrench-feasible"):
        heavy.tension_distribution(pose)


# ----------------------------------------------------------------------------- elasticity


def test_elastic_tensions_pull_only(robot: Cdpr) -> None:
    pose = level_pose()
    lengths, _ = robot.inverse_kinematics(pose)
    l0 = lengths * np.array([0.999, 1.001] * 4)
    t = robot.elastic_tensions(pose, l0)
    expected = 2e4 * (lengths - l0) / l0
    np.testing.assert_allclose(t[::2], expected[::2], rtol=1e-12)
    np.testing.assert_array_equal(t[1::2], 0.0)


def _stiffness_fd(robot: Cdpr, pose: np.ndarray, l0: np.ndarray) -> np.ndarray:
    cols = []
    for e in np.eye(6):
        plus = robot.net_wrench(sp.integrate_twist(pose, e, H), l0)
        minus = robot.net_wrench(sp.integrate_twist(pose, e, -H), l0)
        cols.append(-(plus - minus) / (2 * H))
    return np.column_stack(cols)


@pytest.mark.parametrize("slack_cable", [None, 3])
def test_stiffness_matrix_matches_central_differences(robot: Cdpr, slack_cable: int | None) -> None:
    # Round-off of the wrench ≈ eps Σ EA ≈ 4e-11 N, over 2h: 4e-5 N/m; truncation
    # h²/6 |w'''| with |w'''| ≲ EA/L0 · 60 m⁻² ≈ 2e6: 3e-7. Stretches (≳ 1e-4 m) and the
    # slack gap (1 cm) are far wider than h, so no kink lies within ±h.
    tol = 1e-3
    rng = np.random.default_rng(8)
    for pose in feasible_poses(robot, 3, seed=9):
        t = robot.tension_distribution(pose, np.full(8, 20.0))
        l0 = robot.unstretched_for(pose, t)
        if slack_cable is not None:
            l0[slack_cable] += 0.01
        off = perturb(pose, rng, 1e-3, 1e-2)  # off equilibrium: K is not symmetric there
        k = robot.stiffness_matrix(off, l0)
        np.testing.assert_allclose(k, _stiffness_fd(robot, off, l0), rtol=0, atol=tol)


def test_stiffness_is_symmetric_positive_definite_at_equilibrium(robot: Cdpr) -> None:
    for pose in feasible_poses(robot, 3, seed=10):
        l0 = robot.unstretched_for(pose, robot.tension_distribution(pose))
        k = robot.stiffness_matrix(pose, l0)
        # The residual at the constructed equilibrium is round-off (≈1e-11 N), and K's
        # asymmetry is of the order of the residual times the lever arms.
        np.testing.assert_allclose(k, k.T, rtol=0, atol=1e-8)
        assert np.linalg.eigvalsh(0.5 * (k + k.T)).min() > 0.0


def _assert_balanced(robot: Cdpr, pose: np.ndarray, t: np.ndarray, l0: np.ndarray) -> None:
    """Equilibrium: forces and moments < 1e-6 N, N·m; tensions elastic, pull only."""
    # Two evaluations of t = EA/L0 (l − L0) differ by the round-off of l (a few eps · l)
    # times EA/L0.
    atol = 8 * EPS * float(np.max(robot.stiffness / l0 * l0.max()))
    np.testing.assert_allclose(t, robot.elastic_tensions(pose, l0), rtol=0, atol=atol)
    assert np.all(t >= 0.0)
    lengths, _ = robot.inverse_kinematics(pose)
    np.testing.assert_array_equal(t[lengths <= l0], 0.0)
    w = robot.wrench_matrix(pose) @ t + robot.gravity_wrench(pose)
    assert np.linalg.norm(w[:3]) < 1e-6 and np.linalg.norm(w[3:]) < 1e-6


def test_elastic_equilibrium_balances_random_feasible_states(robot: Cdpr) -> None:
    rng = np.random.default_rng(11)
    n_slack = 0
    for pose in feasible_poses(robot, 12, seed=12):
        t = robot.tension_distribution(pose, rng.uniform(0.0, 40.0, size=8))
        l0 = robot.unstretched_for(pose, t) + rng.normal(size=8) * 1e-3  # ±20 N of stretch
        found, tensions = robot.elastic_equilibrium(l0, perturb(pose, rng, 0.01, 0.03))
        _assert_balanced(robot, found, tensions, l0)
        n_slack += int(np.sum(tensions == 0.0))
    assert n_slack > 0  # the draw does exercise slack cables


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    length_noise=st.sampled_from([0.0, 1e-4, 1e-3, 3e-3]),
    start_offset=st.sampled_from([0.0, 1e-3, 1e-2]),
)
def test_elastic_equilibrium_property(seed: int, length_noise: float, start_offset: float) -> None:
    robot = acrobot()
    rng = np.random.default_rng(seed)
    pose = random_pose(rng)
    feas = robot.tension_feasibility(pose)
    if not feas.feasible:
        return
    l0 = robot.unstretched_for(pose, feas.tensions) + rng.normal(size=8) * length_noise
    found, tensions = robot.elastic_equilibrium(
        l0, perturb(pose, rng, start_offset, 3 * start_offset)
    )
    _assert_balanced(robot, found, tensions, l0)


def test_a_long_cable_goes_slack_and_carries_nothing(robot: Cdpr) -> None:
    pose = level_pose()
    t = robot.tension_distribution(pose)
    for i in range(8):
        l0 = robot.unstretched_for(pose, t)
        l0[i] += 0.1
        found, tensions = robot.elastic_equilibrium(l0, pose)
        assert tensions[i] == 0.0
        assert robot.inverse_kinematics(found)[0][i] < l0[i]
        _assert_balanced(robot, found, tensions, l0)


def test_unstretched_for_round_trips_through_elastic_equilibrium(robot: Cdpr) -> None:
    rng = np.random.default_rng(13)
    for pose in feasible_poses(robot, 4, seed=14):
        t = robot.tension_distribution(pose)
        l0 = robot.unstretched_for(pose, t)
        np.testing.assert_allclose(robot.elastic_tensions(pose, l0), t, rtol=1e-10, atol=1e-10)
        found, tensions = robot.elastic_equilibrium(l0, perturb(pose, rng, 5e-3, 2e-2))
        # Converged residual ≤ 1e-9 m g; the pose error is that over the softest stiffness.
        k = robot.stiffness_matrix(pose, l0)
        lam = np.linalg.eigvalsh(0.5 * (k + k.T)).min()
        tol = 10 * 1e-9 * robot.weight / lam
        np.testing.assert_allclose(found[:3, 3], pose[:3, 3], rtol=0, atol=max(tol, 1e-12))
        assert sp.angle_between(found[:3, 0], pose[:3, 0]) < max(tol / 0.1, 1e-9)
        np.testing.assert_allclose(tensions, t, rtol=0, atol=1e-6)


def test_very_stiff_cables_reach_the_rigid_forward_kinematics() -> None:
    stiff = acrobot(stiffness=1e9)
    rng = np.random.default_rng(15)
    for pose in feasible_poses(stiff, 3, seed=16):
        lengths, _ = stiff.inverse_kinematics(pose)
        start = perturb(pose, rng, 1e-3, 3e-3)
        found, tensions = stiff.elastic_equilibrium(lengths, start)
        rigid = stiff.forward_kinematics(lengths, start)
        # Stretch ≈ t L / EA ≲ 80 N · 1.2 m / 1e9 N ≈ 1e-7 m.
        np.testing.assert_allclose(found[:3, 3], rigid[:3, 3], rtol=0, atol=1e-6)
        assert np.linalg.norm(sp.so3_log(rigid[:3, :3].T @ found[:3, :3])) < 1e-5
        w = stiff.wrench_matrix(found) @ tensions + stiff.gravity_wrench(found)
        # Round-off floor with EA = 1e9: 16 eps (‖EA‖ + m g) ≈ 1e-5 N.
        assert np.linalg.norm(w) < 1e-4


def test_descending_ticks_where_every_cable_starts_slack(robot: Cdpr) -> None:
    pose = level_pose()
    l0 = robot.unstretched_for(pose, robot.tension_distribution(pose))
    current = pose
    for _ in range(10):  # 1 mm per tick on every cable, more than the ≈0.3 mm stretch
        l0 = l0 + 1e-3
        assert np.all(robot.inverse_kinematics(current)[0] < l0)  # all slack at the start
        current, tensions = robot.elastic_equilibrium(l0, current)
        _assert_balanced(robot, current, tensions, l0)
    assert current[2, 3] < pose[2, 3] - 5e-3


def test_cables_too_long_to_hold_the_platform_raise(robot: Cdpr) -> None:
    pose = level_pose()
    lengths, _ = robot.inverse_kinematics(pose)
    with pytest.raises(ConvergenceError, match="slack"):
        robot.elastic_equilibrium(3.0 * lengths, pose)
