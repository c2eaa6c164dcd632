"""The preview law's surface model and feed-forward (control/preview.py), and its closed loop."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from cdprfollow.control import preview
from cdprfollow.control.fusion import get_law
from cdprfollow.control.preview import (PreviewConfig, feedforward_rates, local_slope,
                                        platform_slope)
from cdprfollow.model import spatial


def _ramp_points(g: float, offsets: tuple[float, ...], rng: np.random.Generator) -> tuple:
    """Points of the ramp z = g·y sampled by several sources, each shifted by its offset."""
    pts, src = [], []
    for j, off in enumerate(offsets):
        y = np.sort(rng.uniform(-0.03, 0.0 if j == 0 else 0.03, 12))
        x = np.full_like(y, 0.05 * j)
        pts.append(np.column_stack((x, y, g * y + off)))
        src.append(np.full(y.size, j))
    return np.vstack(pts), np.concatenate(src)


@given(st.floats(-0.6, 0.6), st.lists(st.floats(-0.005, 0.005), min_size=1, max_size=3))
@settings(max_examples=40, deadline=None)
def test_local_slope_is_exact_on_a_ramp_whatever_the_offsets(g: float, offsets: list) -> None:
    points, sources = _ramp_points(g, tuple(offsets), np.random.default_rng(0))
    got = local_slope(points, sources, np.zeros(3), np.array([0.0, 1.0]))
    assert got == pytest.approx(g, abs=1e-9)


def test_local_slope_needs_spread_points() -> None:
    points = np.array([[0.0, 0.0, 0.0], [0.0, 0.001, 0.0], [0.0, 0.0005, 0.0]])
    assert local_slope(points, np.zeros(3, dtype=int), np.zeros(3), np.array([0.0, 1.0])) is None
    far = np.column_stack((np.zeros(5), np.linspace(0.1, 0.2, 5), np.zeros(5)))
    assert local_slope(far, np.zeros(5, dtype=int), np.zeros(3), np.array([0.0, 1.0])) is None


@given(st.floats(-0.5, 0.5), st.floats(0.001, 0.1))
@settings(max_examples=40, deadline=None)
def test_feedforward_is_zero_on_a_plane_the_platform_is_parallel_to(g: float, v: float) -> None:
    assert np.allclose(feedforward_rates(np.array([g, g, g]), v, g), 0.0, atol=1e-15)


@pytest.mark.parametrize("alpha_deg", [5.0, 25.0, 45.0])
def test_feedforward_cancels_the_rate_of_a_normal_beam_over_a_ramp(alpha_deg: float) -> None:
    """A level platform moving at v over a ramp of angle α: the nearest-echo reading
    s(y) = (z0 − y tan α) cos α changes at −v sin α; the feed-forward is its opposite
    (finite difference of the sensor model)."""
    a, v, h = np.radians(alpha_deg), 0.04, 1e-6
    s = lambda y: (0.3 - y * np.tan(a)) * np.cos(a)  # noqa: E731
    rate = (s(v * h) - s(-v * h)) / (2 * h)
    ff = feedforward_rates(np.array([np.tan(a)]), v, 0.0)
    assert ff[0] == pytest.approx(-rate, rel=1e-8)


def test_feedforward_ignores_unknown_slopes() -> None:
    assert feedforward_rates(np.array([np.nan, 0.1]), 0.04, 0.0)[0] == 0.0


@pytest.mark.parametrize("theta", [-0.4, 0.0, 0.2])
def test_platform_slope_of_a_rotation_about_x(theta: float) -> None:
    """z_p of the level platform (down) turned by θ about x_w: its plane rises along +y_w by
    tan θ; checked against a finite difference of the plane's height along y."""
    r = spatial.so3_exp([theta, 0.0, 0.0]) @ np.diag([1.0, -1.0, -1.0])
    z = r[:, 2]
    height = lambda y: -(z[1] * y) / z[2]  # noqa: E731  (z·p = 0 through the origin)
    fd = (height(1e-6) - height(-1e-6)) / 2e-6
    assert platform_slope(z, np.array([0.0, 1.0])) == pytest.approx(fd, rel=1e-9, abs=1e-12)
    assert platform_slope(z, np.array([0.0, 1.0])) == pytest.approx(np.tan(theta), abs=1e-12)


