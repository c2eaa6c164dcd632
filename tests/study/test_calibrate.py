"""Calibration routines on the simulated robot (docs/calibration.md): the truth recovered within
the reported uncertainty, identifiability reported, the calibrated run's floors shrink, and the
calibration file read by the scenario."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from cdprfollow.cli import main
from cdprfollow.errors import ScenarioError
from cdprfollow.model import spatial
from cdprfollow.sim.sensors.camera import StatisticalCamera
from cdprfollow.study.build import build_experiment
from cdprfollow.study.experiment import run_experiment
from cdprfollow.study.calibrate import (SimulationBackend, calibrate_hand_eye, calibrate_sensors,
                                        calibrated_floors, hand_eye_poses, sensor_poses)
from cdprfollow.study.scenario import load_scenario
from cdprfollow.study.scenario.schema import CalibrationConfig

EXACT_GEOMETRY = ("robot.errors.exit_point_std=0", "robot.errors.anchor_std=0",
                  "robot.errors.stiffness_rel_std=0")
"""A robot exactly as designed: the encoders' forward kinematics is then the true pose, and
the fits can be checked against the drawn truth (with geometry errors, the forward
kinematics' own error is not in the reported σ: docs/calibration.md)."""


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sensor_offsets_over_a_gauge_are_recovered_within_three_sigma(seed):
    s = load_scenario("acrobot", EXACT_GEOMETRY, seed=seed)
    backend = SimulationBackend(s, plane_height=0.05)
    fit = calibrate_sensors(backend, sensor_poses(s.tags.start.xy, 0.05),
                            reference_height=0.05).fit
    assert fit.common_offset_identified
    assert np.all(np.abs(fit.offsets - backend.true_offsets) <= 3.0 * fit.offsets_std)
    assert np.all(fit.offsets_std < 0.1e-3)


def test_over_the_floor_without_reference_the_common_offset_is_unidentifiable():
    s = load_scenario("acrobot", EXACT_GEOMETRY, seed=3)
    backend = SimulationBackend(s)
    fit = calibrate_sensors(backend, sensor_poses(s.tags.start.xy, 0.0)).fit
    assert not fit.common_offset_identified
    assert any("confounded" in n for n in fit.notes)
    truth = backend.true_offsets - backend.true_offsets.mean()
    assert np.all(np.abs(fit.offsets - truth) <= 3.0 * fit.offsets_std)


@pytest.mark.parametrize("seed", [0, 1])
def test_tag_mounting_and_camera_world_are_recovered_within_three_sigma(seed):
    """A camera whose only errors are the ones the hand–eye model has (its pose, the tag's
    mounting) and the frame noise; its other errors (focal, size bias, …) depend on where the
    tag is and are absorbed only near the calibration poses."""
    s = load_scenario("acrobot", EXACT_GEOMETRY, seed=seed)
    backend = SimulationBackend(s)
    cam = backend.world.camera
    assert isinstance(cam, StatisticalCamera)
    spec = cam.spec.only("extrinsic_lateral_std", "extrinsic_depth_std",
                         "extrinsic_rotation_std", "mount_position_std", "mount_rotation_std",
                         "noise_center_std", "noise_size_std", "noise_rotation_std")
    cam = StatisticalCamera(spec, cam.tags, np.random.default_rng(100 + seed))
    backend.world.camera = cam
    mount = cam.errors.tags["mp"].mount
    assert mount is not None
    x_true = backend.nominal_mounting @ mount
    y_true = cam.estimated_pose @ spatial.se3_inv(spec.pose)
    fit = calibrate_hand_eye(backend, hand_eye_poses(s.tags.start.xy, 0.2)).fit
    assert fit.rank == 12
    ex = spatial.se3_log(spatial.se3_inv(fit.tag_mounting) @ x_true)
    ey = spatial.se3_log(y_true @ spatial.se3_inv(fit.camera_world))
    assert np.all(np.abs(ex) <= 3.0 * fit.tag_mounting_std)
    assert np.all(np.abs(ey) <= 3.0 * fit.camera_world_std)


@pytest.mark.parametrize("seed", [0, 2])
def test_the_calibrated_runs_floors_shrink(seed, tmp_path):
    """A robot whose geometry is known to 0.2 / 0.1 mm, a short run that settles and holds over
    the start tag (flat floor; the path starts 0.1 s before the end): with the gauge calibration both floors fall under the
    goals (0.3 mm, 0.3°), and so does the true final distance error."""
    s = load_scenario("acrobot", ("simulation.duration=8", "trajectory.start_time=7.9",
                                  "robot.errors.exit_point_std=0.0002",
                                  "robot.errors.anchor_std=0.0001"), seed=seed)
    r = calibrated_floors(s, tmp_path, cases=("before", "gauge"), samples=4)
    before, after = r["before"], r["gauge"]
    assert after["distance_floor_mm"] < before["distance_floor_mm"]
    assert after["orientation_floor_deg"] < before["orientation_floor_deg"]
    assert after["distance_floor_mm"] <= 0.3
    assert after["orientation_floor_deg"] <= 0.3
    assert abs(after["final_distance_error_mm"]) < abs(before["final_distance_error_mm"])


def test_cli_writes_a_file_the_scenario_reads(tmp_path, capsys):
    out = tmp_path / "cal.json"
    assert main(["-q", "calibrate", "sensors", "--out", str(out), "--samples", "3"]) == 0
    text = capsys.readouterr().out
    assert "confounded with the plane's height" in text
    assert main(["-q", "calibrate", "tag-mount", "--out", str(out), "--samples", "3"]) == 0
    data = json.loads(out.read_text())
    assert data["format"] == "cdpr-follow calibration" and data["version"] == 1
    assert {"sensors", "tag_mount"} <= set(data)  # the second run kept the first's block
    assert data["sensors"]["common_offset_identified"] is False
    s = dataclasses.replace(load_scenario("acrobot"), calibration=CalibrationConfig(str(out)))
    exp = build_experiment(s)
    assert np.allclose(exp.metric_settings.distance_correction, data["sensors"]["offsets_m"])
    # a relative path in a scenario file is relative to its folder
    (tmp_path / "scene.toml").write_text('[calibration]\nfile = "cal.json"\n')
    loaded = load_scenario(str(tmp_path / "scene.toml"))
    assert loaded.calibration.file == str(out.resolve())


def test_a_bad_calibration_file_is_refused_naming_the_field(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "cdpr-follow calibration", "version": 99}))
    s = dataclasses.replace(load_scenario("acrobot"), calibration=CalibrationConfig(str(bad)))
    with pytest.raises(ScenarioError, match=r"^calibration\.file: .*newer"):
        build_experiment(s)
    s = dataclasses.replace(s, calibration=CalibrationConfig(str(tmp_path / "none.json")))
    with pytest.raises(ScenarioError, match=r"^calibration\.file: .*no such file"):
        build_experiment(s)


