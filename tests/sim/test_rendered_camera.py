"""The rendered camera: real AprilTag bitmaps, a real detector, the calibration chain."""

from __future__ import annotations

import math

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

from cdprfollow.errors import ModelError  # noqa: E402
from cdprfollow.sim.sensors.camera import CameraSpec, TagSpec, look_at  # noqa: E402
from cdprfollow.sim.sensors.rendered import RenderedCamera, RenderSpec, tag_bitmap  # noqa: E402
from cdprfollow.model.spatial import make_pose, rotation_about, se3_inv, so3_log  # noqa: E402

CAMERA = look_at([0.0, -1.2, 0.6], [0.0, 0.0, 0.0])
REFERENCE = make_pose(translation=[-0.25, -0.1, 0.0])  # on the floor, facing up


def perfect_spec() -> CameraSpec:
    spec = CameraSpec(pose=CAMERA)
    return spec.scaled(bias=0.0, noise=0.0)


def tag_facing_camera(position, tilt_deg: float = 0.0) -> np.ndarray:
    """A tag at ``position``, its normal tilted by ``tilt_deg`` about x (towards the camera,
    which sees the floor 63° off its normal from this pose)."""
    return make_pose(rotation_about([1, 0, 0], math.radians(tilt_deg)), position)


def camera(spec: CameraSpec, render: RenderSpec | None = None, seed: int = 0) -> RenderedCamera:
    return RenderedCamera(spec, [TagSpec("target", 0.08), TagSpec("mp", 0.064, on_platform=True)],
                          np.random.default_rng(seed), REFERENCE, render=render)


def test_bitmap_has_the_white_border() -> None:
    img = tag_bitmap(2)
    assert img.shape == (80, 80)
    assert np.all(img[:8] == 255) and np.all(img[:, :8] == 255)  # white border cells
    assert np.all(img[8:16, 8:72] == 0)                           # black border cells


def test_known_pose_is_recovered_without_errors() -> None:
    """No calibration error, no noise: in the camera frame the only error is the detector's
    corner bias (≲ 0.15 px on a ≈ 30 px tag: ≲ 1 % of depth; the tilt, fixed by the
    foreshortening of the square, moves by ≈ 0.15 px / (30 px · sin 18°) ≈ 1°–2°)."""
    cam = camera(perfect_spec(), RenderSpec(noise_std=0.0, reference_position_std=0.0,
                                            reference_rotation_std=0.0, true_distortion=0.0))
    target = tag_facing_camera([0.05, 0.05, 0.0], tilt_deg=45.0)
    true_c = se3_inv(CAMERA) @ target
    corners = cam.detect(cam.render({"target": target}))["target"]
    est_c = cam._pose_in_camera("target", corners)
    depth = true_c[2, 3]
    assert abs(est_c[2, 3] - depth) < 0.01 * depth
    assert np.linalg.norm(est_c[:2, 3] - true_c[:2, 3]) < 1e-3
    assert np.degrees(np.linalg.norm(so3_log(true_c[:3, :3].T @ est_c[:3, :3]))) < 3.0
    # in F_w the reference tag's own estimate (seen 60° off its normal) adds its error
    est = cam.observe({"target": target})["target"]
    assert np.linalg.norm(est[:3, 3] - target[:3, 3]) < 0.02


def test_pixel_noise_spread_is_bounded() -> None:
    """With sensor noise, the frame-to-frame spread of the position follows the pixel noise:
    σ_Z ≈ Z² σ_px / (f S); with σ ≈ 2 gray levels the corners move ≲ 0.1 px → ≲ 5 mm."""
    cam = camera(perfect_spec(), RenderSpec(noise_std=2.0, true_distortion=0.0,
                                            reference_position_std=0.0,
                                            reference_rotation_std=0.0))
    target = tag_facing_camera([0.05, 0.05, 0.0], tilt_deg=45.0)
    pos = np.array([cam.observe({"target": target})["target"][:3, 3] for _ in range(20)])
    spread = pos.std(axis=0)
    assert np.all(spread < 5e-3), spread