def test_config_refuses_bad_values() -> None:
    from cdprfollow.errors import ModelError
    with pytest.raises(ModelError, match="window"):
        PreviewConfig(window=0.0)
    with pytest.raises(ModelError, match="capacity"):
        PreviewConfig(capacity=2)
    with pytest.raises(ModelError, match="leading_window"):
        PreviewConfig(leading_window=-0.001)
    with pytest.raises(ModelError, match="leading_degree"):
        PreviewConfig(leading_degree=3)
    with pytest.raises(ModelError, match="change_fit"):
        PreviewConfig(change_fit="cusp")
    with pytest.raises(ModelError, match="change_readings"):
        PreviewConfig(change_readings=0)
    with pytest.raises(ModelError, match="reading_std"):
        PreviewConfig(reading_std=0.0)
    with pytest.raises(ModelError, match="change_single_sigmas"):
        PreviewConfig(change_single_sigmas=-1.0)
    with pytest.raises(ModelError, match="echo_cone"):
        PreviewConfig(echo_cone=2.0)


def test_the_leading_beam_gets_its_own_window(monkeypatch) -> None:
    """The beam whose footprint is farthest along the path is fitted with ``leading_window``,
    the others with ``window``: sensor 1 leads along +y_w (y_p = −y_w), sensor 2 along −y_w."""
    from cdprfollow.model.robots import acrobot
    layout = np.array([[0.0, -0.07, 0.0], [0.0606, 0.035, 0.0], [-0.0606, 0.035, 0.0]])
    model = preview.PreviewModel(acrobot(), layout,
                                 PreviewConfig(window=0.008, leading_window=0.0035))
    model.pose = _level(0.4)
    monkeypatch.setattr(preview, "local_slope",
                        lambda points, sources, center, direction, config: config.window)
    s = np.full(3, 0.2)
    assert np.allclose(model.slopes(s, np.array([0.0, 1.0])), [0.0035, 0.008, 0.008])
    assert np.allclose(model.slopes(s, np.array([0.0, -1.0])), [0.008, 0.0035, 0.008])


def test_the_law_is_registered() -> None:
    law = get_law("gpm-preview")
    assert law.preview and law.prioritised and law.interaction == "constant"


# -- closed loop ---------------------------------------------------------------------------------

def _moving_deviations(result) -> tuple[float, float, float]:
    """(max |mean-of-beams deviation from its floor| while moving (mm), RMS of the tilt
    deviation from its floor off the creases (deg), max |leading beam's deviation| while
    moving (mm)), as docs/studies/motion_routes.py."""
    from cdprfollow.control.tasks import estimate_plane
    from cdprfollow.sim.record import PHASES
    log, world = result.log, result.experiment.world
    ms = result.experiment.metric_settings
    off = world.sensors.calibration_offsets
    pos = np.asarray(world.sensors.positions, dtype=float)
    strue = np.column_stack([log[f"strue_{i + 1}"] for i in range(pos.shape[0])])
    dev = strue + off - ms.desired_distance
    moving = (log["phase"] == PHASES["path"]) & np.isfinite(dev).all(axis=1)
    mean_max = float(np.max(np.abs(dev[moving].mean(axis=1))) * 1e3)
    lead_max = float(np.max(np.abs(dev[moving, 0])) * 1e3)   # sensor 1 leads along +y_w
    q = [log[f"true_q{k}"] for k in "wxyz"]
    w, x, y, z = q
    row = np.column_stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)])
    ys = log["true_y"][:, None] + row @ pos.T
    clear = moving & ~np.any(np.abs(ys - ms.creases[0]) <= 0.1, axis=1)
    tilts = [np.arccos(estimate_plane(pos, strue[k] + off, beam="normal")[0][2])
             for k in np.flatnonzero(clear)]
    return mean_max, float(np.degrees(np.sqrt(np.mean(np.square(tilts))))), lead_max


def _run(law: str):
    from cdprfollow.study.experiment import run_experiment
    from cdprfollow.study.scenario.loading import load_scenario
    return run_experiment(load_scenario("acrobot", [f"task.law={law}"], seed=0), None,
                          make_figures=False)


