"""A robot of your own from a scenario file: validation of ``[robot]``'s geometry, and a
published robot that is not a built-in (CoGiRo, from CASPR's model library) run end to end."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

from cdprfollow.errors import ScenarioError
from cdprfollow.model import robots
from cdprfollow.study.build import nominal_robot
from cdprfollow.study.experiment import run_experiment
from cdprfollow.study.report import outcome_checks
from cdprfollow.study.scenario import load_scenario, scenario_from_dict

COGIRO = Path(__file__).resolve().parents[2] / "examples" / "robots" / "cogiro.toml"


def _acrobot_table() -> dict:
    """ACROBOT entered as a user would: its geometry in a centre-origin, z-up frame."""
    acro = robots.acrobot()
    h = acro.platform_size[2] if acro.platform_size else 0.0
    axes = np.diag([1.0, -1.0, -1.0])
    offset = np.array([0.0, 0.0, -0.5 * h])
    anchors_user = (acro.anchors - offset) @ axes.T  # the inverse of b = offset + axesᵀ c
    return {"robot": {
        "exit_points": acro.exit_points.tolist(), "anchors": anchors_user.tolist(),
        "anchor_frame_offset": offset.tolist(), "anchor_frame_axes": axes.tolist(),
        "platform_size": list(acro.platform_size or ()), "mass": 5.0,
    }}


def test_acrobot_entered_in_its_own_frame_is_the_preset() -> None:
    own = nominal_robot(scenario_from_dict(_acrobot_table()))
    preset = nominal_robot(load_scenario("acrobot"))
    np.testing.assert_allclose(own.anchors, preset.anchors, atol=1e-12)
    np.testing.assert_array_equal(own.exit_points, preset.exit_points)
    assert own.platform_size == preset.platform_size
    assert own.mass == preset.mass and own.tension_max == preset.tension_max


def test_per_cable_stiffness() -> None:
    data = _acrobot_table()
    data["robot"]["stiffness"] = [1e4 * (i + 1) for i in range(8)]
    assert nominal_robot(scenario_from_dict(data)).stiffness.tolist() == \
        data["robot"]["stiffness"]
    s = load_scenario("acrobot", ["robot.stiffness=[2e4, 2e4, 2e4, 2e4, 3e4, 3e4, 3e4, 3e4]"])
    assert nominal_robot(s).stiffness.tolist() == [2e4] * 4 + [3e4] * 4


def _broken(key: str, value: object) -> dict:
    data = _acrobot_table()
    data["robot"][key] = value
    return data


def _moved(i: int, to: int) -> list:
    anchors = _acrobot_table()["robot"]["anchors"]
    anchors[i] = anchors[to]
    return anchors


@pytest.mark.parametrize(("data", "match"), [
    (_broken("anchors", _acrobot_table()["robot"]["anchors"][:7]),
     r"^robot\.anchors: expected one anchor per exit point \(8\), got 7$"),
    ({"robot": {**_acrobot_table()["robot"],
                "exit_points": _acrobot_table()["robot"]["exit_points"][:5],
                "anchors": _acrobot_table()["robot"]["anchors"][:5]}},
     r"^robot\.exit_points: a 6-DoF platform needs at least 6 cables, got 5$"),
    (_broken("anchors", _moved(7, 2)), r"^robot\.anchors: cables 3 and 8 share the anchor"),
    (_broken("platform_size", [2.0, 0.18, 0.15]),
     r"^robot\.platform_size: the platform \(2 × 0.18 m\) is not smaller than the frame"),
    (_broken("platform_size", []), r"^robot\.platform_size: expected 3 lengths"),
    (_broken("stiffness", [2e4] * 7), r"^robot\.stiffness: expected one number or one per cable"),
    (_broken("stiffness", [2e4] * 7 + [0.0]), r"^robot\.stiffness\[7\]: expected a value > 0"),
    (_broken("anchor_frame_axes", [[1, 0, 0], [0, 1, 0], [0, 0, -1]]),
     r"^robot\.anchor_frame_axes: a left-handed frame"),
    (_broken("anchor_frame_axes", [[1, 0, 0], [0, 2, 0], [0, 0, 1]]),
     r"^robot\.anchor_frame_axes: the rows must be orthonormal"),
    (_broken("preset", "acrobot"), r"^robot\.preset: give either a preset or your own robot"),
    ({"robot": {"anchors": [[0.0, 0.0, 0.0]] * 8}},
     r"^robot\.anchors: given without robot\.exit_points"),
    ({"robot": {"anchor_frame_offset": [0.0, 0.0, -0.075]}},
     r"^robot\.anchor_frame_offset, robot\.anchor_frame_axes: they place robot\.anchors"),
])
def test_bad_geometry_is_one_named_line(data: dict, match: str) -> None:
    with pytest.raises(ScenarioError, match=match) as info:
        scenario_from_dict(data)
    assert "\n" not in str(info.value)


def test_degenerate_jacobian_is_refused() -> None:
    """Every anchor on one line (the x_p axis): no cable has a moment about it, so A has
    rank < 6 and the platform cannot be turned about that line."""
    data = _acrobot_table()
    data["robot"]["anchors"] = [[-0.08 + 0.02 * k, 0.0, 0.0] for k in range(8)]
    data["robot"]["anchor_frame_offset"] = [0.0, 0.0, 0.0]
    data["robot"]["anchor_frame_axes"] = np.eye(3).tolist()
    with pytest.raises(ScenarioError, match=r"^robot\.exit_points, robot\.anchors: A is "
                                            r"degenerate at the initial pose \(rank 5 < 6\)"):
        scenario_from_dict(data)


def test_shared_exit_points_are_accepted_with_a_note(caplog: pytest.LogCaptureFixture) -> None:
    data = _acrobot_table()
    exits = data["robot"]["exit_points"]
    exits[1] = exits[0]  # one corner pulley for cables 1 and 2 (as published models do)
    with caplog.at_level(logging.INFO, logger="cdprfollow.model.cdpr"):
        robot = nominal_robot(scenario_from_dict(data))
    assert robot.n_cables == 8
    assert "share an exit point" in caplog.text


@pytest.fixture(scope="module")
def cogiro_run():
    s = load_scenario(COGIRO)
    return s, run_experiment(s, None)


def test_cogiro_from_its_published_table_runs_end_to_end(cogiro_run) -> None:
    s, result = cogiro_run
    robot = result.experiment.controller.robot if hasattr(result.experiment.controller,
                                                          "robot") else nominal_robot(s)
    assert robot.n_cables == 8 and robot.mass == pytest.approx(91.058)
    assert robot.tension_min == 100.0 and robot.tension_max == 5000.0
    # CASPR's platform frame (bottom-face origin, z up) mapped into F_p (z down)
    np.testing.assert_allclose(robot.anchors[1], [-0.5097, -0.3508, -0.9976])
    checks = outcome_checks(result.metrics, s.task.settling_time)
    failed = [c.name for c in checks if not c.passed]
    assert result.metrics["completed"], result.metrics
    assert not failed, (failed, {k: result.metrics[k] for k in (
        "settling_time_s", "final_distance_error_mm", "reconvergence_time_s")})


def test_robots_command_lists_each_preset_with_size_and_source(capsys) -> None:
    from cdprfollow.cli import main

    assert main(["robots"]) == 0
    out = capsys.readouterr().out
    for name in robots.preset_names():
        assert f"\n{name} " in "\n" + out
    assert "8 cables, frame 1.05 × 1.05 m (exit points at z = 1.165 m), platform 0.18 × 0.18 × " \
           "0.15 m, 0–80 N" in out
    assert "source: ACROBOT" in out


def test_own_geometry_round_trips_through_the_saved_scenario() -> None:
    """A run directory's scenario.json (every field) loads back: replay and sweeps read it."""
    s = scenario_from_dict(_acrobot_table())
    assert s.robot.preset == ""
    again = scenario_from_dict(s.to_dict())
    assert again.to_dict() == s.to_dict()
    assert scenario_from_dict(load_scenario("acrobot").to_dict()).robot.preset == "acrobot"
