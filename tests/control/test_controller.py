"""The controller: the paper's law as assembled from measurements, and the tension task."""

from __future__ import annotations

import numpy as np
import pytest

from cdprfollow.control import laws as control

from cdprfollow.model import spatial
from cdprfollow.control.controller import ControllerConfig, Measurements, SurfaceFollowingController
from cdprfollow.errors import ModelError
from cdprfollow.study.build import build_experiment, mp_tag_mounting, nominal_robot
from cdprfollow.study.scenario import load_scenario
from cdprfollow.sim.world import simulate, world_tag_poses


@pytest.fixture(scope="module")
def settled():
    """An experiment run for 9 s (the path has started), and one tick's measurements."""
    exp = build_experiment(load_scenario("acrobot"))
    simulate(exp.world, exp.controller, 9.0, exp.rates)
    w = exp.world
    meas = Measurements(time=9.0 + 1 / 30, distances=w.sensors.measure(w.plant.pose, w.surface),
                        tags=w.camera.observe(world_tag_poses(w)), tensions=w.plant.tensions,
                        cable_lengths=w.plant.winch_lengths)
    return exp, meas


def test_waits_for_measurements(default_scenario) -> None:
    s = default_scenario
    ctrl = SurfaceFollowingController(nominal_robot(s), np.array(s.sensors.positions),
                                      mp_tag_mounting(s))
    out = ctrl.update(Measurements(time=0.0, distances=np.full(3, np.nan)))
    assert out.phase == "waiting"
    np.testing.assert_array_equal(out.cable_velocity, np.zeros(8))


def test_rejects_wrong_number_of_distances(default_scenario) -> None:
    s = default_scenario
    ctrl = SurfaceFollowingController(nominal_robot(s), np.array(s.sensors.positions),
                                      mp_tag_mounting(s))
    with pytest.raises(ModelError, match="expected shape"):
        ctrl.update(Measurements(time=0.0, distances=np.zeros(4)))


def test_config_validates() -> None:
    with pytest.raises(ModelError, match="lambda1"):
        ControllerConfig(lambda1=-1.0)
    with pytest.raises(ModelError, match="law"):
        ControllerConfig(law="magic")  # type: ignore[arg-type]


def test_primary_task_is_exact_and_tension_task_equals_the_stack(settled) -> None:
    """Without saturation, J1 l̇ = −λ1 e1 (eq. 23), and the tension level added through
    N̂ (J3 N̂)⁺ equals control.stack_of_tasks with three levels."""
    exp, meas = settled
    ctrl = exp.controller
    import copy

    twin = copy.deepcopy(ctrl)
    twin.config = ControllerConfig(**{**twin.config.__dict__, "max_cable_velocity": 1e3,
                                      "max_cable_acceleration": 1e6})
    out = twin.update(meas)
    pose = twin.platform_pose_from_tag(meas.tags["mp"])
    a = twin.robot.jacobian(pose)
    a_pinv = control.truncated_pinv(a)
    j1 = twin.distance_task.jacobian(a_pinv)
    desired = spatial.make_pose(out.waypoint.rotation, out.waypoint.position)
    j2 = twin.pose_task.jacobian(a_pinv, pose, desired)
    cfg = twin.config
    np.testing.assert_allclose(j1 @ out.cable_velocity, -cfg.lambda1 * out.e1, atol=1e-9)
    # the same law through the recursive stack
    j3, e3 = twin.tension_task.jacobian, out.e3
    e2_eff = out.e2.copy()
    e2_eff[:3] -= out.waypoint.velocity / (cfg.lambda1 * cfg.gain_ratio)
    stack = control.stack_of_tasks(
        [j1, j2, j3],
        [-cfg.lambda1 * out.e1, -cfg.lambda1 * cfg.gain_ratio * e2_eff, -twin.tension_gain * e3])
    np.testing.assert_allclose(out.cable_velocity, stack, atol=1e-9)