def test_preview_follows_the_crease_and_the_panel_better_than_gpm() -> None:
    """Default scene, seed 0 (docs/studies.md, "Following while moving: routes"): gpm's
    mean-of-beams deviation at the crease is 3.54 mm, its tilt deviation off the creases
    1.16° RMS (the curvature lag on the panel) and its leading beam's peak 13 mm;
    gpm-preview's are 1.3 mm, 0.09° and 3.5 mm (2.1, 0.36 and 4.3 the worst of seeds 0–7).
    Without the map's slopes every bound fails, and without the map's interaction matrix the
    leading beam's (next tests)."""
    mean_max, tilt_rms, lead_max = _moving_deviations(_run("gpm-preview"))
    assert mean_max < 2.5
    assert tilt_rms < 0.5
    assert lead_max < 6.0


def test_the_closed_loop_bounds_fail_without_the_map(monkeypatch) -> None:
    monkeypatch.setattr(preview.PreviewModel, "slopes",
                        lambda self, distances, direction: np.full(np.shape(distances), np.nan))
    mean_max, tilt_rms, lead_max = _moving_deviations(_run("gpm-preview"))
    assert mean_max > 2.5 and tilt_rms > 0.5 and lead_max > 6.0


def test_the_leading_beam_needs_the_maps_interaction_matrix(monkeypatch) -> None:
    """With eq. (4) and the feed-forward ė1* instead (``map_interaction=False``), the leading
    beam peaks at 6.9 mm: pitching the platform onto the ramp does not lift its reading as
    eq. (4) assumes (tests/control/test_tasks.py), so a third of the rise is delivered."""
    from cdprfollow.control import controller
    monkeypatch.setattr(controller, "PreviewConfig",
                        lambda: PreviewConfig(map_interaction=False))
    _, _, lead_max = _moving_deviations(_run("gpm-preview"))
    assert lead_max > 6.0


def _mean_rms_on_the_cylinder() -> float:
    """RMS (mm) of the mean-of-beams deviation from its floor while moving, gpm-preview on
    examples/surfaces/cylinder.toml (seed 0)."""
    from pathlib import Path
    from cdprfollow.sim.record import PHASES
    from cdprfollow.study.experiment import run_experiment
    from cdprfollow.study.scenario.loading import load_scenario
    scene = Path(__file__).resolve().parents[2] / "examples" / "surfaces" / "cylinder.toml"
    result = run_experiment(load_scenario(str(scene), ["task.law=gpm-preview"], seed=0), None,
                            make_figures=False)
    log, world = result.log, result.experiment.world
    n = world.sensors.positions.shape[0]
    dev = (np.column_stack([log[f"strue_{i + 1}"] for i in range(n)])
           + world.sensors.calibration_offsets - result.experiment.metric_settings.desired_distance)
    moving = (log["phase"] == PHASES["path"]) & np.isfinite(dev).all(axis=1)
    return float(np.sqrt(np.mean(dev[moving].mean(axis=1) ** 2)) * 1e3)


def test_the_trailing_beams_follow_the_cylinder_on_their_echo_points(monkeypatch) -> None:
    """Over the cylinder's flank the platform is tilted against the surface under its trailing
    beams by more than the cone: their echoes come along the edge ray, and their slopes from
    points placed along the axis are those of the wrong place. Seed 0: 0.25 mm RMS on the echo
    points, 0.5 mm without."""
    assert _mean_rms_on_the_cylinder() < 0.35
    from cdprfollow.control import controller
    monkeypatch.setattr(controller, "PreviewConfig", lambda: PreviewConfig(echo_points=False))
    assert _mean_rms_on_the_cylinder() > 0.35


def test_beam_normals_turn_z_p_to_the_slope_along_the_path() -> None:
    """A platform pitched by β about x_w over the slopes g along +y_w: each normal is
    ᵖR_w (g d, −1)/√(1 + g²) when the platform has no tilt across the path; a NaN slope
    gives z_p (eq. 4's row)."""
    beta = np.radians(7.0)
    rot = spatial.rotation_about([1.0, 0.0, 0.0], beta) @ np.diag([1.0, -1.0, -1.0])
    g = np.array([0.0, np.tan(np.radians(25.0)), np.nan])
    got = preview.beam_normals(g, np.array([0.0, 1.0]), rot)
    for i in range(2):
        world = np.array([0.0, g[i], -1.0]) / np.sqrt(1.0 + g[i] ** 2)
        np.testing.assert_allclose(got[i], rot.T @ world, atol=1e-15)
    np.testing.assert_array_equal(got[2], [0.0, 0.0, 1.0])
    # across the path the platform's own tilt is kept: a roll about y_w stays in the normal
    roll = spatial.rotation_about([0.0, 1.0, 0.0], 0.1) @ rot
    n = preview.beam_normals(np.zeros(1), np.array([0.0, 1.0]), roll)[0]
    assert abs((roll @ n)[0] - roll[0, 2]) < 1e-15


