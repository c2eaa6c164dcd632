"""The robot presets (model.robots): the registry, and a scenario built on a new preset."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator

import numpy as np
import pytest

from cdprfollow.errors import ModelError, ScenarioError
from cdprfollow.model import robots
from cdprfollow.model.cdpr import Cdpr
from cdprfollow.study.build import build_camera, build_experiment, nominal_robot
from cdprfollow.study.scenario import load_scenario

CENTRE = np.array([0.6, 0.57, 0.0])
K = 1.5


def _scaled(mass: float = 2.5, stiffness: float = 20000.0) -> Cdpr:
    """ACROBOT with its exit points 1.5 times farther from the cell centre, a larger box."""
    r = robots.acrobot(mass=mass, stiffness=stiffness)
    return dataclasses.replace(r, exit_points=CENTRE + K * (r.exit_points - CENTRE),
                               platform_size=(0.24, 0.22, 0.15))


@pytest.fixture
def scaled_preset() -> Iterator[str]:
    robots.register(robots.RobotPreset("acrobot_scaled", _scaled, "test: ACROBOT × 1.5"))
    yield "acrobot_scaled"
    robots.unregister("acrobot_scaled")


def test_acrobot_is_registered_with_its_platform_box() -> None:
    assert "acrobot" in robots.preset_names()
    preset = robots.get_preset("acrobot")
    assert "CASPR" in preset.source and "0.18 × 0.18 × 0.15" in preset.source
    robot = robots.build_robot("acrobot", mass=3.0, stiffness=1e4)
    assert robot == robots.acrobot(mass=3.0, stiffness=1e4)
    assert robot.platform_size == robots.ACROBOT_PLATFORM_SIZE


def test_an_unknown_preset_is_a_one_line_error_naming_the_known_ones() -> None:
    with pytest.raises(ModelError, match=r"unknown robot preset 'nope'; known presets: "
                                         r"'acrobot'") as exc:
        robots.get_preset("nope")
    assert "\n" not in str(exc.value)
    with pytest.raises(ScenarioError, match=r"robot\.preset: expected one of 'acrobot'.*'nope'"
                       ) as exc:
        load_scenario("acrobot", ["robot.preset=nope"])
    assert "\n" not in str(exc.value)


def test_a_taken_name_is_refused_unless_replaced(scaled_preset: str) -> None:
    entry = robots.get_preset(scaled_preset)
    with pytest.raises(ModelError, match="exists"):
        robots.register(entry)
    assert robots.register(entry, replace=True) is entry
    with pytest.raises(ModelError, match="RobotPreset"):
        robots.register(robots.RobotPreset("", _scaled, "no name"))


def test_a_registered_robot_runs_through_the_scenario(scaled_preset: str) -> None:
    """One registry entry is all a new robot needs: the scenario validates its name, the
    controller's nominal model, the plant's true robot and the rendered camera's box are
    its own."""
    s = load_scenario("acrobot", [f"robot.preset={scaled_preset}"])
    nominal = nominal_robot(s)
    expected = _scaled(mass=s.robot.mass, stiffness=s.robot.stiffness)
    np.testing.assert_array_equal(nominal.exit_points, expected.exit_points)
    assert nominal.platform_size == (0.24, 0.22, 0.15)
    exp = build_experiment(s)
    assert exp.controller.robot == nominal
    true = exp.world.plant.robot
    # The true robot is the scaled one plus millimetre errors, not ACROBOT (0.3 m away).
    assert np.max(np.abs(true.exit_points - expected.exit_points)) < 0.02
    assert true.platform_size == (0.24, 0.22, 0.15)


def test_the_rendered_camera_draws_the_robots_box(scaled_preset: str) -> None:
    pytest.importorskip("cv2")
    s = load_scenario("acrobot", [f"robot.preset={scaled_preset}", "camera.model=rendered"])
    world = build_experiment(s).world
    cam = build_camera(s, world.camera.spec, world.surface, np.random.default_rng(0))
    box = cam._box  # corners in F_p
    np.testing.assert_allclose(box.max(axis=0), [0.12, 0.11, 0.0])
    np.testing.assert_allclose(box.min(axis=0), [-0.12, -0.11, -0.15])
    unknown = dataclasses.replace(nominal_robot(s), platform_size=None)
    cam = build_camera(s, world.camera.spec, world.surface, np.random.default_rng(0), unknown)
    assert cam._box is None  # no body to draw when the robot's box is unknown
