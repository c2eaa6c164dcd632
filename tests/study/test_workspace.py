"""Tags and an initial position the robot cannot reach are refused before the run (exit 2),
with one line that names the scenario field."""

from __future__ import annotations

from pathlib import Path

import pytest

from cdprfollow.cli import main
from cdprfollow.errors import ScenarioError
from cdprfollow.study.build import build_experiment
from cdprfollow.study.scenario import load_scenario

REFUSED = [
    ("tags.start.xy=[2.0,0.3]", "tags.start.xy: (2, 0.3) m is outside the robot's workspace"),
    ("tags.target.xy=[0.6,-0.5]", "tags.target.xy: (0.6, -0.5) m is outside the robot's "
                                  "workspace"),
    ("tags.target.xy=[0.06,0.06]", "tags.target.xy: (0.06, 0.06) m is outside"),
    # inside the footprint, but in a corner where gravity cannot be balanced
    ("tags.target.xy=[0.1,0.1]", "tags.target.xy: the platform pose s* above (0.1, 0.1) m"),
    ("tags.start.xy=[1.05,1.06]", "tags.start.xy: the platform pose s* above"),
    ("initial.position=[1.5,0.37,0.3]", "initial.position: (1.5, 0.37, 0.3) m is outside the "
                                        "robot's frame"),
    ("initial.position=[0.6,0.37,1.3]", "initial.position: (0.6, 0.37, 1.3) m is outside the "
                                        "robot's frame (above the highest exit point"),
    ("initial.position=[0.6,0.37,-0.5]", "initial.position: (0.6, 0.37, -0.5) m is below the "
                                         "surface"),
]


@pytest.mark.parametrize("override, message", REFUSED)
def test_unreachable_tags_and_initial_positions_are_refused(override: str, message: str) -> None:
    with pytest.raises(ScenarioError) as info:
        build_experiment(load_scenario("acrobot", [override]))
    assert str(info.value).startswith(message)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("override, message", REFUSED[:1] + REFUSED[3:4] + REFUSED[-1:])
def test_the_cli_refuses_them_with_exit_2_and_nothing_written(
        tmp_path: Path, capsys, override: str, message: str) -> None:
    out = tmp_path / "run"
    assert main(["run", "--out", str(out), "--no-figures", "--set", override]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and "Traceback" not in err
    assert not (out / "log.csv").exists()


def test_the_default_tags_and_nearby_ones_are_accepted(default_scenario) -> None:
    build_experiment(default_scenario)
    build_experiment(load_scenario("acrobot", ["tags.target.xy=[0.5,0.8]",
                                               "initial.position=[0.5,0.5,0.3]"]))