def test_echo_points_lie_on_a_ramp_read_by_a_turning_cone() -> None:
    """A platform that pitches from 0 to 12° while it moves over a 25° ramp, read by a 4° cone
    (the nearest echo along the edge ray): points along the beam axis lie 4–5 mm off the ramp
    (the edge ray meets it 14 mm ahead of the axis); placed on the echo rays of the beams'
    fitted lines they lie on it, and the trailing beams' slopes are the ramp's."""
    from cdprfollow.model.robots import acrobot
    robot = acrobot()
    layout = np.array([[0.0, -0.07, 0.0], [0.0606, 0.035, 0.0], [-0.0606, 0.035, 0.0]])
    cone, g = np.radians(4.0), np.tan(np.radians(25.0))
    normal = np.array([0.0, g, -1.0]) / np.sqrt(1.0 + g * g)     # into the ramp z = g·y
    model = preview.PreviewModel(robot, layout)
    for k in range(30):
        t, y = 0.1 * k, 0.45 + 0.004 * k
        pitch = np.radians(12.0) * k / 29
        pose = spatial.make_pose(spatial.rotation_about([1.0, 0.0, 0.0], -pitch)
                                 @ np.diag([1.0, -1.0, -1.0]), [0.6, y, 0.45 + g * y])
        origins = pose[:3, 3] + layout @ pose[:3, :3].T
        theta = np.arccos(normal @ pose[:3, 2])
        s = -origins @ normal / np.cos(max(theta - cone, 0.0))
        lengths, _ = robot.inverse_kinematics(pose)
        model.observe(t, s, np.ones(3, dtype=bool), np.full(3, t), lengths, None, pose)
        model.feedforward(s, np.array([0.0, 0.04, 0.0]))
    late = np.arange(model.points.shape[0]) >= 30            # after the first ten ticks
    off_axis = np.abs(model.points[late, 2] - g * model.points[late, 1])
    off_echo = np.abs(model.echo_points[late, 2] - g * model.echo_points[late, 1])
    assert off_axis.min() > 3e-3
    assert off_echo.max() < 2e-4
    np.testing.assert_allclose(model.last_slopes[1:], g, atol=5e-3)
    without = preview.PreviewModel(robot, layout, PreviewConfig(echo_points=False))
    without.points, without.sources, without.pose = model.points, model.sources, model.pose
    assert np.abs(without.slopes(s, np.array([0.0, 1.0]))[1:] - g).max() > 0.02


def _level(y: float, z: float = 0.25) -> np.ndarray:
    return spatial.make_pose(np.diag([1.0, -1.0, -1.0]), [0.6, y, z])


def test_the_map_of_a_ramp_gives_its_slope_and_feedforward() -> None:
    """A level platform moving along +y_w over the ramp z = g·y: the encoder lengths (inverse
    kinematics) place the readings on the ramp, every beam's slope is g and the feed-forward
    is v sin α."""
    from cdprfollow.model.robots import acrobot
    robot = acrobot()
    layout = np.array([[0.0, -0.07, 0.0], [0.0606, 0.035, 0.0], [-0.0606, 0.035, 0.0]])
    model = preview.PreviewModel(robot, layout)
    g = 0.2
    for k in range(40):
        t, y = 0.1 * k, 0.4 + 0.004 * k
        pose = _level(y)
        feet = pose[:3, 3] + layout @ pose[:3, :3].T
        s = feet[:, 2] - g * feet[:, 1]  # vertical beams down to the ramp
        lengths, _ = robot.inverse_kinematics(pose)
        model.observe(t, s, np.ones(3, dtype=bool), np.full(3, t), lengths, None, pose)
    assert np.allclose(model.slopes(s, np.array([0.0, 1.0])), g, atol=1e-6)
    ff = model.feedforward(s, np.array([0.0, 0.04, 0.0]))
    a, cone = np.arctan(g), model.config.echo_cone   # the nearest echo along the cone's edge
    assert np.allclose(ff, 0.04 * np.sin(a) / np.cos(a - cone), atol=1e-7)
    model.config = PreviewConfig(echo_cone=None)     # the normal distance's rate
    ff = model.feedforward(s, np.array([0.0, 0.04, 0.0]))
    assert np.allclose(ff, 0.04 * np.sin(a), atol=1e-7)


