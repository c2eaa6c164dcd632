"""The statistical camera: each error's closed form, what cancels, visibility, calibration."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from cdprfollow.errors import ModelError
from cdprfollow.sim.sensors.camera import (
    CameraSpec,
    StatisticalCamera,
    TagObservation,
    TagSpec,
    look_at,
)
from cdprfollow.model.spatial import is_rotation, make_pose, rotation_about, se3_inv, so3_log
from cdprfollow.control.trajectory import target_pose_from_tag

# Round-off on poses of metre size composed through a handful of 4×4 products.
EXACT = 1e-12

# ---------------------------------------------------------------------------- the paper's scene
# Camera in front of the 1.2 m cell looking down into it; the target tag on the panel, its
# normal tilted 20° about x_w towards −y (towards the camera); the platform s* = 0.2 m above
# it, parallel to it; the 64 mm tag on the platform's side face that looks at the camera.
EYE = (-0.3, -0.6, 0.85)  # the built-in scenario's camera
LOOK = (0.5, 0.45, 0.2)
PAPER_OFFSETS_MM = np.array([35.0, 50.0, 36.0])  # §III-C, Fig. 8
# ᵖT_tag of the MP tag: at (0, 0.09, −0.075) m, z_tag = +y_p, x_tag = x_p (so y_tag = −z_p).
MOUNT = make_pose(np.column_stack([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),
                  [0.0, 0.09, -0.075])
TAGS = (TagSpec("target", 0.08), TagSpec("mp", 0.064, on_platform=True))


def paper_scene(tilt_deg: float = 20.0) -> tuple[np.ndarray, np.ndarray]:
    """True ʷT_target and ʷT_p (platform s* above the target, parallel to it)."""
    target = make_pose(rotation_about([1.0, 0.0, 0.0], math.radians(tilt_deg)),
                       [0.6, 0.85, 0.10])
    return target, target_pose_from_tag(target, 0.2)


def paper_camera(seed: int, **changes: float) -> StatisticalCamera:
    spec = CameraSpec(pose=look_at(EYE, LOOK))
    if changes:
        spec = CameraSpec(pose=spec.pose, **changes)
    return StatisticalCamera(spec, TAGS, np.random.default_rng(seed))


def observe_scene(cam: StatisticalCamera, target: np.ndarray, platform: np.ndarray) -> dict:
    return cam.observe({"target": target, "mp": platform @ MOUNT})


def platform_in_target_frame(obs: dict) -> np.ndarray:
    """ᵗT_p from two tag poses: the platform's from its tag through the nominal mounting."""
    return se3_inv(obs["target"]) @ obs["mp"] @ se3_inv(MOUNT)


def camera_frame(cam: StatisticalCamera, pose_w: np.ndarray) -> np.ndarray:
    """A world pose in the *believed* camera frame (where the estimation happens)."""
    return se3_inv(cam.estimated_pose) @ pose_w


# A camera at the world origin (F_c = F_w) and a tag that faces it: z_tag = −z_c.
FACING = np.diag([1.0, -1.0, -1.0])


def origin_camera(spec_changes: dict | None = None, tags=None, seed: int = 0,
                  only: tuple[str, ...] | None = None) -> StatisticalCamera:
    spec = CameraSpec(pose=np.eye(4), **(spec_changes or {}))
    if only is not None:
        spec = spec.only(*only)
    tags = tags if tags is not None else (TagSpec("a", 0.08), TagSpec("b", 0.064))
    return StatisticalCamera(spec, tags, np.random.default_rng(seed))


def facing_tag(position, view_angle: float = 0.0, axis=(1.0, 0.0, 0.0)) -> np.ndarray:
    """A tag at ``position`` (F_c) facing the camera, then turned by ``view_angle`` about
    ``axis`` of its own frame (the angle between its normal and the direction to the camera
    when it sits on the optical axis)."""
    return make_pose(FACING @ rotation_about(axis, view_angle), position)


# ---------------------------------------------------------------------------- geometry


