"""The controller: the paper's law as assembled from measurements, and the tension task."""

from __future__ import annotations

import numpy as np
import pytest

from cdprfollow.control import laws as control

from cdprfollow.model import spatial
from cdprfollow.control.controller import ControllerConfig, Measurements, SurfaceFollowingController
from cdprfollow.errors import ModelError
from cdprfollow.study.experiment import build_experiment, mp_tag_mounting, nominal_robot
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


def test_waits_for_measurements() -> None:
    s = load_scenario("acrobot")
    ctrl = SurfaceFollowingController(nominal_robot(s), np.array(s.sensors.positions),
                                      mp_tag_mounting(s))
    out = ctrl.update(Measurements(time=0.0, distances=np.full(3, np.nan)))
    assert out.phase == "waiting"
    np.testing.assert_array_equal(out.cable_velocity, np.zeros(8))


def test_rejects_wrong_number_of_distances() -> None:
    s = load_scenario("acrobot")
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
        [-cfg.lambda1 * out.e1, -cfg.lambda1 * cfg.gain_ratio * e2_eff, -cfg.tension_gain * e3])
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
    step = cfg.max_cable_acceleration * cfg.period
    np.testing.assert_allclose(np.abs(out.cable_velocity), max(0.02 - step, 0.0), atol=1e-12)