def test_encoder_estimate_builds_a_at_the_encoder_pose_and_keeps_the_camera_pose() -> None:
    from cdprfollow.control.estimate import build_estimate
    from cdprfollow.control.trajectory import Waypoint
    from cdprfollow.model.robots import acrobot
    robot = acrobot()
    camera, encoder = _level(0.4), _level(0.45, 0.3)
    wp = Waypoint(time=0.0, position=np.array([0.6, 0.4, 0.25]), rotation=camera[:3, :3],
                  velocity=np.zeros(3))
    est = build_estimate(robot, 1e-6, 0.0, camera, np.full(3, 0.2), np.ones(3, dtype=bool),
                         wp, "path")
    out = preview.encoder_estimate(robot, 1e-6, est, encoder)
    assert np.allclose(out.a, robot.jacobian(encoder)) and not np.allclose(out.a, est.a)
    assert out.pose is est.pose
    assert preview.encoder_estimate(robot, 1e-6, est, None) is est


def test_local_parabola_gives_the_slope_ahead() -> None:
    """degree=2: z = a_j + g u + c u² gives g + 2 c L at the lookahead L."""
    rng = np.random.default_rng(1)
    pts, src = [], []
    for j, off in enumerate((0.0, 0.003)):
        u = rng.uniform(-0.03, 0.01, 15)
        pts.append(np.column_stack((np.zeros(15), u, off + 0.3 * u + 4.0 * u * u)))
        src.append(np.full(15, j))
    cfg = PreviewConfig(degree=2, lookahead=0.005)
    got = local_slope(np.vstack(pts), np.concatenate(src), np.zeros(3), np.array([0.0, 1.0]), cfg)
    assert got == pytest.approx(0.3 + 2 * 4.0 * 0.005, abs=1e-9)


# -- the leading beam's slope-change detector (adaptive window) ----------------------------------

SPACING = 0.0032
"""One reading every 3.2 mm along the path (0.04 m/s, 12.5 Hz)."""
SIGMA = 0.2e-3
"""The readings' σ (m), PreviewConfig.reading_std."""


def _detector_stats(height, n: int, rng: np.random.Generator, cfg: PreviewConfig) -> list:
    """slope_change on readings z = height(u) + N(0, σ²) taken every SPACING, once per new
    reading as the model runs it: the points within reach behind the newest, u relative to it."""
    u_all = SPACING * np.arange(n)
    z_all = height(u_all) + rng.normal(0.0, SIGMA, n)
    out = []
    for k in range(n):
        u = u_all[:k + 1] - u_all[k]
        near = np.abs(u) <= cfg.reach
        out.append(preview.slope_change(u[near], z_all[:k + 1][near], cfg.window, SIGMA,
                                        cfg.change_readings, cfg.min_spread))
    return out


def test_slope_change_detects_a_25_degree_crease_within_three_readings() -> None:
    """A flat surface that bends up 25° at u = 0.04 m, half-way between two readings: on
    every one of 200 noisy traverses the detector passes ±k within the first three readings
    past the bend (m = 2, k = 4: on the second, 168 of 200, else on the third; 1.6 mm past
    the bend the first reading alone is only ≈ 2.6 of its σ off), and in fewer than 1 % of
    the tests before it (none with this seed)."""
    cfg = PreviewConfig()
    g, rng = np.tan(np.radians(25.0)), np.random.default_rng(7)
    bend = 12.5 * SPACING
    first = 13                                           # the first reading past the bend
    early = tests = 0
    for _ in range(200):
        stats = _detector_stats(lambda u: g * np.maximum(u - bend, 0.0), first + 3, rng, cfg)
        fired = [k for k, s in enumerate(stats) if s is not None and abs(s) > cfg.change_sigmas]
        assert any(first <= k < first + 3 for k in fired)
        early += sum(k < first for k in fired)
        tests += sum(s is not None for s in stats[:first])
    assert early / tests < 0.01


