"""Surfaces from a scenario file (``[surface]``): the example scenarios run, a mesh of a plane
or of a cylinder agrees with the analytic surface within the mesh's chordal error, and bad
surface inputs are refused on one line with exit status 2."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

pytest.importorskip("trimesh")

from cdprfollow import cli  # noqa: E402
from cdprfollow.errors import ScenarioError  # noqa: E402
from cdprfollow.sim.surfaces import (Composite, CylinderPatch, HeightMap, MeshSurface,  # noqa: E402
                                     Plane)
from cdprfollow.study.build import build_experiment, build_surface  # noqa: E402
from cdprfollow.study.experiment import run_experiment  # noqa: E402
from cdprfollow.study.scenario import load_scenario  # noqa: E402

EXAMPLES = Path(__file__).resolve().parents[2] / "examples" / "surfaces"
#: Chordal error (sagitta) of cylinder.stl: radius 0.9 m in 1° facets.
CYLINDER_CHORD = 0.9 * (1.0 - math.cos(math.radians(0.5)))
#: The STL format stores float32 vertices: ~1e-8 m on coordinates of about 1 m.
FLOAT32 = 1e-7
SHORT = ["simulation.duration=10"]


def _scenario(name: str, overrides: list[str] = SHORT):
    return load_scenario(str(EXAMPLES / f"{name}.toml"), overrides)


@pytest.mark.parametrize("name, kind", [
    ("tilted_plane", Plane), ("cylinder", CylinderPatch), ("tilted_plane_mesh", MeshSurface),
    ("cylinder_mesh", MeshSurface), ("bump_height_map", HeightMap)])
def test_each_example_builds_its_surface(name, kind) -> None:
    assert isinstance(build_surface(_scenario(name)), kind)


def test_default_surface_is_still_the_fuselage() -> None:
    s = load_scenario("acrobot")
    assert s.surface.kind == "fuselage" and isinstance(build_surface(s), Composite)


def test_relative_file_is_relative_to_the_scenario_folder(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)  # not the examples folder
    s = _scenario("cylinder_mesh")
    assert Path(s.surface.file) == (EXAMPLES / "cylinder.stl").resolve()


def test_mesh_uses_a_ray_engine() -> None:
    mesh = build_surface(_scenario("cylinder_mesh"))
    assert isinstance(mesh, MeshSurface)
    assert mesh.engine in ("embree", "trimesh")


def _log(name: str) -> tuple[np.ndarray, list[str]]:
    r = run_experiment(_scenario(name), None)
    return r.log.array(), list(r.log.columns)


def _beam_distances(pairs: tuple[str, str]) -> tuple[np.ndarray, np.ndarray]:
    """The true beam distances of the analytic run's poses, on the analytic surface and on
    its mesh (the same sensors, the same poses)."""
    analytic, mesh = (_scenario(n) for n in pairs)
    a, cols = _log(pairs[0])
    exp = build_experiment(analytic)
    sensors = exp.world.sensors
    s_a, s_m = exp.world.surface, build_surface(mesh)
    pos = a[:, [cols.index(k) for k in ("true_x", "true_y", "true_z")]]
    quat = a[:, [cols.index(k) for k in ("true_qx", "true_qy", "true_qz", "true_qw")]]
    rot = Rotation.from_quat(quat).as_matrix()
    out_a, out_m = [], []
    for p, r in zip(pos[::5], rot[::5]):
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = r, p
        out_a.append(sensors.true_distances(pose, s_a))
        out_m.append(sensors.true_distances(pose, s_m))
    return np.array(out_a), np.array(out_m)


def test_mesh_of_a_plane_sees_the_plane() -> None:
    d_a, d_m = _beam_distances(("tilted_plane", "tilted_plane_mesh"))
    assert np.isfinite(d_a).all()
    np.testing.assert_allclose(d_m, d_a, rtol=0.0, atol=FLOAT32)


def test_mesh_of_a_cylinder_agrees_within_its_chordal_error() -> None:
    d_a, d_m = _beam_distances(("cylinder", "cylinder_mesh"))
    assert np.isfinite(d_a).all()
    err = np.abs(d_m - d_a)
    # The facets lie inside the circle: the mesh is at most the sagitta farther, never nearer,
    # along the normal; along a ray at incidence α, sagitta / cos α (α ≤ the 4° cone
    # half-angle plus the platform's tilt on the hump, < 10°).
    assert err.max() <= CYLINDER_CHORD / math.cos(math.radians(10.0)) + FLOAT32, err.max()
    assert (d_m - d_a).min() >= -FLOAT32


def test_closed_loop_distance_error_on_the_meshes() -> None:
    """The runs on a mesh follow the analytic runs: the distance error (the log's dist_err,
    noise-free) agrees to the chordal error (plane: float32 vertices) plus what the loop
    does with it (a different beam reading moves the platform a little)."""
    for pair, tol in ((("tilted_plane", "tilted_plane_mesh"), 10 * FLOAT32),
                      (("cylinder", "cylinder_mesh"), 4 * CYLINDER_CHORD)):
        (a, cols), (m, _) = _log(pair[0]), _log(pair[1])
        k = cols.index("dist_err")
        ok = np.isfinite(a[:, k])
        assert ok.sum() > 50 and np.array_equal(ok, np.isfinite(m[:, k]))
        assert np.abs(m[ok, k] - a[ok, k]).max() <= tol, pair


def test_height_map_example_runs() -> None:
    a, cols = _log("bump_height_map")
    k = cols.index("dist_err")
    assert np.isfinite(a[:, k]).sum() > 50
    assert abs(a[np.isfinite(a[:, k]), k][-1]) < 0.01  # settled near s*


# ---- bad input: one line, exit status 2 -------------------------------------------------


def _one_line_error(capsys, toml: Path, tmp_path: Path) -> str:
    code = cli.main(["run", str(toml), "--out", str(tmp_path / "out"), "--no-figures"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2, (code, err)
    assert len(err) == 1 and err[0].startswith("cdpr-follow: error:"), err
    return err[0]


def _write(tmp_path: Path, surface: str) -> Path:
    f = tmp_path / "s.toml"
    f.write_text(f"[surface]\n{surface}\n", encoding="utf-8")
    return f


def _csv(tmp_path: Path, x: list[float], y: list[float], z: np.ndarray) -> Path:
    lines = [",".join(["y\\x"] + [f"{v:g}" for v in x])]
    lines += [",".join([f"{yj:g}"] + [f"{v:g}" for v in row]) for yj, row in zip(y, z)]
    p = tmp_path / "map.csv"
    p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return p


AXIS = [-0.2, 0.2, 0.6, 1.0, 1.4]


@pytest.mark.parametrize("surface, expected", [
    ('kind = "plane"\nnormal = [0.0, 0.0, 0.0]', "surface.normal: must not be the zero"),
    ('kind = "plane"\nnormal = [1.0, 0.0, 0.0]', "surface.normal: must not be horizontal"),
    ('kind = "cylinder"\naxis_direction = [0.0, 0.0, 0.0]', "surface.axis_direction"),
    ('kind = "cylinder"\naxis_direction = [1.0, 0.0, 0.5]', "must be horizontal"),
    ('kind = "mesh"', "surface.file: surface.kind = mesh needs a file"),
    ('kind = "mesh"\nfile = "missing.stl"', "does not exist"),
    ('kind = "height_map"\nfile = "missing.csv"', "does not exist"),
    ('kind = "mesh"\nfile = "s.toml"', "expected an .stl, .obj or .ply"),
])
def test_bad_surface_is_one_line(tmp_path, capsys, surface, expected) -> None:
    assert expected in _one_line_error(capsys, _write(tmp_path, surface), tmp_path)


def test_unreadable_mesh_file(tmp_path, capsys) -> None:
    (tmp_path / "junk.stl").write_bytes(b"this is not a mesh\x00\x01" * 3)
    line = _one_line_error(capsys, _write(tmp_path, 'kind = "mesh"\nfile = "junk.stl"'),
                           tmp_path)
    assert line.startswith("cdpr-follow: error: surface.file:") and "junk.stl" in line


@pytest.mark.parametrize("change, expected", [
    ("nan", "z holds NaN"), ("x", "the x axis is not strictly monotone"),
    ("y", "the y axis is not strictly monotone"), ("ragged", "not readable")])
def test_bad_height_map(tmp_path, capsys, change, expected) -> None:
    x, y = list(AXIS), list(AXIS)
    z = np.zeros((len(y), len(x)))
    if change == "nan":
        z[2, 2] = np.nan
    if change == "x":
        x[2], x[3] = x[3], x[2]
    if change == "y":
        y[1] = y[0]
    p = _csv(tmp_path, x, y, z)
    if change == "ragged":
        p.write_text(p.read_text(encoding="utf-8") + "1.8,0\n", encoding="utf-8")
    line = _one_line_error(capsys, _write(tmp_path, f'kind = "height_map"\nfile = "{p.name}"'),
                           tmp_path)
    assert line.startswith("cdpr-follow: error: surface.file:") and expected in line, line


def test_height_map_formats_agree(tmp_path) -> None:
    """CSV (rows: y), NPZ and structured NPY (z[i, j] at (x[i], y[j])), decreasing axes
    flipped, scale and offset applied: the same surface."""
    from cdprfollow.sim.surfaces import load_height_map

    x = np.array(AXIS)
    y = np.array(AXIS) * 0.5
    zz = 0.01 * np.sin(x)[:, None] * np.cos(y)[None, :]  # (len(x), len(y))
    csv = _csv(tmp_path, list(x[::-1]), list(y), zz[::-1].T)
    np.savez(tmp_path / "map.npz", x=x, y=y, z=zz)
    rec = np.array((x, y, zz), dtype=[("x", float, x.size), ("y", float, y.size),
                                      ("z", float, zz.shape)])
    np.save(tmp_path / "map.npy", rec)
    maps = [load_height_map(p, scale=2.0, offset=(0.1, 0.0, -0.5))
            for p in (csv, tmp_path / "map.npz", tmp_path / "map.npy")]
    for m in maps:
        np.testing.assert_allclose(m.x, 2.0 * x + 0.1)
        np.testing.assert_allclose(m.z, 2.0 * zz - 0.5, atol=1e-12)


def test_height_map_npz_without_z(tmp_path) -> None:
    np.savez(tmp_path / "m.npz", x=np.arange(5.0), y=np.arange(5.0))
    s = load_scenario(str(_write(tmp_path, 'kind = "height_map"\nfile = "m.npz"')))
    with pytest.raises(ScenarioError, match="no array named z"):
        build_surface(s)


def test_mesh_surface_interface() -> None:
    """Height, normal, curvature, closest points of a mesh of a plane; -inf off the mesh; the
    MuJoCo geometry is the base class's height field."""
    mesh = build_surface(_scenario("tilted_plane_mesh"))
    plane = build_surface(_scenario("tilted_plane"))
    pts = np.array([[0.3, 0.2, 0.4], [0.9, 1.1, 0.3], [0.6, 0.5, 0.25]])
    np.testing.assert_allclose(mesh.height(pts[:, 0], pts[:, 1]),
                               plane.height(pts[:, 0], pts[:, 1]), atol=FLOAT32)
    np.testing.assert_allclose(mesh.normal(pts), plane.normal(pts), atol=1e-6)
    np.testing.assert_array_equal(mesh.curvature(pts), np.zeros((3, 2)))
    np.testing.assert_allclose(mesh.closest_points(pts), plane.closest_points(pts), atol=FLOAT32)
    assert mesh.height(np.array([5.0]), np.array([5.0]))[0] == -np.inf
    assert not np.isfinite(mesh.ray_cast([[5.0, 5.0, 1.0]], [[0.0, 0.0, -1.0]])[0])
    (geom,) = mesh.mujoco_geoms((0.0, 1.2, 0.0, 1.2))
    assert geom.type == "hfield" and geom.elevation is not None