def test_look_at_axes() -> None:
    eye, look = (0.6, -0.75, 0.85), (0.6, 0.55, 0.25)  # straight ahead along +y_w
    pose = look_at(eye, look)
    r = pose[:3, :3]
    assert is_rotation(r)
    forward = np.subtract(look, eye) / np.linalg.norm(np.subtract(look, eye))
    np.testing.assert_allclose(r[:, 2], forward, atol=EXACT)
    np.testing.assert_allclose(r[:, 0], [1.0, 0.0, 0.0], atol=EXACT)  # right = +x_w here
    assert r[2, 1] < 0.0  # y_c points down in the world
    np.testing.assert_allclose(pose[:3, 3], eye, atol=EXACT)
    with pytest.raises(ModelError, match="eye and target"):
        look_at(eye, eye)
    with pytest.raises(ModelError, match="parallel"):
        look_at((0.0, 0.0, 1.0), (0.0, 0.0, 0.0))


def test_project_is_the_true_pinhole() -> None:
    cam = paper_camera(0)
    s = cam.spec
    assert cam.project(LOOK) == pytest.approx((s.cx, s.cy), abs=1e-9)
    pc = np.array([0.1, -0.05, 1.2])
    pw = s.pose[:3, :3] @ pc + s.pose[:3, 3]
    u, v = cam.project(pw)
    assert u == pytest.approx(s.fx * 0.1 / 1.2 + s.cx, abs=1e-9)
    assert v == pytest.approx(s.fy * -0.05 / 1.2 + s.cy, abs=1e-9)
    behind = s.pose[:3, :3] @ np.array([0.0, 0.0, -1.0]) + s.pose[:3, 3]
    uu, vv = cam.project(np.stack([pw, behind]))
    assert uu.shape == (2,) and math.isnan(uu[1]) and math.isnan(vv[1])
    with pytest.raises(ModelError, match="shape"):
        cam.project(np.zeros((2, 2)))


def test_paper_scene_is_in_view() -> None:
    # The calibration below relies on both tags being detected at 1.5–1.8 m.
    target, platform = paper_scene()
    cam = paper_camera(0)
    obs = observe_scene(cam, target, platform)
    assert set(obs) == {"target", "mp"}
    for name, pose in (("target", target), ("mp", platform @ MOUNT)):
        depth = (se3_inv(cam.spec.pose) @ pose)[2, 3]
        assert 1.4 < depth < 1.9, name


# ---------------------------------------------------------------------------- each error alone


def test_perfect_camera_is_exact() -> None:
    target, platform = paper_scene()
    spec = CameraSpec(pose=look_at(EYE, LOOK)).scaled(bias=0.0, noise=0.0)
    cam = StatisticalCamera(spec, TAGS, np.random.default_rng(3))
    obs = observe_scene(cam, target, platform)
    np.testing.assert_allclose(obs["target"], target, atol=EXACT)
    np.testing.assert_allclose(obs["mp"], platform @ MOUNT, atol=EXACT)


EXTRINSIC = ("extrinsic_lateral_std", "extrinsic_depth_std", "extrinsic_rotation_std")


@pytest.mark.parametrize("seed", range(10))
def test_extrinsic_error_cancels_in_the_relative_pose(seed: int) -> None:
    target, platform = paper_scene()
    spec = CameraSpec(pose=look_at(EYE, LOOK)).only(*EXTRINSIC)
    cam = StatisticalCamera(spec, TAGS, np.random.default_rng(seed))
    obs = observe_scene(cam, target, platform)
    # The absolute estimates are off (so the test means something) ...
    assert np.linalg.norm(obs["target"][:3, 3] - target[:3, 3]) > 1e-3
    # ... their relative pose is exact.
    rel_true = se3_inv(target) @ platform
    np.testing.assert_allclose(platform_in_target_frame(obs), rel_true, atol=1e-9)


def test_extrinsic_error_is_in_the_camera_frame() -> None:
    # ʷT̂_c = ʷT_c · δT_ext: a depth-only extrinsic error moves the believed camera centre
    # along its own optical axis.
    spec = CameraSpec(pose=look_at(EYE, LOOK)).only("extrinsic_depth_std")
    cam = StatisticalCamera(spec, TAGS, np.random.default_rng(0))
    np.testing.assert_allclose(cam.estimated_pose, spec.pose @ cam.errors.extrinsic, atol=EXACT)
    shift = cam.estimated_pose[:3, 3] - spec.pose[:3, 3]
    assert np.linalg.norm(shift) > 0.0
    np.testing.assert_allclose(np.cross(shift, spec.pose[:3, 2]), 0.0, atol=EXACT)
    np.testing.assert_allclose(cam.estimated_pose[:3, :3], spec.pose[:3, :3], atol=EXACT)