@pytest.mark.parametrize("radius", [0.9, 0.5])
def test_slope_change_is_quiet_on_a_noisy_curve(radius: float) -> None:
    """A convex arc of radius 0.9 m (the cylinder, the fuselage panel) and 0.5 m, read with
    σ = 0.2 mm: a false alarm in fewer than 0.1 % of the 5760 tests (none with this seed;
    the curvature bends the long window's line away from the newest readings by ≈ 0.05 mm
    at 0.9 m, ≈ 0.1 mm at 0.5 m; the rate is 0.09 % at 0.3 m and 1.5 % at 0.2 m)."""
    cfg = PreviewConfig()
    rng = np.random.default_rng(3)
    alarms = tests = 0
    for _ in range(60):
        stats = _detector_stats(lambda u: np.sqrt(radius ** 2 - (u - 0.15) ** 2) - radius,
                                100, rng, cfg)
        s = np.array([x for x in stats if x is not None])
        tests += s.size
        alarms += int(np.count_nonzero(np.abs(s) > cfg.change_sigmas))
    assert tests > 5000
    assert alarms / tests < 1e-3


def test_slope_change_ignores_two_readings_on_opposite_sides() -> None:
    """Two newest readings 10 σ and 6 σ off on opposite sides (outliers, not a slope): no
    alarm, the two do not leave the line on the same side."""
    u = SPACING * np.arange(-9, 1)
    z = np.zeros(u.size)
    z[-2], z[-1] = 10 * SIGMA, -6 * SIGMA
    assert preview.slope_change(u, z, 0.008, SIGMA, 2) == 0.0
    z[-1] = 0.0
    z[-1] = 10 * SIGMA                      # both: a step, detected
    assert preview.slope_change(u, z, 0.008, SIGMA, 2) > 4.0
    assert preview.slope_change(u[-4:], z[-4:], 0.008, SIGMA, 2) is None   # too few older


def test_the_model_switches_the_leading_beam_to_the_short_window_at_a_crease() -> None:
    """A level platform along +y_w over a floor that bends up 25° at y = 0.52: the leading
    beam (sensor 1) is fitted with ``change_window`` from the crease on, for ``change_hold``
    long windows, and with the long window before and after; with ``adaptive_window`` off,
    never."""
    from cdprfollow.model.robots import acrobot
    robot = acrobot()
    layout = np.array([[0.0, -0.07, 0.0], [0.0606, 0.035, 0.0], [-0.0606, 0.035, 0.0]])
    g, crease = np.tan(np.radians(25.0)), 0.52
    rng = np.random.default_rng(0)
    for adaptive in (True, False):
        model = preview.PreviewModel(robot, layout, PreviewConfig(adaptive_window=adaptive))
        on = []
        for k in range(60):
            t, y = 0.1 * k, 0.4 + 0.004 * k
            pose = _level(y)
            feet = pose[:3, 3] + layout @ pose[:3, :3].T
            s = feet[:, 2] - g * np.maximum(feet[:, 1] - crease, 0.0) + rng.normal(0, SIGMA, 3)
            model.observe(t, s, np.ones(3, dtype=bool), np.full(3, t),
                          robot.inverse_kinematics(pose)[0], None, pose)
            model.slopes(s, np.array([0.0, 1.0]))
            on.append((float(feet[0, 1]), model.adapting))
        switched = [yy for yy, a in on if a]
        if not adaptive:
            assert not switched
            continue
        # one reading per 4 mm tick: on the second or the third past the crease, then held
        # while the footprint is less than 2 long windows (16 mm) past the change point
        assert switched and crease < switched[0] <= crease + 3 * 0.004 + 1e-9
        assert 3 <= len(switched) and switched[-1] - switched[0] <= 2.0 * 0.008 + 1e-9
        assert not any(a for yy, a in on if yy < crease)


def test_local_slope_with_a_hinge_gives_the_slope_after_the_bend() -> None:
    """z = a_j + g u + Δg max(0, u − h): the slope after the bend, g + Δg, exactly, whatever
    the sources' offsets; None while fewer than two points lie past the bend."""
    u = np.linspace(-0.03, 0.0, 12)
    h = -0.004
    pts = np.column_stack((np.zeros(12), u, 0.002 + 0.05 * u + 0.4 * np.maximum(u - h, 0.0)))
    got = local_slope(pts, np.zeros(12, dtype=int), np.zeros(3), np.array([0.0, 1.0]),
                      PreviewConfig(), hinge=h)
    assert got == pytest.approx(0.45, abs=1e-9)
    assert local_slope(pts, np.zeros(12, dtype=int), np.zeros(3), np.array([0.0, 1.0]),
                       PreviewConfig(), hinge=-0.001) is None