def test_a_composite_from_toml_is_the_fuselage_scene() -> None:
    """``kind = "composite"`` of a plane and a cylinder placed as the fuselage kind places its
    panel gives the same surface: heights and ray casts agree to round-off."""
    from cdprfollow.study.build import build_surface
    from cdprfollow.study.scenario import load_scenario as load

    composite = build_surface(load(str(EXAMPLES / "floor_and_panel.toml")))
    fuselage = build_surface(load("acrobot"))
    x, y = np.meshgrid(np.linspace(0.1, 1.1, 21), np.linspace(0.0, 1.2, 31))
    np.testing.assert_allclose(composite.height(x.ravel(), y.ravel()),
                               fuselage.height(x.ravel(), y.ravel()), atol=1e-12)
    origins = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, 0.5)])
    directions = np.tile([0.05, 0.1, -1.0], (x.size, 1))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    np.testing.assert_allclose(composite.ray_cast(origins, directions),
                               fuselage.ray_cast(origins, directions), atol=1e-12)


@pytest.mark.parametrize("override,match", [
    ('surface.members=[{kind="plane"}]', "at least 2 members"),
    ('surface.members=[{kind="plane"}, {kind="composite"}]', r"members\[1\].kind"),
    ('surface.members=[{kind="plane", normal=[0,0,0]}, {kind="plane"}]',
     r"members\[0\].normal"),
])
def test_bad_composites_are_one_line_errors(override, match) -> None:
    from cdprfollow.errors import ScenarioError
    from cdprfollow.study.scenario import load_scenario as load

    with pytest.raises(ScenarioError, match=match):
        load("acrobot", ['surface.kind="composite"', override])