def test_saturation_bounds_the_command(settled) -> None:
    exp, meas = settled
    import copy

    twin = copy.deepcopy(exp.controller)
    twin.config = ControllerConfig(**{**twin.config.__dict__, "max_cable_velocity": 1e-4})
    twin._previous = np.zeros(8)
    out = twin.update(meas)
    assert np.max(np.abs(out.cable_velocity)) <= 1e-4 + 1e-15
    assert out.saturation < 1.0


def test_acceleration_limit(settled) -> None:
    exp, meas = settled
    import copy

    twin = copy.deepcopy(exp.controller)
    twin._previous = np.full(8, 0.05)
    out = twin.update(meas)
    cfg = twin.config
    step = np.abs(out.cable_velocity - 0.05).max()
    assert step <= cfg.max_cable_acceleration * cfg.period + 1e-12


def test_plans_from_the_measured_tags(settled) -> None:
    """The path ends s* above the target tag *as the camera measured it*."""
    exp, _ = settled
    traj = exp.controller.trajectory
    assert traj is not None
    goal = traj.goal_position
    true_goal = exp.world.tag_poses["target"][:3, 3] + 0.2 * exp.world.tag_poses["target"][:3, 2]
    assert np.linalg.norm(goal - true_goal) > 1e-4  # the camera's biases are in the plan
    assert np.linalg.norm(goal - true_goal) < 0.3


def test_nan_never_reaches_the_command(settled) -> None:
    """A NaN platform pose is ignored (held: waiting), a NaN distance keeps the last reading,
    and the command stays finite and within the acceleration limit."""
    import copy

    exp, meas = settled
    twin = copy.deepcopy(exp.controller)
    previous = twin._previous.copy()
    bad_tags = dict(meas.tags)
    bad_tags["mp"] = np.full((4, 4), np.nan)
    out = twin.update(Measurements(time=meas.time, distances=meas.distances, tags=bad_tags))
    assert np.isfinite(out.cable_velocity).all()
    cfg = twin.config
    assert np.abs(out.cable_velocity - previous).max() <= cfg.max_cable_acceleration * cfg.period + 1e-12
    d = meas.distances.copy()
    d[1] = np.nan
    out = twin.update(Measurements(time=meas.time, distances=d, tags=meas.tags))
    assert np.isfinite(out.cable_velocity).all()
    assert np.isfinite(out.e1).all()  # sensor 2's last reading is held


def test_a_failing_law_brakes_instead_of_raising(settled, monkeypatch) -> None:
    import copy

    from cdprfollow.control import laws as control_module
    from cdprfollow.errors import ConvergenceError

    exp, meas = settled
    twin = copy.deepcopy(exp.controller)
    twin._previous = np.full(8, 0.02)

    def broken(*args, **kwargs):
        raise ConvergenceError("the SVD did not converge")

    monkeypatch.setattr(control_module, "gpm_velocity", broken)
    out = twin.update(meas)
    assert out.phase == "fault"
    cfg = twin.config
    # within the acceleration limit over the actual time since the previous update (9.0 s)
    step = cfg.max_cable_acceleration * min(meas.time - 9.0, cfg.period)
    np.testing.assert_allclose(np.abs(out.cable_velocity), max(0.02 - step, 0.0), atol=1e-12)


# -- without the simulator: the nominal robot and synthetic measurements --------------------------

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from cdprfollow.control import limits  # noqa: E402
from cdprfollow.control.estimate import Estimate, build_estimate  # noqa: E402
from cdprfollow.control.fusion import LAW_NAMES, LAWS, get_law  # noqa: E402
from cdprfollow.control.tension import TensionTask  # noqa: E402
from cdprfollow.control.trajectory import Waypoint  # noqa: E402
from cdprfollow.model import robots  # noqa: E402