def test_one_reading_detects_a_crease_when_its_residual_is_large() -> None:
    """A 25° crease 3.1 mm behind a reading (0.1 mm after the previous one): that first
    reading past the bend is ≈ 1.45 mm off the line, a statistic of ≈ 5 σ in the median
    (its own noise and the extrapolated line's). With the single-reading test at k1 = 4.5
    it is detected on that reading on 147 of 200 traverses (this seed); the two-reading sum
    alone, diluted by the reading before the bend, on 16."""
    g, rng = np.tan(np.radians(25.0)), np.random.default_rng(11)
    bend = (12.0 + 0.1 / 3.2) * SPACING
    first = 13
    single = PreviewConfig(change_single_sigmas=4.5)
    pair = PreviewConfig()
    hits = {"single": 0, "pair": 0}
    for _ in range(200):
        u_all = SPACING * np.arange(first + 1)
        z_all = g * np.maximum(u_all - bend, 0.0) + rng.normal(0.0, SIGMA, u_all.size)
        u = u_all - u_all[-1]
        near = np.abs(u) <= single.reach
        for name, cfg in (("single", single), ("pair", pair)):
            m = preview.change_detected(u[near], z_all[near], cfg.window, cfg)
            hits[name] += m > 0
            if name == "single" and m:
                assert m in (1, 2)
    assert hits["single"] >= 130
    assert hits["pair"] < 40


@pytest.mark.parametrize("radius", [0.9, 0.5])
def test_one_reading_test_is_quiet_on_a_noisy_curve(radius: float) -> None:
    """The convex arcs of ``test_slope_change_is_quiet_on_a_noisy_curve`` with the
    single-reading test at k1 = 4.5 added (a Gaussian false alarm 2 Q(4.5) = 6.8e-6 per
    test):
    no more alarms than the two-reading test alone allows (fewer than 0.1 % of 5760)."""
    cfg = PreviewConfig(change_single_sigmas=4.5)
    rng = np.random.default_rng(3)
    alarms = tests = 0
    for _ in range(60):
        u_all = SPACING * np.arange(100)
        z_all = (np.sqrt(radius ** 2 - (u_all - 0.15) ** 2) - radius
                 + rng.normal(0.0, SIGMA, u_all.size))
        for k in range(u_all.size):
            u = u_all[:k + 1] - u_all[k]
            near = np.abs(u) <= cfg.reach
            if np.count_nonzero(near) < cfg.change_readings + 3:
                continue
            tests += 1
            alarms += preview.change_detected(u[near], z_all[:k + 1][near], cfg.window,
                                              cfg) > 0
    assert tests > 5000
    assert alarms / tests < 1e-3


def test_one_reading_test_passes_a_single_outlier_the_pair_test_does_not() -> None:
    """A single 8 σ outlier as the newest reading, the one before it on the other side:
    the two-reading test stays quiet (opposite sides), the single-reading test at k1 = 5
    fires on it — the cost of detecting one reading sooner (docs/studies.md)."""
    u = SPACING * np.arange(-9, 1)
    z = np.zeros(u.size)
    z[-2], z[-1] = -0.5 * SIGMA, 8 * SIGMA
    assert preview.change_detected(u, z, 0.008, PreviewConfig()) == 0
    assert preview.change_detected(u, z, 0.008, PreviewConfig(change_single_sigmas=5.0)) == 1
    assert preview.change_detected(u, z, 0.008, PreviewConfig(change_single_sigmas=9.0)) == 0


@pytest.mark.parametrize("alpha_deg", [10.0, 25.0, 40.0])
def test_feedforward_with_the_cone_cancels_the_edge_ray_reading(alpha_deg: float) -> None:
    """A level platform over a ramp of angle α > the cone's 4°: the nearest echo comes along
    the cone's edge ray tilted towards the ramp, s(y) = (z0 − y tan α)/(cos 4° + tan α sin 4°),
    which changes 1/cos(α − 4°) faster than the normal distance; the feed-forward with
    ``cone`` is its opposite (finite difference), without it it falls short by that factor.
    Within the cone (a 3° ramp) the two agree."""
    a, c, v, h = np.radians(alpha_deg), np.radians(4.0), 0.04, 1e-6
    s = lambda y: (0.3 - y * np.tan(a)) / (np.cos(c) + np.tan(a) * np.sin(c))  # noqa: E731
    rate = (s(v * h) - s(-v * h)) / (2 * h)
    ff = feedforward_rates(np.array([np.tan(a)]), v, 0.0, cone=c)
    assert ff[0] == pytest.approx(-rate, rel=1e-8)
    plain = feedforward_rates(np.array([np.tan(a)]), v, 0.0)
    assert plain[0] == pytest.approx(-rate * np.cos(a - c), rel=1e-8)
    g = np.array([np.tan(np.radians(3.0)), np.nan])
    assert np.array_equal(feedforward_rates(g, v, 0.0, cone=c), feedforward_rates(g, v, 0.0))