def test_members_need_a_composite() -> None:
    from cdprfollow.errors import ScenarioError
    from cdprfollow.study.scenario import load_scenario as load

    with pytest.raises(ScenarioError, match="only for surface.kind = composite"):
        load("acrobot", ['surface.members=[{kind="plane"}, {kind="plane"}]'])


def test_a_composites_crease_is_found_on_the_surface_itself() -> None:
    """The crease metrics come from where the member on top changes along the planned path:
    the composite written as the paper's scene gives the fuselage's crease and metrics."""
    from cdprfollow.study.experiment import run_experiment
    from cdprfollow.study.metrics import crossed_creases
    from cdprfollow.study.scenario import load_scenario as load

    s = load(str(EXAMPLES / "floor_and_panel.toml"))
    assert crossed_creases(s, build_surface(s)) == pytest.approx((0.55,), abs=1e-8)
    flat = load("acrobot", ['surface.kind="plane"'])
    assert crossed_creases(flat, build_surface(flat)) == ()
    composite = run_experiment(s).metrics
    fuselage = run_experiment(load("acrobot")).metrics
    assert composite["has_crease"] and fuselage["has_crease"]
    for key in ("crease_time_s", "reconvergence_time_s", "max_transient_mm"):
        assert composite[key] == pytest.approx(fuselage[key], abs=1e-6), key