SENSORS = np.array([[0.0, -0.07, 0.0], [0.0606, 0.035, 0.0], [-0.0606, 0.035, 0.0]])
MOUNT = spatial.make_pose(np.column_stack([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),
                          [0.0, 0.09, -0.075])
LEVEL = np.diag([1.0, -1.0, -1.0])
CENTRE = np.array([0.6, 0.37, 0.25])
START_TAG = spatial.make_pose(np.eye(3), CENTRE - [0.0, 0.0, 0.2])  # s* below the centre
UNBOUNDED = dict(max_cable_velocity=1e3, max_cable_acceleration=1e6, start_turn_rate=np.inf)


def synthetic(config: ControllerConfig | None = None) -> SurfaceFollowingController:
    return SurfaceFollowingController(robots.acrobot(), SENSORS, MOUNT, config)


def measure(t: float, pose: np.ndarray, distances, *, tensions=None, lengths=None) -> Measurements:
    return Measurements(time=t, distances=np.asarray(distances, dtype=float),
                        tags={"mp": pose @ MOUNT, "start": START_TAG}, tensions=tensions,
                        cable_lengths=lengths)


def near_pose(rng: np.random.Generator, tilt: float = 0.05) -> np.ndarray:
    return spatial.make_pose(spatial.so3_exp(rng.normal(size=3) * tilt) @ LEVEL,
                             CENTRE + rng.uniform(-0.05, 0.05, 3))


def estimate_at(robot, pose, distances, waypoint_pose, phase="hold", velocity=(0, 0, 0),
                tensions=None, lengths=None) -> Estimate:
    wp = Waypoint(time=1.0, position=waypoint_pose[:3, 3], rotation=waypoint_pose[:3, :3],
                  velocity=np.asarray(velocity, dtype=float))
    return build_estimate(robot, control.DEFAULT_RTOL, 1.0, pose, np.asarray(distances, float),
                          np.ones(3, bool), wp, phase, tensions, lengths)


def test_synthetic_hold_keeps_the_primary_task_exact() -> None:
    """Holding above the start tag: J1 l̇ = −λ1 e1 from the estimate's own Â⁺."""
    ctrl = synthetic(ControllerConfig(tension_task=False, **UNBOUNDED))
    pose = near_pose(np.random.default_rng(0))
    d = np.array([0.22, 0.21, 0.23])
    out = ctrl.update(measure(1.0, pose, d))
    assert out.phase == "hold" and out.e3 is None
    np.testing.assert_allclose(out.e1, d - 0.2)
    est = estimate_at(ctrl.robot, pose, d, spatial.make_pose(out.waypoint.rotation,
                                                             out.waypoint.position))
    j1 = ctrl.distance_task.compute(est).jacobian
    np.testing.assert_allclose(j1 @ out.cable_velocity, -ctrl.config.lambda1 * out.e1,
                               atol=1e-12)


def test_synthetic_hold_turns_at_the_start_turn_rate() -> None:
    """Holding with readings 20 mm apart (a tilt of ≈ 0.2 rad): J1 l̇ = −λ1 r with r the
    turn-limited error, whose mean (the height's rate) is e1's and whose turn is 0.15 rad/s."""
    from cdprfollow.control.tasks import estimate_plane, turn_limited
    cfg = ControllerConfig(tension_task=False, max_cable_velocity=1e3,
                           max_cable_acceleration=1e6)
    ctrl = synthetic(cfg)
    pose = near_pose(np.random.default_rng(0))
    d = np.array([0.22, 0.21, 0.23])
    out = ctrl.update(measure(1.0, pose, d))
    est = estimate_at(ctrl.robot, pose, d, spatial.make_pose(out.waypoint.rotation,
                                                             out.waypoint.position))
    j1 = ctrl.distance_task.compute(est).jacobian
    normal, _ = estimate_plane(ctrl.sensor_positions, d, beam=cfg.beam)
    tilt = float(np.arccos(normal[2]))
    assert cfg.lambda1 * tilt > cfg.start_turn_rate          # the limit acts
    r = turn_limited(out.e1, tilt, cfg.lambda1, cfg.start_turn_rate)
    rate = j1 @ out.cable_velocity
    np.testing.assert_allclose(rate, -cfg.lambda1 * r, atol=1e-12)
    assert rate.mean() == pytest.approx(-cfg.lambda1 * out.e1.mean(), abs=1e-12)


def test_synthetic_limits_are_the_shared_ones() -> None:
    """The controller's bounds are limits.saturate then limits.limit_step."""
    cfg = ControllerConfig(tension_task=False)
    free = synthetic(ControllerConfig(tension_task=False, **UNBOUNDED))
    ctrl = synthetic(cfg)
    pose = near_pose(np.random.default_rng(1))
    meas = measure(1.0, pose, [0.25, 0.15, 0.3])
    raw = free.update(meas).cable_velocity
    out = ctrl.update(meas)
    sat, scale = limits.saturate(raw, cfg.max_cable_velocity)
    expected, step_scale = limits.limit_step(np.zeros(8), sat,
                                             cfg.max_cable_acceleration * cfg.period)
    np.testing.assert_array_equal(out.cable_velocity, expected)
    assert out.saturation == scale and out.rate_limited == (step_scale < 1.0)


def test_synthetic_degraded_sensor_uses_the_centroid_under_the_papers_law() -> None:
    ctrl = synthetic(ControllerConfig(law="gpm-classic", tension_task=False, **UNBOUNDED))
    pose = near_pose(np.random.default_rng(2))
    ctrl.update(measure(1.0, pose, [0.21, 0.22, 0.2]))
    stamps = np.array([1.1, 1.1, 1.0])  # sensor 3 stops reporting
    out = None
    for k in range(1, 12):
        t = 1.0 + 0.1 * k
        stamps[:2] = t
        out = ctrl.update(Measurements(time=t, distances=np.array([0.21, 0.22, 0.2]),
                                       tags={"mp": pose @ MOUNT, "start": START_TAG},
                                       distance_stamps=stamps.copy()))
    assert out is not None and out.phase == "degraded"
    assert out.sensors_in_use.tolist() == [True, True, False]
    est = build_estimate(ctrl.robot, control.DEFAULT_RTOL, out.waypoint.time, pose,
                         np.array([0.21, 0.22, 0.2]), out.sensors_in_use, out.waypoint,
                         "degraded")
    centroid = ctrl.centroid_task.compute(est)
    np.testing.assert_allclose(centroid.error, [0.015])
    np.testing.assert_allclose(centroid.jacobian @ out.cable_velocity,
                               -ctrl.config.lambda1 * centroid.error, atol=1e-12)


def test_registry_is_the_one_list_of_laws() -> None:
    from cdprfollow.study import compare, scenario

    assert LAW_NAMES == tuple(LAWS) == ("gpm", "gpm-classic", "pbvs", "ivw", "gpm-full",
                                        "gpm-preview")
    assert typing_args(scenario.TaskConfig, "law") == LAW_NAMES
    assert compare.parse_laws(",".join(LAW_NAMES)) == list(LAW_NAMES)
    assert {n for n, law in LAWS.items() if law.prioritised} == {"gpm", "gpm-classic",
                                                                 "gpm-full", "gpm-preview"}
    with pytest.raises(ModelError, match="expected one of 'gpm'"):
        get_law("pid")


def typing_args(cls, name: str) -> tuple:
    import typing

    return typing.get_args(typing.get_type_hints(cls)[name])


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(LAW_NAMES))
def test_prioritised_laws_keep_t1_exact_and_t2_in_its_kernel(seed: int, name: str) -> None:
    """GPM invariant, for every law of the registry that claims priority: J1 l̇ = −λ1 e1, and
    the secondary task's share of the command (l̇(e2) − l̇(0)) lies in ker J1."""
    rng = np.random.default_rng(seed)
    law = LAWS[name]
    ctrl = synthetic(ControllerConfig(law=name, tension_task=False))
    pose = near_pose(rng, 0.1)
    d = 0.2 + rng.uniform(-0.02, 0.02, 3)
    est = estimate_at(ctrl.robot, pose, d, near_pose(rng, 0.2), phase="path",
                      velocity=rng.normal(size=3) * 0.04)
    t1 = ctrl.distance_task.compute(est)
    t2 = ctrl.pose_task.compute(est)
    u = law.velocity(ctrl._law_context, est, t1, t2)
    assert u.shape == (8,) and np.isfinite(u).all()
    if not law.prioritised:
        return
    scale = 1.0 + np.abs(u).max()
    np.testing.assert_allclose(t1.jacobian @ u, -ctrl.config.lambda1 * t1.error,
                               atol=1e-10 * scale)
    zero = type(t2)(t2.error, t2.jacobian, np.zeros(6))
    share = u - law.velocity(ctrl._law_context, est, t1, zero)
    assert np.abs(share).max() > 1e-6
    np.testing.assert_allclose(t1.jacobian @ share, 0.0, atol=1e-10 * scale)