@given(seed=st.integers(0, 2**31), dp=st.tuples(*[st.floats(-0.15, 0.15)] * 3),
       dr=st.tuples(*[st.floats(-0.4, 0.4)] * 3), scale=st.floats(0.1, 5.0))
@settings(max_examples=60, deadline=None)
def test_extrinsic_error_cancels_anywhere(seed, dp, dr, scale) -> None:
    target, platform = paper_scene()
    platform = make_pose(platform[:3, :3] @ rotation_about(dr, np.linalg.norm(dr))
                         if np.linalg.norm(dr) > 0 else platform[:3, :3],
                         platform[:3, 3] + np.array(dp))
    base = CameraSpec(pose=look_at(EYE, LOOK))
    spec = CameraSpec(pose=base.pose, **{n: getattr(base, n) * scale for n in EXTRINSIC}).only(
        *EXTRINSIC)
    cam = StatisticalCamera(spec, TAGS, np.random.default_rng(seed))
    obs = observe_scene(cam, target, platform)
    assume(set(obs) == {"target", "mp"})
    np.testing.assert_allclose(platform_in_target_frame(obs), se3_inv(target) @ platform,
                               atol=1e-9)


@pytest.mark.parametrize("seed", range(5))
def test_focal_error_scales_depth_and_shifts_the_relative_position_by_eps_dz(seed: int) -> None:
    target, platform = paper_scene()
    spec = CameraSpec(pose=look_at(EYE, LOOK), focal_std=0.02).only("focal_std")
    cam = StatisticalCamera(spec, TAGS, np.random.default_rng(seed))
    eps = cam.errors.focal
    assert abs(eps) > 0.0
    obs = observe_scene(cam, target, platform)
    cw = se3_inv(cam.spec.pose)
    depth = {}
    for name, pose in (("target", target), ("mp", platform @ MOUNT)):
        true_c = (cw @ pose)[:3, 3]
        est_c = (cw @ obs[name])[:3, 3]
        # Pinhole: (X, Y, Z) is estimated at (X, Y, Z (1 + ε_f)).
        np.testing.assert_allclose(est_c, true_c * [1.0, 1.0, 1.0 + eps], atol=EXACT)
        np.testing.assert_allclose(obs[name][:3, :3], pose[:3, :3], atol=EXACT)
        depth[name] = true_c[2]
    # Relative position: shifted by ε_f ΔZ along the optical axis, seen in the target frame.
    shift_c = np.array([0.0, 0.0, eps * (depth["mp"] - depth["target"])])
    shift_t = target[:3, :3].T @ cam.spec.pose[:3, :3] @ shift_c
    expected = (se3_inv(target) @ platform)[:3, 3] + shift_t
    np.testing.assert_allclose(platform_in_target_frame(obs)[:3, 3], expected, atol=EXACT)


def test_principal_point_error_turns_the_lines_of_sight() -> None:
    cam = origin_camera({"principal_point_std": 5.0}, only=("principal_point_std",), seed=1)
    dcx, dcy = cam.errors.principal_point
    for p in ([0.0, 0.0, 1.0], [0.2, -0.1, 1.4], [-0.3, 0.2, 1.8]):
        est = cam.observe({"a": facing_tag(p)})["a"]
        x, y, z = p
        np.testing.assert_allclose(
            est[:3, 3], [x - dcx * z / cam.spec.fx, y - dcy * z / cam.spec.fy, z], atol=EXACT
        )