def test_calibration_errors_bias_the_pose() -> None:
    """A focal error of 2 % moves the estimated depth by about 2 % (pinhole geometry)."""
    spec = CameraSpec(pose=CAMERA, focal_std=0.02).only("focal_std")
    base = camera(perfect_spec(), RenderSpec(noise_std=0.0, true_distortion=0.0,
                                             reference_position_std=0.0,
                                             reference_rotation_std=0.0))
    cam = camera(spec, RenderSpec(noise_std=0.0, true_distortion=0.0,
                                  reference_position_std=0.0, reference_rotation_std=0.0), seed=3)
    f_err = cam.k_est[0, 0] / cam.k_true[0, 0] - 1.0
    target = tag_facing_camera([0.05, 0.05, 0.0], tilt_deg=45.0)
    # in the camera frame (the reference chain would hide part of it)
    c0 = base._pose_in_camera("target", base.detect(base.render({"target": target}))["target"])
    c1 = cam._pose_in_camera("target", cam.detect(cam.render({"target": target}))["target"])
    assert c1[2, 3] / c0[2, 3] - 1.0 == pytest.approx(f_err, abs=0.003)


def test_tags_out_of_view_or_edge_on_are_absent() -> None:
    cam = camera(perfect_spec())
    behind = tag_facing_camera([0.0, -2.0, 0.0])
    edge_on = make_pose(rotation_about([1, 0, 0], math.radians(-26.0)), [0.05, 0.05, 0.0])
    away = make_pose(rotation_about([1, 0, 0], math.radians(180.0)), [0.05, 0.05, 0.0])
    out = cam.observe({"target": behind, "mp": edge_on})
    assert "target" not in out and "mp" not in out
    assert "target" not in cam.observe({"target": away})


def test_reference_tag_must_be_seen_first() -> None:
    hidden = make_pose(translation=[0.0, -3.0, 0.0])
    cam = RenderedCamera(perfect_spec(), [TagSpec("target", 0.08)], np.random.default_rng(0),
                         hidden)
    with pytest.raises(ModelError, match="reference tag is not detected"):
        cam.observe({"target": tag_facing_camera([0.0, 0.0, 0.0])})


def test_output_matches_the_statistical_camera_type() -> None:
    cam = camera(CameraSpec(pose=CAMERA))
    out = cam.observe({"target": tag_facing_camera([0.05, 0.05, 0.0], 45.0)})
    assert isinstance(out, dict)
    for pose in out.values():
        assert pose.shape == (4, 4) and np.allclose(pose[3], [0, 0, 0, 1])
    img = cam.draw_detections()
    assert img.shape == (480, 640, 3)


def test_closed_loop_with_the_rendered_camera() -> None:
    """The experiment runs on rendered frames and reaches the sensing floor (the true-error
    checks of the statistical camera; the accuracy ratio is reported, not gated)."""
    from cdprfollow.study.experiment import run_experiment
    from cdprfollow.study.scenario import load_scenario

    m = run_experiment(load_scenario("acrobot", ["camera.model=rendered"])).metrics
    assert m["completed"]
    assert abs(m["final_distance_error_mm"]) <= 3.0
    assert abs(abs(m["final_distance_error_mm"]) - m["distance_floor_mm"]) <= 1.0
    assert abs(m["final_orientation_error_deg"] - m["orientation_floor_deg"]) <= 0.5
    lo, hi = m["tension_band_n"]
    assert lo - 0.5 <= m["tension_min_n"] and m["tension_max_n"] <= hi


def test_camera_accuracy_command(tmp_path) -> None:
    from cdprfollow.cli import main

    out = tmp_path / "acc"
    assert main(["camera-accuracy", "--out", str(out), "--distances", "1.0,1.4",
                 "--angles", "0,45", "--seeds", "2", "--frames", "2"]) == 0
    lines = (out / "camera_accuracy.csv").read_text().splitlines()
    assert len(lines) == 1 + 2 * 2 * 2  # header, 2 models × 2 distances × 2 angles
    assert (out / "camera_accuracy.png").stat().st_size > 0
    assert main(["camera-accuracy", "--out", str(out), "--models", "magic"]) == 2