def test_synthetic_tension_level_equals_the_stack_of_tasks() -> None:
    """With measured tensions and winch lengths (no simulator), the command is
    stack_of_tasks([J1, J2, J3]) with the J3 the tension task reports (the start-up homing
    off: these tensions, 3 N off the target, would make the first ticks a homing step)."""
    from cdprfollow.control.homing import HomingConfig

    ctrl = synthetic(ControllerConfig(**UNBOUNDED, homing=HomingConfig(enabled=False)))
    robot = ctrl.robot
    pose = near_pose(np.random.default_rng(3), 0.03)
    lengths, _ = robot.inverse_kinematics(pose)
    tensions = robot.tension_feasibility(pose).tensions + np.linspace(-3.0, 3.0, 8)
    d = np.array([0.21, 0.19, 0.2])
    out = ctrl.update(measure(1.0, pose, d, tensions=tensions, lengths=lengths))
    assert out.e3 is not None and out.e3.shape == (2,)
    est = estimate_at(robot, pose, d, spatial.make_pose(out.waypoint.rotation,
                                                        out.waypoint.position))
    j1, j2 = ctrl.distance_task.compute(est).jacobian, ctrl.pose_task.compute(est).jacobian
    j3 = ctrl.tension_task.jacobian
    cfg = ctrl.config
    stack = control.stack_of_tasks(
        [j1, j2, j3], [-cfg.lambda1 * out.e1, -cfg.lambda1 * cfg.gain_ratio * out.e2,
                       -ctrl.tension_gain * out.e3])
    np.testing.assert_allclose(out.cable_velocity, stack, atol=1e-9)
    np.testing.assert_allclose(ctrl.tension_task.basis.T @ (tensions - ctrl.tension_task.target),
                               out.e3, atol=1e-12)