def test_the_controller_applies_every_block_of_the_file(tmp_path):
    """Offsets subtracted from the readings, the calibrated mounting, the camera's world."""
    from cdprfollow.control.controller import Measurements
    from cdprfollow.study.build import mp_tag_mounting

    s0 = load_scenario("acrobot")
    mount = mp_tag_mounting(s0) @ spatial.se3_exp([0.002, -0.001, 0.003, 0.01, 0.0, -0.02])
    world = spatial.se3_exp([0.01, 0.02, -0.005, 0.0, 0.005, 0.01])
    out = tmp_path / "cal.json"
    out.write_text(json.dumps({"format": "cdpr-follow calibration", "version": 1,
                               "sensors": {"offsets_m": [0.001, -0.002, 0.0005]},
                               "tag_mount": {"pose": mount.tolist()},
                               "camera": {"camera_world": world.tolist()}}))
    exp = build_experiment(dataclasses.replace(s0, calibration=CalibrationConfig(str(out))))
    detection = spatial.make_pose(np.diag([1.0, -1.0, -1.0]), [0.6, 0.37, 0.25]) @ mount
    result = exp.controller.update(Measurements(time=0.0, distances=np.full(3, 0.2),
                                                tags={"mp": world @ detection}))
    assert result.platform_pose is not None
    assert np.allclose(result.platform_pose, detection @ spatial.se3_inv(mount), atol=1e-12)
    # e1 = corrected reading − s*: the offsets were subtracted
    assert np.allclose(result.e1, -np.array([0.001, -0.002, 0.0005]), atol=1e-12)


def test_the_motion_metrics_take_the_calibrated_offsets_out(tmp_path):
    """A calibration file with the sensors' true offsets: the controller holds the true
    distances at s*, so each beam's floor is s* itself; the motion metrics must measure the
    deviations against that floor, not against s* minus the offsets it has taken out."""
    s = load_scenario("acrobot", ("simulation.duration=12", "trajectory.start_time=8"))
    offsets = build_experiment(s).world.sensors.calibration_offsets
    out = tmp_path / "cal.json"
    assert main(["-q", "calibrate", "sensors", "--out", str(out), "--samples", "3"]) == 0
    data = json.loads(out.read_text())
    data["sensors"]["offsets_m"] = [float(o) for o in offsets]
    out.write_text(json.dumps(data))
    cal = run_experiment(dataclasses.replace(s, calibration=CalibrationConfig(str(out))), None,
                         make_figures=False)
    dev = cal.metrics["motion"]["true"]
    # on the floor before the crease each beam holds its floor to within the noise (0.2 mm
    # a reading; 1 mm is 5σ), where the uncorrected offsets would show as they are
    assert float(np.max(np.abs(offsets))) * 1e3 > 2.0
    for i in range(3):
        assert dev[f"beam_{i + 1}"]["segments"]["approach"]["max_mm"] < 1.0
    assert cal.metrics["motion"]["tilt"]["off_creases"]["rms_deg"] < 0.5
