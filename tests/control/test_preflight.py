"""Pre-flight: the planned line is checked for tension feasibility before the platform moves."""

from __future__ import annotations

import numpy as np
import pytest

from cdprfollow.errors import InfeasibleError, ModelError
from cdprfollow.study.build import build_experiment, nominal_robot
from cdprfollow.study.log import PHASES
from cdprfollow.control.preflight import check_line, line_waypoints, require_line
from cdprfollow.study.scenario import load_scenario
from cdprfollow.study.experiment import simulate

LEVEL = np.diag([1.0, -1.0, -1.0])
START = np.array([0.6, 0.35, 0.2])
GOAL = np.array([0.6, 0.67, 0.25])


@pytest.fixture(scope="module")
def robot():
    return nominal_robot(load_scenario("acrobot"))


def test_waypoints_cover_the_line() -> None:
    pts = line_waypoints(START, GOAL, 0.1)
    np.testing.assert_allclose(pts[0], START)
    np.testing.assert_allclose(pts[-1], GOAL)
    assert np.linalg.norm(np.diff(pts, axis=0), axis=1).max() <= 0.1 + 1e-12
    assert line_waypoints(START, START, 0.1).shape == (2, 3)


def test_the_papers_line_is_feasible(robot) -> None:
    res = check_line(robot, START, GOAL, LEVEL, tension_margin=2.0, position_margin=0.05)
    assert res.feasible and res.worst_margin >= 2.0
    assert res.checked == len(line_waypoints(START, GOAL, 0.1)) * 7
    # the worst margin is the smallest LP margin over the checked poses
    direct = min(robot.tension_feasibility(np.block([[LEVEL, p[:, None]], [0, 0, 0, 1]])).margin
                 for p in line_waypoints(START, GOAL, 0.1))
    assert res.worst_margin <= direct + 1e-9


def test_an_infeasible_line_names_the_waypoint_and_the_cables(robot) -> None:
    goal = np.array([0.6, 1.6, 0.25])  # far outside the frame towards +y
    res = check_line(robot, START, goal, LEVEL, tension_margin=2.0)
    assert not res.feasible
    assert res.message.startswith("waypoint ") and "binding cables" in res.message
    assert "(low)" in res.message or "(high)" in res.message
    with pytest.raises(InfeasibleError, match="pre-flight: waypoint"):
        require_line(robot, START, goal, LEVEL, tension_margin=2.0)


def test_bad_arguments(robot) -> None:
    with pytest.raises(ModelError, match="spacing"):
        check_line(robot, START, GOAL, LEVEL, tension_margin=2.0, spacing=0.0)
    with pytest.raises(ModelError, match="position_margin"):
        check_line(robot, START, GOAL, LEVEL, tension_margin=2.0, position_margin=-1.0)


def test_the_controller_refuses_an_infeasible_path_and_never_moves_along_it() -> None:
    """A tension margin no pose of this robot can give: the path is refused at its start."""
    exp = build_experiment(load_scenario("acrobot", ["robot.tension_margin=20"]))
    log = simulate(exp.world, exp.controller, 12.0, exp.rates)
    events = exp.controller.events
    assert [e.kind for e in events] == ["preflight"]
    assert events[0].time == pytest.approx(8.0)
    assert "waypoint 1 of" in events[0].message and "binding cables" in events[0].message
    t, phase = log["t"], log["phase"]
    assert (phase[t >= 8.0] == PHASES["fault"]).all()
    assert exp.controller.trajectory is None
    cfg = exp.controller.config
    steps = np.abs(np.diff(log["u"], axis=0)).max(axis=1)
    assert steps.max() <= cfg.max_cable_acceleration * cfg.period + 1e-12
    assert np.abs(log["u"][t > 9.0]).max() == 0.0


def test_an_unsettled_start_is_delayed_then_refused() -> None:
    """Distance errors above the start tolerance: the start is delayed, then refused."""
    exp = build_experiment(load_scenario("acrobot", ["safety.start_tolerance=1e-6",
                                                     "safety.start_timeout=1.0",
                                                     "simulation.duration=12"]))
    simulate(exp.world, exp.controller, 12.0, exp.rates)
    kinds = [e.kind for e in exp.controller.events]
    assert kinds == ["start_delayed", "preflight"]
    assert exp.controller.events[1].time == pytest.approx(9.1)
    assert "not consistent" in exp.controller.events[1].message



@pytest.mark.parametrize("seed", range(6))
def test_vertex_enumeration_equals_the_lp(robot, seed: int) -> None:
    """The vertex enumeration of Cdpr.tension_feasibility gives HiGHS's margin, over random
    poses of the workspace, and tensions that balance the weight within the margin."""
    from scipy.optimize import linprog

    from cdprfollow.model import spatial
    from cdprfollow.model.cdpr import vertex_tension_margin

    rng = np.random.default_rng(seed)
    for _ in range(20):
        p = np.array([0.6, 0.5, 0.3]) + rng.uniform(-0.5, 0.5, 3) * [1.0, 1.0, 0.4]
        r = LEVEL @ spatial.so3_exp(rng.normal(0.0, 0.2, 3))
        pose = spatial.make_pose(r, p)
        a, g = robot.jacobian(pose), robot.gravity_wrench(pose)
        m = a.shape[0]
        cost = np.zeros(m + 1)
        cost[-1] = -1.0
        eye, ones = np.eye(m), np.ones((m, 1))
        lp = linprog(cost, A_ub=np.vstack([np.hstack([eye, ones]), np.hstack([-eye, ones])]),
                     b_ub=np.concatenate([np.full(m, robot.tension_max),
                                          np.full(m, -robot.tension_min)]),
                     A_eq=np.hstack([a.T, np.zeros((6, 1))]), b_eq=g,
                     bounds=[(None, None)] * (m + 1), method="highs")
        fast = vertex_tension_margin(a, g, robot.tension_min, robot.tension_max)
        assert fast is not None
        margin, tensions = fast
        assert margin == pytest.approx(lp.x[-1], abs=1e-6)
        np.testing.assert_allclose(a.T @ tensions, g, atol=1e-9)
        assert tensions.min() >= robot.tension_min + margin - 1e-9
        assert tensions.max() <= robot.tension_max - margin + 1e-9