def test_tension_jacobian_matches_a_finite_difference_of_the_elastic_model() -> None:
    """J3 = −Nᵀ K (I − Â (ÂᵀKÂ)⁻¹ ÂᵀK): the tension change when cable is paid out and the
    platform finds its new equilibrium (cables t = K (L(x) − l0), the wrench held). Geometric
    stiffness is neglected by J3, hence the 0.1 % tolerance (t/EA ≈ 1e-3; 2e-4 seen)."""
    robot = robots.acrobot()
    pose0 = near_pose(np.random.default_rng(4), 0.03)
    task = TensionTask(robot, control.DEFAULT_RTOL, 0.5, 2.0)
    est = estimate_at(robot, pose0, [0.2] * 3, pose0, tensions=np.zeros(8))
    task.compute(est)
    lengths0, _ = robot.inverse_kinematics(pose0)
    k = robot.stiffness / lengths0
    t0 = robot.tension_feasibility(pose0).tensions
    rest0 = lengths0 - t0 / k

    def wrench(pose, rest):
        lengths, u_p = robot.inverse_kinematics(pose)
        a = np.hstack((u_p, np.cross(robot.anchors, u_p)))
        r = pose[:3, :3]
        w = a.T @ (k * (lengths - rest))
        return np.concatenate((r @ w[:3], r @ w[3:])), k * (lengths - rest)

    w0, _ = wrench(pose0, rest0)

    def residual(x, rest):
        return wrench(spatial.integrate_twist(pose0, x, 1.0), rest)[0] - w0

    stiff = np.column_stack([(residual(1e-7 * e, rest0) - residual(-1e-7 * e, rest0)) / 2e-7
                             for e in np.eye(6)])

    def tensions_after(rest):
        xi = np.zeros(6)
        for _ in range(8):  # Newton on the wrench balance
            xi -= np.linalg.solve(stiff, residual(xi, rest))
        assert np.abs(residual(xi, rest)).max() < 1e-9
        return wrench(spatial.integrate_twist(pose0, xi, 1.0), rest)[1]

    h = 1e-5
    fd = np.column_stack([task.basis.T @ (tensions_after(rest0 + h * e)
                                          - tensions_after(rest0 - h * e)) / (2 * h)
                          for e in np.eye(8)])
    np.testing.assert_allclose(task.jacobian, fd, rtol=0.0,
                               atol=1e-3 * np.abs(task.jacobian).max())
    assert np.abs(task.jacobian).max() > 1e3  # N per m of cable: EA/l scale