def _leader_echo_errors(config: PreviewConfig) -> np.ndarray:
    """Distances (m) between the map's echo points of the leading beam and the true echoes of
    its readings (the simulator's cone, noise-free), for the readings within 30 mm past the
    crease of the default scene; a level platform moving along +y_w at 4 mm per tick."""
    from cdprfollow.model.robots import acrobot
    from cdprfollow.sim.sensors.distance import DistanceSensorArray
    from cdprfollow.sim.surfaces.composite import fuselage_scene
    robot, surface = acrobot(), fuselage_scene()
    layout = np.array([[0.0, -0.07, 0.0], [0.0606, 0.035, 0.0], [-0.0606, 0.035, 0.0]])
    sensors = DistanceSensorArray(layout, rng=np.random.default_rng(0),
                                  calibration_offsets=np.zeros(3))
    model = preview.PreviewModel(robot, layout, config)
    truth = []
    for k in range(45):
        t, pose = 0.1 * k, _level(0.42 + 0.004 * k, 0.2)
        s = sensors.true_distances(pose, surface)
        truth.append(sensors.echo_points(pose, surface)[0])
        lengths, _ = robot.inverse_kinematics(pose)
        model.observe(t, s, np.ones(3, dtype=bool), np.full(3, t), lengths, None, pose)
        model.feedforward(s, np.array([0.0, 0.04, 0.0]))
    truth = np.asarray(truth)
    mine = model.echo_points[model.sources == 0]     # one reading of sensor 1 per tick
    ramp = (truth[:, 1] > 0.55) & (truth[:, 1] < 0.58)
    return np.linalg.norm(mine[ramp] - truth[ramp], axis=1)


def test_the_leading_beams_first_ramp_readings_are_placed_again_on_their_echoes() -> None:
    """Over a 25° crease a 4° cone's echo jumps 13 mm ahead of the axis before the leading
    beam's slope says so: its first readings on the ramp go on the axis (the slope of the
    tick before is the floor's), off their echoes by about that much, and the trailing beams,
    fitted on these points, would meet the ramp early. Placed again with the newest slope
    (``echo_replace`` = 2) every one lies on its echo."""
    placed_once = _leader_echo_errors(PreviewConfig(echo_replace=0))
    assert placed_once.max() > 0.01
    assert _leader_echo_errors(PreviewConfig()).max() < 1e-3


def _cogiro_seed_12(saturation: str) -> dict:
    from cdprfollow.study.experiment import run_experiment
    from cdprfollow.study.scenario.loading import load_scenario
    scenario = load_scenario("cogiro", ["initial.position=[1.3,0.37,0.25]",
                                        f"control.saturation={saturation}"], seed=12)
    return run_experiment(scenario, None, make_figures=False).metrics


def test_a_large_platform_slows_its_path_at_the_crease_instead_of_its_main_task() -> None:
    """`cogiro` (1 m platform, anchors 1.2 m from its origin) turns onto the ramp at about
    v tan 25° / 0.105 m ≈ 0.18 rad/s while its sensors straddle the crease, ≈ 0.2 m/s of
    cable, twice the bound. Scaled as a whole, that command halves the main task's decay
    too: on seed 12 the mean distance error leaves the reconvergence band at the leading
    beam's crossing and again at the trailing beams', 2.2 s apart. With the path slowed
    first (`auto` for `gpm-preview`) it is back within 0.1 s, the path 0.7 s late."""
    path = _cogiro_seed_12("auto")
    assert path["reconvergence_time_s"] <= 1.0
    assert 0.1 < path["path_delay_s"] < 2.0 and path["path_slowed_ticks"] > 0
    assert path["completed"]
    uniform = _cogiro_seed_12("uniform")
    assert uniform["reconvergence_time_s"] > 2.0 and uniform["path_delay_s"] == 0.0
