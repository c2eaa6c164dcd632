"""The MuJoCo (dynamic) plant: agreement with the quasi-static elastic plant at rest, cables
that only pull, swing that decays, and the closed loop on it."""

from __future__ import annotations

import math

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from cdprfollow.model import spatial  # noqa: E402
from cdprfollow.study.build import (  # noqa: E402
    build_experiment,
    build_surface,
    initial_pose,
    nominal_robot,
)
from cdprfollow.study.experiment import run_experiment  # noqa: E402
from cdprfollow.sim.perturb import perturbed_robot  # noqa: E402
from cdprfollow.sim.plants import ElasticPlant  # noqa: E402
from cdprfollow.sim.plants.mujoco import MujocoPlant  # noqa: E402
from cdprfollow.study.scenario import load_scenario  # noqa: E402

DT = 1.0 / 30.0


@pytest.fixture(scope="module")
def setup():
    s = load_scenario("acrobot")
    nominal = nominal_robot(s)
    robot = perturbed_robot(nominal, np.random.default_rng(7), 2e-3, 1e-3, 0.1)
    pose = initial_pose(s)
    tensions = robot.tension_feasibility(pose).tensions
    return s, robot, pose, tensions


def _angle_deg(r1: np.ndarray, r2: np.ndarray) -> float:
    return math.degrees(float(np.linalg.norm(spatial.so3_log(r1.T @ r2))))


def _assert_agree(mj: MujocoPlant, el: ElasticPlant) -> None:
    dp = float(np.linalg.norm(mj.pose[:3, 3] - el.pose[:3, 3]))
    assert dp <= 1e-3, f"position differs by {dp * 1e3:.3f} mm"
    assert _angle_deg(mj.pose[:3, :3], el.pose[:3, :3]) <= 0.1
    tol = np.maximum(0.05 * el.tensions, 0.5)
    assert np.all(np.abs(mj.tensions - el.tensions) <= tol), (mj.tensions, el.tensions)


def test_static_pose_and_tensions_agree_with_the_elastic_plant(setup) -> None:
    """Released away from equilibrium (1 mm winch-homing errors: some cables slack), the
    platform swings, settles, and holds the elastic plant's pose and tensions."""
    _, robot, pose, tensions = setup
    offsets = np.random.default_rng(1).normal(0.0, 1e-3, robot.n_cables)
    mj = MujocoPlant(robot, pose, tensions, offsets, start_at_equilibrium=False)
    el = ElasticPlant(robot, pose, tensions, offsets)
    assert np.any(el.tensions == 0.0)  # the offsets slacken at least one cable
    first = None
    for _ in range(int(6.0 / DT)):
        mj.step(np.zeros(robot.n_cables), DT)
        if first is None:
            first = float(np.linalg.norm(mj.pose[:3, 3] - el.pose[:3, 3]))
    assert first > 1e-4  # it did start away from the equilibrium
    _assert_agree(mj, el)
    # and still after moving: same commands to both plants, then hold until the swing is gone
    rng = np.random.default_rng(2)
    for _ in range(30):
        u = rng.normal(0.0, 0.02, robot.n_cables)
        mj.step(u, DT)
        el.step(u, DT)
    for _ in range(int(5.0 / DT)):
        mj.step(np.zeros(robot.n_cables), DT)
    np.testing.assert_allclose(mj.unstretched_lengths, el.unstretched_lengths, atol=1e-9)
    _assert_agree(mj, el)


def test_stiffness_follows_the_unstretched_length(setup) -> None:
    """After paying out 10 cm on every cable the tensions at rest are EA/L0 (l − L0) with
    the new L0: the cable stiffness is not frozen at its initial value."""
    _, robot, pose, tensions = setup
    mj = MujocoPlant(robot, pose, tensions)
    l0_before = mj.unstretched_lengths.copy()
    for _ in range(int(1.0 / DT)):
        mj.step(np.full(robot.n_cables, 0.1), DT)
    for _ in range(int(3.0 / DT)):
        mj.step(np.zeros(robot.n_cables), DT)
    assert np.all(mj.unstretched_lengths > l0_before + 0.099)
    expected = robot.elastic_tensions(mj.pose, mj.unstretched_lengths)
    np.testing.assert_allclose(mj.tensions, expected, atol=0.05)
    el_pose, el_t = robot.elastic_equilibrium(mj.unstretched_lengths, mj.pose)
    assert np.linalg.norm(mj.pose[:3, 3] - el_pose[:3, 3]) <= 1e-3


def test_cables_never_push_and_a_slack_cable_carries_nothing(setup) -> None:
    _, robot, pose, tensions = setup
    mj = MujocoPlant(robot, pose, tensions, winch_time_constant=0.0)
    rng = np.random.default_rng(3)
    for _ in range(60):  # rough commands: ±3 cm/s jumps every tick
        mj.step(rng.normal(0.0, 0.03, robot.n_cables), DT)
        assert np.all(mj.tensions >= 0.0)
        assert np.all(mj.data.actuator_force <= 0.0)  # MuJoCo's sign: ≤ 0 pulls
    # pay out cable 5 by 2 cm: it goes slack and carries exactly nothing once still
    u = np.zeros(robot.n_cables)
    u[4] = 0.2
    mj.step(u, 0.1)
    for _ in range(int(2.0 / DT)):
        mj.step(np.zeros(robot.n_cables), DT)
    assert mj.cable_lengths[4] < mj.unstretched_lengths[4]
    assert mj.tensions[4] == 0.0
    assert np.count_nonzero(mj.tensions > 0.0) >= 6  # the others still hold the platform