def test_tension_task_refresh_periods() -> None:
    robot = robots.acrobot()
    pose = near_pose(np.random.default_rng(5), 0.02)
    task = TensionTask(robot, control.DEFAULT_RTOL, update_period=0.5, target_period=2.0)
    assert task.compute(estimate_at(robot, pose, [0.2] * 3, pose)) is None  # no tensions
    tens = robot.tension_feasibility(pose).tensions

    def at(t, p):
        e = estimate_at(robot, p, [0.2] * 3, p, tensions=tens)
        return task.compute(Estimate(**{**e.__dict__, "time": t}))

    at(0.0, pose)
    j_first, target_first = task.jacobian, task.target
    moved = spatial.make_pose(pose[:3, :3], pose[:3, 3] + [0.05, 0.0, 0.0])
    at(0.3, moved)
    assert task.jacobian is j_first                     # model not due yet
    at(0.5, moved)
    assert task.jacobian is not j_first and task.target is target_first  # model refreshed only
    at(2.0, moved)
    assert task.target is not target_first              # target due
    with pytest.raises(ModelError, match="update_period"):
        TensionTask(robot, 1e-6, float("nan"), 1.0)


def test_the_tension_gain_follows_the_law_unless_it_is_given() -> None:
    """λ3: 2/s with the paper's laws, 5/s with the preview law (``TENSION_GAIN``); a given
    value is kept whatever the law; a bad one is refused."""
    from cdprfollow.control.controller import TENSION_GAIN
    assert synthetic(ControllerConfig()).tension_gain == TENSION_GAIN[False] == 2.0
    assert synthetic(ControllerConfig(law="gpm-preview")).tension_gain == TENSION_GAIN[True] == 5.0
    assert synthetic(ControllerConfig(law="gpm-preview", tension_gain=3.0)).tension_gain == 3.0
    with pytest.raises(ModelError, match="tension_gain"):
        ControllerConfig(tension_gain=-1.0)


def _cylinder_start(rate: str) -> dict:
    from pathlib import Path
    from cdprfollow.study.experiment import run_experiment
    scene = Path(__file__).resolve().parents[2] / "examples" / "surfaces" / "cylinder.toml"
    scenario = load_scenario(str(scene), [f"control.start_turn_rate={rate}"], seed=19)
    return run_experiment(scenario, None, make_figures=False).metrics


def test_the_start_up_turn_onto_a_flank_keeps_the_cables_above_their_margin() -> None:
    """The cylinder's platform starts level above its 20° flank: eq. (23) would turn it at
    22°/s, and a true tension falls from 4.6 to 1.1 N within two ticks (seed 19), below the
    2 N margin, before any tension measurement can act. Turned at ≤ 0.15 rad/s it stays
    above 2.5 N, and the settling time stays within its check (2.5–4.5 s)."""
    limited = _cylinder_start("0.15")
    assert limited["tension_min_n"] > 2.5
    assert 2.5 <= limited["settling_time_s"] <= 4.5
    assert _cylinder_start("inf")["tension_min_n"] < 2.0