def test_distortion_residual_depends_on_the_image_position() -> None:
    cam = origin_camera({"distortion_std": 0.05}, only=("distortion_std",), seed=2)
    k = cam.errors.distortion
    assert abs(k) > 0.0
    # At the principal point: no error at all.
    np.testing.assert_allclose(cam.observe({"a": facing_tag([0, 0, 1.2])})["a"][:3, 3],
                               [0, 0, 1.2], atol=EXACT)
    for p in ([0.3, 0.0, 1.2], [0.25, -0.2, 1.5]):
        x, y, z = p
        xn, yn = x / z, y / z
        kr2 = k * (xn * xn + yn * yn)
        z_est = z / (1.0 + 2.0 * kr2)  # apparent size magnified by 1 + 2 k r²
        expected = z_est * np.array([xn * (1 + kr2), yn * (1 + kr2), 1.0])
        est = cam.observe({"a": facing_tag(p)})["a"]
        np.testing.assert_allclose(est[:3, 3], expected, atol=EXACT)


def test_printed_size_error_scales_along_the_line_of_sight() -> None:
    cam = origin_camera({"size_std": 0.02}, only=("size_std",), seed=4)
    p = {"a": np.array([0.1, 0.05, 1.3]), "b": np.array([-0.2, 0.1, 1.6])}
    obs = cam.observe({n: facing_tag(v) for n, v in p.items()})
    for n, v in p.items():
        eps = cam.errors.tags[n].size
        np.testing.assert_allclose(obs[n][:3, 3], (1.0 + eps) * v, atol=EXACT)
    assert cam.errors.tags["a"].size != cam.errors.tags["b"].size  # per tag, not common


def test_apparent_size_bias_grows_with_distance() -> None:
    cam = origin_camera(only=("size_bias_std",), seed=5)
    b = cam.errors.tags["a"].size_bias_px
    f = math.sqrt(cam.spec.fx * cam.spec.fy)
    errors = []
    for z in (0.8, 1.2, 1.8):
        est = cam.observe({"a": facing_tag([0.0, 0.0, z])})["a"]
        s = f * 0.08 / z  # apparent side (px)
        assert est[2, 3] == pytest.approx(z * s / (s + b), abs=EXACT)
        errors.append(abs(est[2, 3] - z))
    assert errors[0] < errors[1] < errors[2]


@pytest.mark.parametrize("view_deg", [0.0, 30.0, 60.0, 75.0])
def test_tag_normal_error_grows_as_one_over_cos_of_the_view_angle(view_deg: float) -> None:
    cam = origin_camera(only=("normal_std",), seed=6)
    tilt = np.array(cam.errors.tags["a"].normal_tilt)
    phi = math.radians(view_deg)
    true = facing_tag([0.0, 0.0, 1.0], phi)
    est = cam.observe({"a": true})["a"]
    err = so3_log(true[:3, :3].T @ est[:3, :3])  # in the tag frame
    np.testing.assert_allclose(err, [tilt[0] / math.cos(phi), tilt[1] / math.cos(phi), 0.0],
                               atol=1e-12)
    np.testing.assert_allclose(est[:3, 3], true[:3, 3], atol=EXACT)  # position untouched


def test_yaw_error_is_about_the_normal_and_does_not_grow() -> None:
    cam = origin_camera(only=("normal_yaw_std",), seed=7)
    yaw = cam.errors.tags["a"].normal_yaw
    for view in (0.0, 1.0):
        true = facing_tag([0.0, 0.0, 1.0], view)
        est = cam.observe({"a": true})["a"]
        np.testing.assert_allclose(so3_log(true[:3, :3].T @ est[:3, :3]), [0, 0, yaw],
                                   atol=1e-12)


def test_mounting_error_only_on_platform_tags() -> None:
    tags = (TagSpec("a", 0.08), TagSpec("mp", 0.064, on_platform=True))
    cam = origin_camera(only=("mount_position_std", "mount_rotation_std"), tags=tags, seed=8)
    mount = cam.errors.tags["mp"].mount
    assert cam.errors.tags["a"].mount is None
    assert mount is not None and is_rotation(mount[:3, :3])
    assert 0.0 < np.linalg.norm(mount[:3, 3]) < 0.05
    nominal = {"a": facing_tag([-0.1, 0.0, 1.2]), "mp": facing_tag([0.1, 0.0, 1.2])}
    obs = cam.observe(nominal)
    np.testing.assert_allclose(obs["a"], nominal["a"], atol=EXACT)
    np.testing.assert_allclose(obs["mp"], nominal["mp"] @ mount, atol=EXACT)


