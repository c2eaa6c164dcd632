"""The trapezoidal straight-line planner (paper §III-A): limits, exactness, zero-order hold."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cdprfollow.errors import ModelError
from cdprfollow.model.spatial import is_rotation, make_pose, rotation_about
from cdprfollow.control.trajectory import (
    StraightLineTrajectory,
    TrapezoidalProfile,
    Waypoint,
    target_pose_from_tag,
)

# Round-off of the profile's closed forms: a few ulps of the largest quantity involved.
EPS = 1e-12

profiles = st.builds(
    TrapezoidalProfile,
    distance=st.floats(0.0, 5.0),
    v_max=st.floats(1e-3, 1.0),
    a_max=st.floats(1e-3, 2.0),
)


# ---------------------------------------------------------------------------- profile


def test_trapezoid_closed_form() -> None:
    # D = 0.4 m, v = 0.04 m/s, a = 0.04 m/s²: 1 s up, 9 s cruise, 1 s down.
    p = TrapezoidalProfile(0.4, 0.04, 0.04)
    assert not p.is_triangular
    assert p.duration == pytest.approx(11.0, abs=EPS)
    assert p.position(1.0) == pytest.approx(0.02, abs=EPS)
    assert p.position(5.5) == pytest.approx(0.2, abs=EPS)
    assert p.velocity(5.5) == pytest.approx(0.04, abs=EPS)
    assert p.position(10.0) == pytest.approx(0.38, abs=EPS)
    assert p.position(p.duration) == 0.4  # exact, not approximately
    assert p.position(-1.0) == 0.0 and p.position(100.0) == 0.4
    assert p.velocity(-1.0) == 0.0 and p.velocity(100.0) == 0.0


def test_triangular_when_short() -> None:
    # D = 0.01 < v²/a = 0.04: peak speed √(a D) = 0.02 m/s, duration 2√(D/a) = 1 s.
    p = TrapezoidalProfile(0.01, 0.04, 0.04)
    assert p.is_triangular
    assert p.peak_velocity == pytest.approx(0.02, abs=EPS)
    assert p.duration == pytest.approx(1.0, abs=EPS)
    assert p.velocity(0.5) == pytest.approx(0.02, abs=EPS)
    assert p.position(0.5) == pytest.approx(0.005, abs=EPS)
    assert p.position(p.duration) == 0.01


def test_exactly_reaching_v_max_has_no_cruise() -> None:
    p = TrapezoidalProfile(0.04, 0.04, 0.04)  # D = v²/a
    assert p.duration == pytest.approx(2.0, abs=EPS)
    assert p.peak_velocity == pytest.approx(0.04, abs=EPS)


def test_zero_distance() -> None:
    p = TrapezoidalProfile(0.0, 0.1, 0.1)
    assert p.duration == 0.0
    assert p.position(0.0) == 0.0 and p.position(1.0) == 0.0
    assert p.velocity(0.0) == 0.0


@given(profiles)
@settings(max_examples=150, deadline=None)
def test_profile_limits_continuity_and_total(p: TrapezoidalProfile) -> None:
    t = np.linspace(-0.1 * p.duration - 1e-3, 1.1 * p.duration + 1e-3, 801)
    s = np.array([p.position(x) for x in t])
    v = np.array([p.velocity(x) for x in t])
    scale = max(p.distance, p.v_max, 1.0)
    # Total distance exact, range respected, monotone.
    assert p.position(p.duration) == p.distance
    assert np.all(s >= 0.0) and np.all(s <= p.distance)
    assert np.all(np.diff(s) >= -EPS * scale)
    # Speed limit.
    assert np.all(v >= 0.0) and np.all(v <= p.v_max * (1.0 + EPS))
    # Velocity is the derivative of position and is continuous (Lipschitz with constant
    # a_max): central differences of s match v to O(a_max h), and |Δv| ≤ a_max |Δt|.
    h = 1e-6 * max(p.duration, 1e-3)
    for x in np.linspace(0.0, p.duration, 23):
        fd = (p.position(x + h) - p.position(x - h)) / (2.0 * h)
        assert fd == pytest.approx(p.velocity(x), abs=p.a_max * h + 1e-6 * scale)
    dt = np.diff(t)
    assert np.all(np.abs(np.diff(v)) <= p.a_max * dt * (1.0 + 1e-9) + EPS * scale)
    # Acceleration limit: the reported acceleration and the one seen in v.
    assert all(abs(p.acceleration(x)) <= p.a_max for x in t)


@given(profiles)
@settings(max_examples=100, deadline=None)
def test_duration_is_minimal_for_the_limits(p: TrapezoidalProfile) -> None:
    # Under |v| ≤ v_max, |a| ≤ a_max, rest to rest, D needs at least max(2√(D/a), D/v + v/a)
    # when D ≥ v²/a, else 2√(D/a); the profile achieves exactly that bound.
    d, v, a = p.distance, p.v_max, p.a_max
    bound = d / v + v / a if d * a >= v * v else 2.0 * math.sqrt(d / a)
    if d == 0.0:
        bound = 0.0
    assert p.duration == pytest.approx(bound, rel=1e-12, abs=1e-15)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"distance": -0.1, "v_max": 1.0, "a_max": 1.0}, "distance"),
        ({"distance": math.nan, "v_max": 1.0, "a_max": 1.0}, "distance"),
        ({"distance": 1.0, "v_max": 0.0, "a_max": 1.0}, "v_max"),
        ({"distance": 1.0, "v_max": math.inf, "a_max": 1.0}, "v_max"),
        ({"distance": 1.0, "v_max": 1.0, "a_max": -2.0}, "a_max"),
        ({"distance": 1.0, "v_max": 1.0, "a_max": "fast"}, "a_max"),
    ],
)
def test_profile_validation(kwargs: dict, field: str) -> None:
    with pytest.raises(ModelError, match=field):
        TrapezoidalProfile(**kwargs)


# ---------------------------------------------------------------------------- straight line

START = np.array([0.6, 0.27, 0.2])
GOAL = np.array([0.6, 0.65, 0.27])
ROT = np.diag([1.0, -1.0, -1.0]) @ rotation_about([1.0, 0.0, 0.0], 0.3)


def make_line(**kw: object) -> StraightLineTrajectory:
    args = {"start_position": START, "goal_position": GOAL, "rotation": ROT, "v_max": 0.04,
            "a_max": 0.04, "start_time": 8.0, "waypoint_period": 0.1}
    args.update(kw)
    return StraightLineTrajectory(**args)  # type: ignore[arg-type]


def test_waypoints_lie_on_the_line_with_constant_rotation() -> None:
    traj = make_line()
    direction = (GOAL - START) / np.linalg.norm(GOAL - START)
    assert traj.length == pytest.approx(np.linalg.norm(GOAL - START), abs=EPS)
    for wp in traj.waypoints():
        offset = wp.position - START
        # On the segment: no component off the line, abscissa within [0, L].
        np.testing.assert_allclose(offset - (offset @ direction) * direction, 0.0, atol=EPS)
        assert -EPS <= offset @ direction <= traj.length + EPS
        # Velocity along the line, within the limit.
        np.testing.assert_allclose(np.cross(wp.velocity, direction), 0.0, atol=EPS)
        assert np.linalg.norm(wp.velocity) <= 0.04 + EPS
        np.testing.assert_array_equal(wp.rotation, ROT)
        assert is_rotation(wp.pose[:3, :3])


def test_zero_order_hold_every_period() -> None:
    traj = make_line()
    t0, period = traj.start_time, traj.waypoint_period
    for k in (0, 1, 7, 42):
        issued = traj.waypoint(t0 + k * period)
        assert issued.time == pytest.approx(t0 + k * period, abs=EPS)
        expected = START + (GOAL - START) / traj.length * traj.profile.position(k * period)
        np.testing.assert_allclose(issued.position, expected, atol=EPS)
        # Held until the next waypoint, then replaced.
        for frac in (0.25, 0.5, 0.999):
            held = traj.waypoint(t0 + (k + frac) * period)
            np.testing.assert_array_equal(held.position, issued.position)
            assert held.time == issued.time
        nxt = traj.waypoint(t0 + (k + 1) * period)
        assert nxt.time == pytest.approx(issued.time + period, abs=EPS)
        assert np.linalg.norm(nxt.position - issued.position) > 0.0


def test_waypoint_times_computed_as_multiples_are_not_one_period_late() -> None:
    # 0.3 / 0.1 = 2.9999999999999996 in floating point: t = 3·0.1 must hold waypoint 3.
    traj = make_line(start_time=0.0)
    for k in range(1, 60):
        assert traj.waypoint(k * 0.1).time == pytest.approx(k * 0.1, abs=EPS)


def test_before_start_and_after_end() -> None:
    traj = make_line()
    before = traj.waypoint(traj.start_time - 3.0)
    np.testing.assert_array_equal(before.position, START)
    np.testing.assert_array_equal(before.velocity, np.zeros(3))
    for t in (traj.end_time, traj.end_time + 0.05, traj.end_time + 100.0):
        wp = traj.waypoint(t)
        np.testing.assert_array_equal(wp.position, GOAL)  # exactly the goal
        np.testing.assert_array_equal(wp.velocity, np.zeros(3))
    last = traj.waypoints()[-1]
    np.testing.assert_array_equal(last.position, GOAL)
    assert last.time == traj.end_time
    # Just before the end, the last grid waypoint is still held.
    before_end = traj.waypoint(traj.end_time - 1e-6)
    assert before_end.time < traj.end_time
    assert traj.end_time - before_end.time <= traj.waypoint_period
    assert traj.n_waypoints == len(traj.waypoints())


def test_feed_forward_velocity_is_the_profile_speed() -> None:
    traj = make_line()
    direction = (GOAL - START) / traj.length
    for k in range(traj.n_waypoints - 1):
        wp = traj.waypoint(traj.start_time + k * traj.waypoint_period)
        np.testing.assert_allclose(
            wp.velocity, direction * traj.profile.velocity(k * traj.waypoint_period), atol=EPS
        )
    # Summing the held feed-forward over the grid waypoints is a left Riemann sum of
    # ∫ṡ dt = L: each ramp is off by at most ½ v_max · period (a linear piece's left sum), so
    # the total is within v_max · period.
    total = sum(np.linalg.norm(w.velocity) for w in traj.waypoints()) * traj.waypoint_period
    assert total == pytest.approx(traj.length, abs=0.04 * traj.waypoint_period)


def test_zero_length_path() -> None:
    traj = make_line(goal_position=START)
    assert traj.length == 0.0 and traj.duration == 0.0 and traj.end_time == traj.start_time
    assert traj.n_waypoints == 1
    for t in (traj.start_time - 1.0, traj.start_time, traj.start_time + 5.0):
        wp = traj.waypoint(t)
        np.testing.assert_array_equal(wp.position, START)
        np.testing.assert_array_equal(wp.velocity, np.zeros(3))


def test_triangular_line() -> None:
    traj = make_line(goal_position=START + np.array([0.0, 0.01, 0.0]))
    assert traj.profile.is_triangular
    np.testing.assert_array_equal(traj.waypoint(traj.end_time).position,
                                  START + np.array([0.0, 0.01, 0.0]))


def test_waypoints_are_read_only() -> None:
    wp = make_line().waypoint(9.0)
    assert isinstance(wp, Waypoint)
    with pytest.raises(ValueError):
        wp.position[0] = 1.0
    with pytest.raises(ValueError):
        wp.rotation[0, 0] = 1.0


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"v_max": 0.0}, "v_max"),
        ({"a_max": math.nan}, "a_max"),
        ({"waypoint_period": 0.0}, "waypoint_period"),
        ({"waypoint_period": -0.1}, "waypoint_period"),
        ({"start_time": math.inf}, "start_time"),
        ({"start_position": [0.0, 1.0]}, "start_position"),
        ({"goal_position": [0.0, math.nan, 1.0]}, "goal_position"),
        ({"rotation": np.eye(3) * 2.0}, "rotation"),
    ],
)
def test_line_validation(kwargs: dict, field: str) -> None:
    with pytest.raises(ModelError, match=field):
        make_line(**kwargs)


def test_waypoint_time_must_be_finite() -> None:
    with pytest.raises(ModelError, match="t \\(s\\)"):
        make_line().waypoint(math.nan)


# ---------------------------------------------------------------------------- s* from a tag


def test_target_pose_from_a_level_tag_is_the_upright_platform() -> None:
    tag = make_pose(np.eye(3), [0.6, 0.65, 0.0])
    target = target_pose_from_tag(tag, 0.2)
    np.testing.assert_allclose(target[:3, 3], [0.6, 0.65, 0.2], atol=EPS)
    np.testing.assert_allclose(target[:3, :3], np.diag([1.0, -1.0, -1.0]), atol=EPS)


@given(st.floats(-np.pi, np.pi), st.floats(-1.0, 1.0), st.floats(0.0, 0.5))
@settings(max_examples=100, deadline=None)
def test_target_pose_axes(angle: float, yaw: float, standoff: float) -> None:
    r = rotation_about([1.0, 0.2, -0.3], angle) @ rotation_about([0.0, 0.0, 1.0], yaw)
    tag = make_pose(r, [0.1, 0.2, 0.3])
    target = target_pose_from_tag(tag, standoff)
    assert is_rotation(target[:3, :3])
    np.testing.assert_allclose(target[:3, 2], -r[:, 2], atol=EPS)  # z_p = −z_tag
    np.testing.assert_allclose(target[:3, 0], r[:, 0], atol=EPS)  # x_p = x_tag
    np.testing.assert_allclose(target[:3, 3], tag[:3, 3] + standoff * r[:, 2], atol=EPS)
    # The platform's sensor beams (z_p) hit the tag origin after `standoff`.
    np.testing.assert_allclose(target[:3, 3] + standoff * target[:3, 2], tag[:3, 3], atol=EPS)


def test_target_pose_validation() -> None:
    with pytest.raises(ModelError, match="tag_pose"):
        target_pose_from_tag(np.eye(3), 0.2)
    with pytest.raises(ModelError, match="standoff"):
        target_pose_from_tag(np.eye(4), -0.2)
