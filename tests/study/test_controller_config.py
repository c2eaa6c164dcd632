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
