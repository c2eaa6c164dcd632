"""What the scenario tells the controller about its own sensors (study/build.py)."""

from __future__ import annotations

from dataclasses import replace

from cdprfollow.study.build import build_experiment
from cdprfollow.study.scenario import load_scenario


def test_the_preview_detector_assumes_the_scenarios_reading_noise() -> None:
    """A sensor four times noisier than the paper's: the slope-change detector's σ follows
    (its thresholds are in σ), also after the controller's configuration is replaced."""
    exp = build_experiment(load_scenario("acrobot", ["task.law=gpm-preview",
                                                     "sensors.noise_std=0.0008"]))
    c = exp.controller
    assert c.config.distance_std == 0.0008
    assert c.preview is not None and c.preview.config.reading_std == 0.0008
    kept = c.preview
    c.config = replace(c.config, distance_std=0.0005)
    assert c.preview is kept and kept.config.reading_std == 0.0005
    default = build_experiment(load_scenario("cogiro")).controller
    assert default.preview is not None and default.preview.config.reading_std == 0.2e-3


def test_the_preview_takes_the_cone_of_ultrasonic_sensors_and_none_for_a_laser() -> None:
    """The nearest-echo rate correction belongs to a cone: a laser's single ray has none."""
    import math

    wide = build_experiment(load_scenario("acrobot", ["task.law=gpm-preview",
                                                      "sensors.cone_half_angle_deg=6"]))
    assert wide.controller.preview is not None
    assert wide.controller.preview.config.echo_cone == math.radians(6.0)
    laser = build_experiment(load_scenario("acrobot", ["task.law=gpm-preview",
                                                       "sensors.kind=laser"]))
    assert laser.controller.preview is not None
    assert laser.controller.preview.config.echo_cone is None
