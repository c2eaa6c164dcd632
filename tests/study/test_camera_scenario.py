"""The camera from a scenario file: resolution, intrinsics or field of view, pose, tag family;
one-line errors for inconsistent input; a tag out of the camera's view refused before the run."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cdprfollow.errors import ScenarioError
from cdprfollow.study.build import build_experiment, camera_intrinsics, camera_spec
from cdprfollow.study.scenario import load_scenario


def _spec(*overrides: str):
    return camera_spec(load_scenario("acrobot", overrides))


def test_defaults_are_the_cameras_of_before() -> None:
    s = _spec()
    assert (s.width, s.height, s.fx, s.fy, s.cx, s.cy) == (640, 480, 566.0, 566.0, 319.5, 239.5)


def test_intrinsics_from_focal_length_and_principal_point() -> None:
    s = _spec("camera.resolution=[1280, 960]", "camera.focal_length=[1100.0, 1105.0]",
              "camera.principal_point=[630.0, 470.0]")
    assert (s.width, s.height, s.fx, s.fy, s.cx, s.cy) == (1280, 960, 1100.0, 1105.0, 630.0, 470.0)
    assert _spec("camera.focal_length=[700.0]").fy == 700.0


def test_intrinsics_from_field_of_view() -> None:
    s = _spec("camera.fov_deg=90.0")
    assert s.fx == pytest.approx(320.0) and s.fy == pytest.approx(320.0)
    # the default focal length is the uEye's 59° horizontal field of view
    assert 2 * math.degrees(math.atan(320 / 566.0)) == pytest.approx(59.0, abs=0.5)


def test_up_vector_turns_the_image() -> None:
    a = _spec().pose
    b = _spec("camera.up=[0.0, 0.0, -1.0]").pose
    np.testing.assert_allclose(b[:3, 2], a[:3, 2])  # the same optical axis
    np.testing.assert_allclose(b[:3, 0], -a[:3, 0], atol=1e-12)  # upside down


@pytest.mark.parametrize("overrides, field", [
    (("camera.focal_length=[600.0]", "camera.fov_deg=60.0"), "camera.focal_length, camera.fov_deg"),
    (("camera.principal_point=[700.0, 200.0]",), "camera.principal_point"),
    (("camera.principal_point=[300.0]",), "camera.principal_point"),
    (("camera.focal_length=[1.0, 2.0, 3.0]",), "camera.focal_length"),
    (("camera.resolution=[640]",), "camera.resolution"),
    (("camera.distortion=[0.1, 0, 0, 0, 0, 0]",), "camera.distortion"),
])
def test_inconsistent_intrinsics_are_refused(overrides: tuple[str, ...], field: str) -> None:
    with pytest.raises(ScenarioError) as err:
        camera_intrinsics(load_scenario("acrobot", overrides))
    text = str(err.value)
    assert text.startswith(field + ":") and "\n" not in text


def test_zero_resolution_is_refused() -> None:
    with pytest.raises(ScenarioError, match=r"^camera\.resolution\[0\]: "):
        load_scenario("acrobot", ["camera.resolution=[0, 480]"])


@pytest.mark.parametrize("overrides, field, tag", [
    (("camera.focal_length=[4000.0]",), "tags.start.xy", "start"),  # a narrow lens
    (("camera.look_at=[0.5, -2.0, 0.2]",), "tags.start.xy", "start"),  # looking away
    (("camera.position=[0.5, 1.5, 0.85]", "camera.look_at=[0.5, 3.0, 0.2]"),
     "tags.start.xy", "behind"),
    (("camera.model=\"rendered\"", "tags.reference.xy=[3.0, -1.5]"), "tags.reference.xy",
     "reference"),
])
def test_a_tag_out_of_view_is_refused_before_the_run(overrides: tuple[str, ...], field: str,
                                                     tag: str) -> None:
    with pytest.raises(ScenarioError) as err:
        build_experiment(load_scenario("acrobot", overrides))
    text = str(err.value)
    assert text.startswith(field + ":") and tag in text and "\n" not in text


def test_a_wide_camera_still_builds() -> None:
    exp = build_experiment(load_scenario("acrobot", ["camera.fov_deg=80.0",
                                                     "camera.resolution=[800, 600]"]))
    spec = exp.world.camera.spec
    assert spec.width == 800 and spec.fx == pytest.approx(400.0 / math.tan(math.radians(40)))


def test_rendered_camera_takes_resolution_distortion_and_family() -> None:
    pytest.importorskip("cv2")
    exp = build_experiment(load_scenario("acrobot", [
        "camera.model=\"rendered\"", "camera.resolution=[800, 600]", "camera.fov_deg=70.0",
        "camera.distortion=[-0.05, 0.01]", "camera.tag_family=\"25h9\""]))
    cam = exp.world.camera
    np.testing.assert_allclose(cam.dist_true, [-0.05, 0.01, 0.0, 0.0, 0.0])
    frame = cam.render({name: pose for name, pose in exp.world.tag_poses.items()})
    assert frame.shape == (600, 800)
    found = cam.detect(frame)
    assert {"start", "target", "reference"} <= set(found)


@pytest.mark.parametrize("overrides, words", [
    # low on the far side of the panel: the panel is between the camera and the start tag
    (("camera.position=[0.6, 1.6, 0.05]", "camera.look_at=[0.6, 0.35, 0.0]"),
     "hidden from the camera by the surface"),
    # under the floor, looking up at the tag's back
    (("camera.position=[0.6, 0.2, -0.3]", "camera.look_at=[0.6, 0.35, 0.0]"),
     "faces away from the camera"),
])
def test_a_tag_the_surface_hides_is_refused_before_the_run(overrides: tuple[str, ...],
                                                           words: str) -> None:
    with pytest.raises(ScenarioError) as err:
        build_experiment(load_scenario("acrobot", overrides))
    text = str(err.value)
    assert text.startswith("tags.start.xy:") and words in text and "\n" not in text