def test_the_platform_hides_the_tags_behind_it() -> None:
    """A world tag straight behind the platform's box (on the line of sight) is not detected;
    the platform's own tag, on the box's face, still is."""
    size = (0.18, 0.18, 0.15)
    mounting = make_pose(np.column_stack([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),
                         [0.0, 0.09, -0.075])  # on the +y_p face, z_tag = +y_p
    # the platform level (z_p down), its tag facing −y_w, i.e. towards the camera
    platform = make_pose(np.diag([1.0, -1.0, -1.0]), [0.0, -0.45, 0.1])
    target = tag_facing_camera([0.0, 0.0, 0.0], tilt_deg=45.0)
    spec, render = perfect_spec(), RenderSpec(noise_std=0.0)
    line = CAMERA[:3, 3] + 0.65 * (target[:3, 3] - CAMERA[:3, 3])
    assert abs(line[1] - platform[1, 3]) < 0.09 and 0.1 < line[2] < 0.25  # inside the box

    def seen(with_platform: bool) -> set[str]:
        kwargs = {"platform_size": size, "platform_mounting": mounting} if with_platform else {}
        cam = RenderedCamera(spec, [TagSpec("target", 0.08), TagSpec("mp", 0.064, True)],
                             np.random.default_rng(0), REFERENCE, render=render, **kwargs)
        return set(cam.observe({"target": target, "mp": platform @ mounting}))

    assert seen(False) >= {"target", "mp"}
    assert "target" not in seen(True) and "mp" in seen(True)
    with pytest.raises(ModelError, match="both"):
        RenderedCamera(spec, [], np.random.default_rng(0), REFERENCE, platform_size=size)


def test_both_models_agree_per_axis_on_the_default_scene() -> None:
    """Default calibration errors, the built-in scene at the end of the path (tags 1.5–1.75 m
    away): per camera axis, the RMS over calibration draws of the platform position error of
    the two models agree within a factor 2.5, and both have their worst axis along the depth
    (the paper's "worse along the optical axis"). 40 draws: an RMS is known to ±11 %. No
    draw picks IPPE's wrong solution for the platform tag (≈ 90° off, ≥ 100 mm through the
    mounting's lever arm), though its reprojection error is often the lower one."""
    from cdprfollow.study.build import build_camera, build_experiment, mp_tag_mounting
    from cdprfollow.study.scenario import load_scenario
    from cdprfollow.control.trajectory import target_pose_from_tag

    rms = {}
    for model in ("statistical", "rendered"):
        s = load_scenario("acrobot", [f"camera.model={model}"])
        world = build_experiment(s).world
        mount = mp_tag_mounting(s)
        platform = target_pose_from_tag(world.tag_poses["target"], s.task.desired_distance)
        r_wc = world.camera.spec.pose[:3, :3]
        errs, rots = [], []
        for seed in range(40):
            cam = build_camera(s, world.camera.spec, world.surface,
                               np.random.default_rng(1000 + seed))
            seen = [cam.observe({**world.tag_poses, "mp": platform @ mount}) for _ in range(2)]
            seen = [o for o in seen if "mp" in o]  # a tag 1.56 m away, 46° off: rarely missed
            assert seen, (model, seed)
            est = seen[-1]["mp"] @ se3_inv(mount)
            errs.append(r_wc.T @ (est[:3, 3] - platform[:3, 3]))
            rots.append(np.degrees(np.linalg.norm(so3_log(platform[:3, :3].T @ est[:3, :3]))))
        assert max(rots) < 15.0, (model, max(rots))
        rms[model] = np.sqrt(np.mean(np.square(errs), axis=0))
        assert np.argmax(rms[model]) == 2, (model, rms[model])
    ratio = rms["statistical"] / rms["rendered"]
    assert np.all(ratio < 2.5) and np.all(ratio > 1 / 2.5), (rms, ratio)