# ---------------------------------------------------------------------------- noise


def test_frame_noise_alone_is_small_and_as_derived() -> None:
    # 64 mm tag at 1.5 m on the optical axis, facing the camera, noise only.
    n_frames = 2000
    cam = origin_camera(only=("noise_center_std", "noise_size_std", "noise_rotation_std"),
                        tags=(TagSpec("mp", 0.064),), seed=9)
    s = cam.spec
    true = facing_tag([0.0, 0.0, 1.5])
    est = np.array([cam.observe({"mp": true})["mp"] for _ in range(n_frames)])
    pos = est[:, :3, 3]
    rot = np.array([so3_log(true[:3, :3].T @ e[:3, :3]) for e in est])
    # Derived σ: depth Z σ_s / s with s = f S / Z, i.e. Z² σ_s / (f S); lateral Z σ_c / f.
    z, f = 1.5, math.sqrt(s.fx * s.fy)
    sigma = np.array([z * s.noise_center_std / s.fx, z * s.noise_center_std / s.fy,
                      z * z * s.noise_size_std / (f * 0.064)])
    rel_se = 1.0 / math.sqrt(2 * n_frames)  # standard error of a sample std, relative
    np.testing.assert_allclose(pos.std(axis=0), sigma, rtol=5 * rel_se)
    np.testing.assert_allclose(pos.mean(axis=0), true[:3, 3],
                               atol=5 * sigma.max() / math.sqrt(n_frames))
    np.testing.assert_allclose(rot.std(axis=0), s.noise_rotation_std, rtol=5 * rel_se)
    # The paper's Fig. 7a: frame-to-frame scatter ≲ 10 mm, mostly along the optical axis.
    assert np.linalg.norm(pos.std(axis=0)) < 0.010
    assert pos[:, 2].std() > 5 * max(pos[:, 0].std(), pos[:, 1].std())


def test_per_run_errors_are_drawn_once_and_reproducible() -> None:
    target, platform = paper_scene()
    a, b = paper_camera(11), paper_camera(11)
    assert a.errors.focal == b.errors.focal
    np.testing.assert_array_equal(a.errors.extrinsic, b.errors.extrinsic)
    oa, ob = observe_scene(a, target, platform), observe_scene(b, target, platform)
    for n in oa:
        np.testing.assert_array_equal(oa[n], ob[n])
    assert paper_camera(12).errors.focal != a.errors.focal
    # With noise off, successive frames agree: the bias does not change between frames.
    quiet = paper_camera(11, noise_center_std=0.0, noise_size_std=0.0, noise_rotation_std=0.0)
    f1, f2 = observe_scene(quiet, target, platform), observe_scene(quiet, target, platform)
    np.testing.assert_array_equal(f1["mp"], f2["mp"])


def test_a_tags_noise_does_not_depend_on_the_other_tags_in_view() -> None:
    poses = {"a": facing_tag([-0.1, 0.0, 1.2]), "b": facing_tag([0.1, 0.0, 1.2])}
    both = origin_camera(seed=13).observe(poses)
    for name in poses:
        alone = origin_camera(seed=13).observe({name: poses[name]})
        np.testing.assert_array_equal(both[name], alone[name])


# ---------------------------------------------------------------------------- visibility


@pytest.mark.parametrize(
    ("pose", "seen"),
    [
        (facing_tag([0.0, 0.0, 1.0]), True),
        (facing_tag([0.0, 0.0, -1.0]), False),  # behind the camera
        (make_pose(np.eye(3), [0.0, 0.0, -1.0]), False),  # behind, "facing" it from behind
        (facing_tag([1.0, 0.0, 1.0]), False),  # outside the image
        (facing_tag([0.0, 0.8, 1.0]), False),  # below the image
        (facing_tag([(600 - 319.5) / 566.0, 0.0, 1.0]), True),  # near the edge, all inside
        (facing_tag([(620 - 319.5) / 566.0, 0.0, 1.0]), False),  # centre in, corners out
        (facing_tag([0.0, 0.0, 1.0], math.pi / 2), False),  # edge-on
        (facing_tag([0.0, 0.0, 1.0], math.pi), False),  # facing away
        (facing_tag([0.0, 0.0, 0.02]), False),  # closer than min_depth
    ],
)
def test_visibility(pose: np.ndarray, seen: bool) -> None:
    cam = origin_camera(only=())
    assert ("a" in cam.observe({"a": pose})) is seen


