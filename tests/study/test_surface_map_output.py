"""The surface a run measured: ``surface_points.ply``, its shape against the true surface,
its placement and coverage (``surface_map`` in metrics.json)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cdprfollow import cli
from cdprfollow.errors import CdprFollowError
from cdprfollow.sim.surfaces import Plane, fuselage_scene
from cdprfollow.study.mapping import point_to_surface, register
from cdprfollow.study.ply import read_ply, write_ply

SHAPE_GOAL_MM = 1.0
"""The map's shape goal on the default scene: RMS point-to-surface distance after rigid
registration (docs/experiment.md)."""


def test_ply_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(50, 3))
    sigma = rng.uniform(size=50)
    sensor = rng.integers(1, 4, size=50)
    path = tmp_path / "p.ply"
    write_ply(path, pts, {"sigma": sigma, "sensor": sensor}, comments=("a test",))
    text = path.read_text()
    assert text.startswith("ply\nformat ascii 1.0\ncomment a test\nelement vertex 50\n")
    assert "property double sigma\nproperty int sensor\nend_header\n" in text
    back = read_ply(path)
    np.testing.assert_array_equal(np.column_stack([back["x"], back["y"], back["z"]]), pts)
    np.testing.assert_array_equal(back["sigma"], sigma)
    np.testing.assert_array_equal(back["sensor"], sensor)


def test_ply_errors_are_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.ply"
    bad.write_text("not a ply\n")
    with pytest.raises(CdprFollowError, match="not a PLY file"):
        read_ply(bad)
    bad.write_text("ply\nformat ascii 1.0\nelement vertex 2\nproperty double x\nend_header\n1\n")
    with pytest.raises(CdprFollowError, match="expected 2 vertex lines"):
        read_ply(bad)
    with pytest.raises(CdprFollowError, match="expected 3 values"):
        write_ply(tmp_path / "x.ply", np.zeros((3, 3)), {"sigma": np.zeros(2)})


def test_registration_recovers_a_rigid_displacement() -> None:
    """Points of the fuselage, moved by 1° and a few mm (not along x, which the surface does
    not determine): registered back to within 1 µm of it."""
    surface = fuselage_scene(crease_y=0.55, radius=0.9)
    rng = np.random.default_rng(1)
    xy = np.column_stack([rng.uniform(0.5, 0.7, 400), rng.uniform(0.3, 0.8, 400)])
    pts = np.column_stack([xy, surface.height(xy[:, 0], xy[:, 1])])
    from cdprfollow.model import spatial

    r = spatial.so3_exp(np.radians([1.0, 0.5, 0.0]))
    moved = (pts - pts.mean(0)) @ r.T + pts.mean(0) + [0.0, 0.004, -0.006]
    assert np.sqrt(np.mean(point_to_surface(surface, moved) ** 2)) > 3e-3
    _, back = register(moved, surface)
    assert np.max(point_to_surface(surface, back)) < 1e-6
    _, flat = register(moved + [0, 0, 0.05], Plane())
    assert np.max(point_to_surface(Plane(), flat)) > 1e-3  # the shape does not fit a plane


@pytest.mark.parametrize("kind", ["cylinder", "plane"])
def test_registration_on_a_surface_with_a_symmetry_does_not_run_away(kind: str) -> None:
    """A cylinder (any rotation about its axis) or a plane (its own rotations and slides)
    does not determine every rigid motion: the registration must leave those alone, and lay
    a displaced strip with 0.3 mm of noise back on the surface to within the noise."""
    from cdprfollow.model import spatial
    from cdprfollow.sim.surfaces import CylinderPatch

    surface = (CylinderPatch((0.0, 0.75, -0.8), (1.0, 0.0, 0.0), 0.9) if kind == "cylinder"
               else Plane(normal=(0.0, -0.3, 1.0), point=(0.0, 0.0, 0.1)))
    rng = np.random.default_rng(2)
    xy = np.column_stack([rng.uniform(0.55, 0.65, 800), rng.uniform(0.35, 0.85, 800)])
    noise = 3e-4
    pts = np.column_stack([xy, surface.height(xy[:, 0], xy[:, 1])])
    pts += noise * rng.normal(size=pts.shape)
    r = spatial.so3_exp(np.radians([0.8, -0.4, 0.3]))
    moved = (pts - pts.mean(0)) @ r.T + pts.mean(0) + [0.002, 0.005, -0.004]
    assert np.sqrt(np.mean(point_to_surface(surface, moved) ** 2)) > 3e-3
    T, back = register(moved, surface)
    d = point_to_surface(surface, back)
    assert np.sqrt(np.mean(d ** 2)) < 1.2 * noise
    assert np.degrees(np.linalg.norm(spatial.so3_log(T[:3, :3]))) < 5.0


def test_the_default_run_writes_its_map_and_meets_the_shape_goal(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert cli.main(["run", "--out", str(out), "--no-figures", "-q"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    sm = metrics["surface_map"]
    ply = read_ply(out / "surface_points.ply")
    pts = np.column_stack([ply["x"], ply["y"], ply["z"]])
    assert pts.shape[0] == sm["points"] > 500
    assert set(ply) == {"x", "y", "z", "sigma", "sigma_local", "sensor", "t"}
    assert np.all(ply["sigma"] >= ply["sigma_local"]) and np.all(ply["sigma_local"] > 0)
    assert set(ply["sensor"]) == {1, 2, 3}
    # the shape, from the file, after rigid registration to the true surface
    from cdprfollow.study.build import build_experiment
    from cdprfollow.study.scenario import load_scenario

    surface = build_experiment(load_scenario("acrobot")).world.surface
    _, registered = register(pts, surface)
    d = point_to_surface(surface, registered)
    rms = float(np.sqrt(np.mean(d ** 2)) * 1e3)
    assert rms <= SHAPE_GOAL_MM
    assert rms == pytest.approx(sm["shape_rms_mm"], abs=1e-6)
    # the placement inherits the camera's error: more than the shape's, within 3 σ_v
    assert sm["shape_rms_mm"] < sm["placement_rms_mm"] < 3 * 70.0
    # three beams 121 mm apart across the path, the path 0.37 m long plus the layout
    assert 121.0 <= sm["strip_width_mm"] <= 121.0 + 60.0
    assert 370.0 + 105.0 <= sm["strip_length_mm"] <= 370.0 + 105.0 + 100.0
