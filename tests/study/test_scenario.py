"""Scenario loading, overrides and validation: clear errors naming the field."""

from __future__ import annotations

from pathlib import Path

import pytest

from cdprfollow.errors import ScenarioError
from cdprfollow.study.scenario import (apply_override, builtin_names, load_scenario, scenario_reference)


def test_builtin_acrobot_loads_with_derived_gain(default_scenario) -> None:
    assert "acrobot" in builtin_names()
    s = default_scenario
    assert s.name == "acrobot"
    # exp(−λ1 τ) = band: λ1 = ln(50)/3.4 for the paper's 3.4 s and a 2 % band
    assert s.lambda1 == pytest.approx(1.1506, abs=1e-4)
    assert len(s.sensors.positions) == 3


def test_overrides_by_dotted_path() -> None:
    s = load_scenario("acrobot", ["task.gain_ratio=0.5", "plant.model=kinematic",
                                  "sensors.positions=[[0,0.1,0],[0.1,0,0],[-0.1,0,0],[0,-0.1,0]]"],
                      seed=7)
    assert s.task.gain_ratio == 0.5
    assert s.plant.model == "kinematic"
    assert len(s.sensors.positions) == 4
    assert s.simulation.seed == 7


@pytest.mark.parametrize("override, message", [
    ("task.gain_ratio=-1", "task.gain_ratio: expected a value > 0, got -1"),
    ("task.gian=1", "task.gian: unknown key"),
    ("task.gain_ratio=fast", "task.gain_ratio: expected a number, got 'fast'"),
    ("plant.model=rigid", "plant.model: expected one of 'elastic', 'kinematic'"),
    ("control.period=0", "control.period: expected a value > 0 s, got 0"),
    ("sensors.noise_std=nan", "sensors.noise_std: expected a finite number"),
    ("sensors.positions=[[0,0,0],[0.1,0,0]]", "expected at least 3 sensors, got 2"),
    ("sensors.positions=[[0,0,0],[0.1,0,0],[0.2,0,0]]", "collinear"),
    ("robot.stiffness=0", "robot.stiffness: expected a value > 0 N"),
    ("simulation.seed=1.5", "simulation.seed: expected an integer"),
    ("task.feedforward=1", "task.feedforward: expected true or false"),
    ("initial.position=[0.6, 0.2]", "initial.position: expected 3 numbers, got 2"),
    ("nosuchsection.x=1", "nosuchsection: unknown key"),
])
def test_bad_values_name_the_field(override: str, message: str) -> None:
    with pytest.raises(ScenarioError, match=message.replace("[", r"\[").replace("]", r"\]")
                       .replace("(", r"\(").replace(")", r"\)")):
        load_scenario("acrobot", [override])


def test_override_syntax_errors() -> None:
    with pytest.raises(ScenarioError, match="expected KEY=VALUE"):
        apply_override({}, "task.gain_ratio")
    with pytest.raises(ScenarioError, match="dotted path"):
        apply_override({}, "task..x=1")


def test_missing_and_malformed_files(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="not a built-in name"):
        load_scenario("no-such-scenario")
    with pytest.raises(ScenarioError, match="no such file"):
        load_scenario(str(tmp_path / "missing.toml"))
    bad = tmp_path / "bad.toml"
    bad.write_text("[task]\ngain_ratio = = 1\n")
    with pytest.raises(ScenarioError, match="malformed TOML.*line 2"):
        load_scenario(str(bad))


def test_file_scenario_inherits_defaults(tmp_path: Path) -> None:
    f = tmp_path / "mine.toml"
    f.write_text('name = "mine"\n[task]\ngain_ratio = 2.0\n')
    s = load_scenario(str(f))
    assert s.name == "mine" and s.task.gain_ratio == 2.0
    assert s.task.desired_distance == 0.2


def test_reference_documents_every_field_with_unit_and_provenance() -> None:
    ref = scenario_reference()
    lines = [ln for ln in ref.splitlines()[2:]]
    assert len(lines) > 50
    for ln in lines:
        cells = [c.strip() for c in ln.strip("|").split("|")]
        assert len(cells) == 5, ln
        assert cells[2], f"no unit: {ln}"
        assert cells[3] in ("paper", "derived", "chosen"), ln
        assert cells[4], f"no description: {ln}"


def test_the_tension_gain_is_a_number_or_auto() -> None:
    """``control.tension.gain``: ``auto`` by default (the law's λ3), a number when given; a
    word other than ``auto`` or a gain ≤ 0 is refused with the field named."""
    from cdprfollow.errors import ScenarioError
    from cdprfollow.study.build import controller_config
    from cdprfollow.study.scenario import load_scenario
    s = load_scenario("acrobot")
    assert s.control.tension.gain == "auto" and controller_config(s).tension_gain is None
    given = load_scenario("acrobot", ["control.tension.gain=5"])
    assert given.control.tension.gain == 5.0 and controller_config(given).tension_gain == 5.0
    with pytest.raises(ScenarioError, match=r"control\.tension\.gain: expected a number or "
                                            r"one of 'auto'"):
        load_scenario("acrobot", ["control.tension.gain=fast"])
    with pytest.raises(ScenarioError, match=r"control\.tension\.gain: expected a value > 0"):
        load_scenario("acrobot", ["control.tension.gain=-1"])