def test_view_angle_limit() -> None:
    # min_size_px = 0 isolates the angle criterion from the foreshortened-size one.
    cam = origin_camera({"min_size_px": 0.0}, only=())
    limit = cam.spec.max_view_angle
    assert "a" in cam.observe({"a": facing_tag([0, 0, 1.0], limit - 0.02)})
    assert "a" not in cam.observe({"a": facing_tag([0, 0, 1.0], limit + 0.02)})
    assert "a" in cam.observe({"a": facing_tag([0, 0, 1.0], -(limit - 0.02), (0, 1, 0))})


def test_too_small_to_decode() -> None:
    cam = origin_camera(only=(), tags=(TagSpec("a", 0.064),))
    f = math.sqrt(cam.spec.fx * cam.spec.fy)
    z_limit = f * 0.064 / cam.spec.min_size_px  # apparent side = min_size_px
    assert "a" in cam.observe({"a": facing_tag([0, 0, 0.95 * z_limit])})
    assert "a" not in cam.observe({"a": facing_tag([0, 0, 1.05 * z_limit])})


def test_missing_unknown_and_bad_poses() -> None:
    cam = origin_camera()
    assert cam.observe({}) == {}
    assert set(cam.observe({"b": facing_tag([0, 0, 1.0])})) == {"b"}
    with pytest.raises(ModelError, match="unknown tag 'zz'"):
        cam.observe({"zz": facing_tag([0, 0, 1.0])})
    with pytest.raises(ModelError, match="4×4"):
        cam.observe({"a": np.eye(3)})
    bad = facing_tag([0, 0, 1.0])
    bad[0, 3] = np.nan
    with pytest.raises(ModelError, match="not finite"):
        cam.observe({"a": bad})


# ---------------------------------------------------------------------------- calibration


def test_calibration_matches_the_papers_offsets() -> None:
    """Over 200 draws, the platform position error in the target frame has the paper's order.

    The paper's (35, 50, 36) mm are one run's offsets (Fig. 8); the window is a factor 1.6 per
    axis (the sampling error of an RMS over 200 draws is 1/√400 = 5 %, far inside it) and a
    norm of 40–90 mm (e_p = 50 mm, σ_v = 70 mm). The depth direction of the camera must be
    the worst one. The defaults are the rendered pipeline's calibration errors, and the model
    agrees with that pipeline (tests/sim/test_rendered_camera.py).
    """
    target, platform = paper_scene()
    rel_true = (se3_inv(target) @ platform)[:3, 3]
    errs, errs_cam = [], []
    for seed in range(200):
        cam = paper_camera(seed)
        obs = observe_scene(cam, target, platform)
        errs.append(platform_in_target_frame(obs)[:3, 3] - rel_true)
        # The same, as a world-frame difference of positions, in the camera axes.
        diff_est = (obs["mp"] @ se3_inv(MOUNT))[:3, 3] - obs["target"][:3, 3]
        errs_cam.append(cam.spec.pose[:3, :3].T @ (diff_est - (platform - target)[:3, 3]))
    e = np.array(errs) * 1e3
    rms = np.sqrt((e**2).mean(axis=0))
    norm = math.sqrt((e**2).sum(axis=1).mean())
    assert np.all(rms > PAPER_OFFSETS_MM / 1.6) and np.all(rms < PAPER_OFFSETS_MM * 1.6), rms
    assert 40.0 < norm < 90.0, norm
    rms_cam = np.sqrt((np.array(errs_cam) ** 2).mean(axis=0))
    assert rms_cam[2] > 2.0 * max(rms_cam[0], rms_cam[1]), rms_cam


