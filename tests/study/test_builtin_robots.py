"""The built-in robots: each preset's scenario passes its outcome checks, and the CoGiRo
preset is the robot its published table (examples/robots/cogiro.toml) enters."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cdprfollow.cli import main
from cdprfollow.model import robots
from cdprfollow.study.build import nominal_robot
from cdprfollow.study.scenario import builtin_names, load_scenario

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "robots" / "cogiro.toml"


def test_cogiro_preset_is_its_published_table() -> None:
    preset = nominal_robot(load_scenario("cogiro"))
    table = nominal_robot(load_scenario(EXAMPLE))
    np.testing.assert_array_equal(preset.exit_points, table.exit_points)
    np.testing.assert_allclose(preset.anchors, table.anchors, atol=1e-12)
    np.testing.assert_allclose(preset.center_of_mass, table.center_of_mass, atol=1e-12)
    assert preset.platform_size == table.platform_size == (1.02, 0.99, 1.0)
    assert (preset.mass, preset.tension_min, preset.tension_max) == (91.058, 100.0, 5000.0)
    np.testing.assert_array_equal(preset.stiffness, table.stiffness)


def test_cogiro_builder_defaults_are_the_published_numbers() -> None:
    robot = robots.build_robot("cogiro", mass=robots.COGIRO_MASS, stiffness=1e6)
    default = robots.cogiro()
    assert default.mass == pytest.approx(91.058)
    assert (default.tension_min, default.tension_max) == (100.0, 5000.0)
    np.testing.assert_array_equal(robot.anchors, default.anchors)
    # CASPR's bottom-origin z-up platform frame, mapped into F_p (z down, y flipped)
    np.testing.assert_allclose(default.anchors[1], [-0.5097, -0.3508, -0.9976])
    assert "CASPR" in robots.get_preset("cogiro").source


@pytest.mark.parametrize("name", ["acrobot", "cogiro"])
def test_builtin_scenario_passes_its_outcome_checks(name: str, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    """A full run with ``--check``: exit 0 only when every outcome check passes."""
    assert name in builtin_names()
    code = main(["run", name, "--out", str(tmp_path / name), "--no-figures", "--check"])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "all outcome checks pass" in out


def test_each_builtin_robot_has_a_builtin_scenario() -> None:
    presets = {load_scenario(n).robot.preset for n in builtin_names()}
    assert set(robots.preset_names()) <= presets


def test_robots_and_scenarios_list_both(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["robots"]) == 0
    out = capsys.readouterr().out
    assert "\ncogiro " in "\n" + out and "\nacrobot " in "\n" + out
    assert ("8 cables, frame 15 × 11 m (exit points at z = 5.387–5.42 m), platform "
            "1.02 × 0.99 × 1 m, 100–5000 N") in out
    assert "source: CoGiRo" in out and "CASPR" in out
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    assert "\ncogiro " in "\n" + out and "\nacrobot " in "\n" + out