def test_a_winch_step_makes_the_platform_swing_and_the_swing_decays(setup) -> None:
    _, robot, pose, tensions = setup
    mj = MujocoPlant(robot, pose, tensions, winch_time_constant=0.0)
    u = np.zeros(robot.n_cables)
    u[0] = 0.05  # 0.05 m/s on cable 1 for 40 ms: 2 mm, then stop
    h = 0.004
    for _ in range(10):
        mj.step(u, h)
    xs = []
    for _ in range(int(3.0 / h)):
        mj.step(np.zeros(robot.n_cables), h)
        xs.append(mj.pose[:3, 3].copy())
    xs = np.array(xs)
    dev = xs - xs[-1]
    t = np.arange(1, len(xs) + 1) * h
    early = np.abs(dev[t < 0.3]).max()
    late = np.abs(dev[(t > 2.0) & (t < 2.5)]).max()
    assert early > 2e-5  # it swings (tens of µm)…
    assert late < 0.05 * early  # …and the swing dies out
    axis = int(np.argmax(np.abs(dev[t < 0.3]).max(axis=0)))
    signs = np.sign(dev[t < 0.5, axis])
    assert np.count_nonzero(np.diff(signs[signs != 0]) != 0) >= 4  # it oscillates


def test_mujoco_geometry_matches_the_analytic_surface(setup) -> None:
    s, robot, pose, tensions = setup
    surface = build_surface(s)
    mj = MujocoPlant(robot, pose, tensions, surface=surface)
    down = np.array([0.0, 0.0, -1.0])
    for x, y in [(0.6, 0.3), (0.6, 0.5), (0.5, 0.6), (0.7, 0.75), (0.3, 0.9)]:
        o = np.array([x, y, 0.6])
        expected = float(surface.ray_cast(o[None, :], down[None, :])[0])
        assert abs(mj.ray(o, down) - expected) <= 1e-6


def test_the_experiment_runs_on_the_mujoco_plant_and_follows_the_plane() -> None:
    s = load_scenario("acrobot", ["plant.model=mujoco", "simulation.duration=12",
                                  "trajectory.start_time=8"])
    exp = build_experiment(s)
    assert isinstance(exp.world.plant, MujocoPlant)
    res = run_experiment(s)
    m, log = res.metrics, res.log
    assert 2.5 <= m["settling_time_s"] <= 4.5
    lo, hi = m["tension_band_n"]
    assert lo <= m["tension_min_n"] and m["tension_max_n"] <= hi
    t = log["t"]
    err = log["dist_err"]
    hold = (t > 6.0) & (t < 8.0) & np.isfinite(err)
    # the true mean distance settles to s* within the calibration floor plus 1 mm
    assert abs(abs(np.mean(err[hold])) * 1e3 - m["distance_floor_mm"]) <= 1.0
    # the log shows the swing (and the speed) of the platform
    for name in ("speed", "ang_speed", "swing", "swing_rot"):
        assert name in log.columns
    assert np.nanmax(log["swing"]) > 0.0 and np.nanmax(log["swing"]) < 1e-3


def test_video_fails_with_one_clear_line_without_gl(monkeypatch) -> None:
    from cdprfollow.viz.video import VideoError, select_gl

    monkeypatch.setenv("MUJOCO_GL", "no-such-backend")
    with pytest.raises(VideoError) as info:
        select_gl()
    msg = str(info.value)
    assert "\n" not in msg and "MUJOCO_GL=no-such-backend" in msg and "without --video" in msg