def test_noise_is_small_against_the_bias_in_the_paper_scene() -> None:
    # Within one run, frames scatter by a few mm per axis (the paper's Fig. 7a: ≲ 10 mm)
    # around an offset of tens of mm.
    target, platform = paper_scene()
    cam = paper_camera(21)
    rel = np.array([platform_in_target_frame(observe_scene(cam, target, platform))[:3, 3]
                    for _ in range(300)])
    assert np.all(rel.std(axis=0) < 0.010), rel.std(axis=0)


# ---------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"fx": 0.0}, "fx"),
        ({"fy": -1.0}, "fy"),
        ({"width": 0}, "width"),
        ({"height": 480.5}, "height"),
        ({"period": 0.0}, "period"),
        ({"latency": -0.01}, "latency"),
        ({"max_view_angle": math.pi / 2}, "max_view_angle"),
        ({"focal_std": -0.1}, "focal_std"),
        ({"noise_size_std": math.nan}, "noise_size_std"),
        ({"cx": math.inf}, "cx"),
    ],
)
def test_spec_validation(changes: dict, field: str) -> None:
    with pytest.raises(ModelError, match=field):
        CameraSpec(pose=np.eye(4), **changes)


def test_spec_pose_validation() -> None:
    with pytest.raises(ModelError, match="pose"):
        CameraSpec(pose=np.eye(3))
    with pytest.raises(ModelError, match="pose"):
        CameraSpec(pose=np.diag([2.0, 1.0, 1.0, 1.0]))


def test_spec_helpers() -> None:
    spec = CameraSpec(pose=np.eye(4))
    zero = spec.scaled(0.0, 0.0)
    assert zero.normal_std == 0.0 and zero.noise_size_std == 0.0 and zero.fx == spec.fx
    half = spec.scaled(bias=0.5)
    assert half.normal_std == pytest.approx(0.5 * spec.normal_std)
    assert half.noise_size_std == spec.noise_size_std
    only = spec.only("focal_std")
    assert only.focal_std == spec.focal_std and only.size_bias_std == 0.0
    with pytest.raises(ModelError, match="unknown error field"):
        spec.only("focal")
    with pytest.raises(ModelError, match="bias"):
        spec.scaled(bias=-1.0)
    assert not spec.pose.flags.writeable


def test_tag_and_camera_arguments() -> None:
    with pytest.raises(ModelError, match="size"):
        TagSpec("a", 0.0)
    with pytest.raises(ModelError, match="name"):
        TagSpec("", 0.08)
    spec = CameraSpec(pose=np.eye(4))
    with pytest.raises(ModelError, match="unique"):
        StatisticalCamera(spec, [TagSpec("a", 0.08), TagSpec("a", 0.064)],
                          np.random.default_rng(0))
    with pytest.raises(ModelError, match="Generator"):
        StatisticalCamera(spec, [TagSpec("a", 0.08)],
                          np.random.RandomState(0))  # type: ignore[arg-type]
    obs = TagObservation("a", np.eye(4))
    assert obs.name == "a"


def test_scenario_calibration_defaults_are_the_models_defaults(default_scenario) -> None:
    """One set of numbers: the scenario's calibration errors are CameraSpec's and RenderSpec's
    defaults, and the built cameras draw them (times ``camera.error_scale``)."""
    from cdprfollow.study.build import build_experiment
    from cdprfollow.study.scenario import load_scenario
    from cdprfollow.sim.sensors.rendered import RenderSpec

    c = default_scenario.camera
    spec, render = CameraSpec(pose=np.eye(4)), RenderSpec()
    assert (c.focal_std, c.principal_point_std, c.distortion_std, c.print_size_std,
            c.mount_position_std) == (spec.focal_std, spec.principal_point_std,
                                      spec.distortion_std, spec.size_std,
                                      spec.mount_position_std)
    assert math.radians(c.mount_rotation_std_deg) == pytest.approx(spec.mount_rotation_std)
    assert (c.reference_position_std, c.blur) == (render.reference_position_std,
                                                 render.blur_sigma)
    assert math.radians(c.reference_rotation_std_deg) == pytest.approx(
        render.reference_rotation_std)
    built = build_experiment(load_scenario("acrobot", ["camera.focal_std=0.03",
                                                       "camera.error_scale=0.5"])).world.camera
    assert built.spec.focal_std == pytest.approx(0.015)