def test_video_of_a_short_run(tmp_path) -> None:
    """``run --video`` in a fresh process (the GL backend is chosen before mujoco loads)."""
    import subprocess
    import sys

    from cdprfollow.viz.video import VideoError, select_gl

    try:
        select_gl()
    except VideoError as exc:
        pytest.skip(str(exc))
    proc = subprocess.run(
        [sys.executable, "-m", "cdprfollow.cli", "run", "acrobot", "--out", str(tmp_path),
         "--no-figures", "--video", "--set", "plant.model=mujoco",
         "--set", "simulation.duration=1", "--set", "trajectory.start_time=0.5"],
        capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    from PIL import Image

    with Image.open(tmp_path / "run.gif") as im:
        assert im.n_frames == 11  # 10 frames per simulated second, t = 0 … 1 s


@pytest.mark.parametrize("kwargs", [{"physics_dt": 0.0}, {"damping_time": -1e-3},
                                    {"winch_time_constant": -0.5}, {"tension_limit": 0.0}])
def test_bad_parameters_are_refused(setup, kwargs) -> None:
    from cdprfollow.errors import ModelError

    _, robot, pose, tensions = setup
    with pytest.raises(ModelError, match=next(iter(kwargs))):
        MujocoPlant(robot, pose, tensions, **kwargs)


def test_without_mujoco_the_plant_says_what_to_install(monkeypatch) -> None:
    import cdprfollow.sim.plants.mujoco as module
    from cdprfollow.errors import CdprFollowError

    monkeypatch.setattr(module, "mujoco", None)
    s = load_scenario("acrobot", ["plant.model=mujoco"])
    with pytest.raises(CdprFollowError, match=r"pip install 'cdpr-follow\[mujoco\]'"):
        build_experiment(s)


def test_tilted_planes_and_height_maps_become_mujoco_geometry(setup) -> None:
    from cdprfollow.sim.surfaces import HeightMap, Plane

    _, robot, pose, tensions = setup
    x = np.linspace(-0.5, 1.7, 45)
    y = np.linspace(-0.5, 1.7, 45)
    xx, yy = np.meshgrid(x, y, indexing="ij")
    bumpy = HeightMap(x, y, 0.05 * np.sin(3.0 * xx) * np.cos(2.0 * yy))
    tilted = Plane((0.6, 0.6, 0.02), (0.1, -0.05, 1.0))
    down = np.array([0.0, 0.0, -1.0])
    for surface, tol in ((tilted, 1e-6), (bumpy, 2e-3)):
        mj = MujocoPlant(robot, pose, tensions, surface=surface)
        for px, py in [(0.6, 0.3), (0.45, 0.7), (0.8, 0.9)]:
            o = np.array([px, py, 0.6])
            expected = float(surface.ray_cast(o[None, :], down[None, :])[0])
            assert abs(mj.ray(o, down) - expected) <= tol


def test_each_surface_describes_its_own_mujoco_geometry() -> None:
    """Primitives for planes, convex cylinders and composites' members; a height field for the
    rest; and a surface of the user's that describes itself is drawn as it says."""
    from cdprfollow.sim.plants.mujoco import surface_geoms
    from cdprfollow.sim.surfaces import CylinderPatch, HeightMap, MujocoGeom, Plane, \
        fuselage_scene

    bounds = (-0.5, 1.7, -0.5, 1.7)
    x = np.linspace(-0.5, 1.7, 8)
    bumpy = HeightMap(x, x, 0.01 * np.add.outer(x, x))
    trough = CylinderPatch((0.0, 0.6, 0.5), (1.0, 0.0, 0.0), 0.5, convex=False)
    types = {"plane": [g.type for g in Plane().mujoco_geoms(bounds)],
             "fuselage": [g.type for g in fuselage_scene().mujoco_geoms(bounds)],
             "trough": [g.type for g in trough.mujoco_geoms(bounds)],
             "bumpy": [g.type for g in bumpy.mujoco_geoms(bounds)]}
    assert types == {"plane": ["plane"], "fuselage": ["plane", "cylinder"],
                     "trough": ["hfield"], "bumpy": ["hfield"]}

    class Boxed(HeightMap):
        def mujoco_geoms(self, bounds):
            return [MujocoGeom("plane", np.array([0.6, 0.6, 0.0]), "1 1 0.05", "floor",
                               rotation=np.eye(3))]

    geoms, assets = surface_geoms(Boxed(x, x, np.zeros((8, 8))), bounds)
    assert assets == [] and len(geoms) == 1 and 'type="plane"' in geoms[0]
    geoms, assets = surface_geoms(bumpy, bounds)
    assert len(assets) == 1 and 'nrow="201" ncol="201"' in assets[0]
    assert len(geoms) == 1 and 'type="hfield" hfield="surface0"' in geoms[0]


def test_beams_on_the_mujoco_geometry_read_what_the_analytic_surface_gives() -> None:
    """plant.sensor_geometry = mujoco: the same beam model, rays cast by MuJoCo."""
    from cdprfollow.sim.plants.mujoco import MujocoGeometry

    s = load_scenario("acrobot", ["plant.model=mujoco", "plant.sensor_geometry=mujoco"])
    exp = build_experiment(s)
    geometry = exp.world.beam_geometry
    assert isinstance(geometry, MujocoGeometry)
    assert exp.world.beam_surface is geometry and exp.world.surface is geometry.analytic
    sensors = exp.world.sensors
    base = exp.world.plant.pose
    for y, roll_deg in [(0.37, 0.0), (0.54, 5.0), (0.56, -8.0), (0.7, 20.0)]:
        pose = base.copy()
        pose[1, 3] = y
        pose[:3, :3] = spatial.rotation_about([1, 0, 0], math.radians(roll_deg)) @ base[:3, :3]
        np.testing.assert_allclose(sensors.true_distances(pose, geometry),
                                   sensors.true_distances(pose, geometry.analytic), atol=1e-9)


def test_mujoco_sensor_geometry_needs_the_mujoco_plant() -> None:
    from cdprfollow.errors import ScenarioError

    s = load_scenario("acrobot", ["plant.sensor_geometry=mujoco"])
    with pytest.raises(ScenarioError, match="plant.sensor_geometry"):
        build_experiment(s)
