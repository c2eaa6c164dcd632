"""Distance sensors: beam models against closed forms, the error model against its statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cdprfollow.errors import ModelError
from cdprfollow.sim.sensors.distance import DistanceSensorArray, DistanceSensorSpec
from cdprfollow.model.spatial import make_pose, rotation_about
from cdprfollow.sim.surfaces import HeightMap, Plane, Surface, fuselage_scene

EPS = np.finfo(float).eps
UPRIGHT = np.diag([1.0, -1.0, -1.0])  # ʷR_p of the nominal pose: z_p down
LAYOUT = np.array([[0.06, 0.0, 0.0], [-0.03, 0.052, 0.0], [-0.03, -0.052, 0.0]])
FLOOR = Plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0))
EXACT = DistanceSensorSpec(noise_std=0.0, quantum=0.0, calibration_std=0.0)
EXACT_LASER = DistanceSensorSpec(kind="laser", noise_std=0.0, quantum=0.0, calibration_std=0.0)
ALPHA = EXACT.cone_half_angle


def array(spec: DistanceSensorSpec = EXACT, positions=LAYOUT, seed: int = 0, **kw):
    return DistanceSensorArray(positions, spec, rng=np.random.default_rng(seed), **kw)


def pose(x: float = 0.5, y: float = 0.3, z: float = 0.2, tilt_axis=(1.0, 0.0, 0.0),
         tilt: float = 0.0, yaw: float = 0.0) -> np.ndarray:
    """Platform pose: upright, then yaw about z_p and a tilt about an F_p axis."""
    r = UPRIGHT @ rotation_about((0.0, 0.0, 1.0), yaw) @ rotation_about(tilt_axis, tilt)
    return make_pose(r, (x, y, z))


def sensor_heights(t_wp: np.ndarray, positions=LAYOUT) -> np.ndarray:
    return (positions @ t_wp[:3, :3].T + t_wp[:3, 3])[:, 2]


class NoFoot(Surface):
    """A surface that offers no perpendicular foot: leaves the cone model its rings only."""

    def __init__(self, inner: Surface):
        self.inner = inner

    def _height(self, x, y):
        return self.inner._height(x, y)

    def _gradient(self, x, y):
        return self.inner._gradient(x, y)

    def _hessian(self, x, y):
        return self.inner._hessian(x, y)

    def _ray_cast(self, o, d, max_range):
        return self.inner._ray_cast(o, d, max_range)

    def _closest_points(self, q):
        return np.full_like(q, np.nan)


# ------------------------------------------------------------------------------- validation


@pytest.mark.parametrize("kwargs, word", [
    ({"kind": "sonar"}, "kind"),
    ({"cone_half_angle": 0.0}, "cone_half_angle"),
    ({"cone_half_angle": math.pi / 2}, "cone_half_angle"),
    ({"noise_std": -1e-3}, "noise_std"),
    ({"quantum": -1e-3}, "quantum"),
    ({"calibration_std": np.nan}, "calibration_std"),
    ({"period": 0.0}, "period"),
    ({"latency": -0.01}, "latency"),
    ({"min_range": 0.0}, "min_range"),
    ({"min_range": 0.5, "max_range": 0.4}, "min_range"),
    ({"cone_rings": 0}, "cone_rings"),
    ({"cone_rings": 2.5}, "cone_rings"),
    ({"period": "fast"}, "period"),
])
def test_spec_rejects_bad_values(kwargs, word) -> None:
    with pytest.raises(ModelError, match=word):
        DistanceSensorSpec(**kwargs)


def test_default_spec_is_the_papers_sensor() -> None:
    spec = DistanceSensorSpec()
    # σ_d = sqrt(2² + 0.2² + 0.04²) mm = 2.01 mm (§II-A.1), the quantum being σ_q √12.
    assert spec.combined_std == pytest.approx(2.01e-3, abs=5e-6)
    assert spec.quantum / math.sqrt(12) == pytest.approx(0.04e-3, rel=1e-12)
    assert spec.period == 0.08 and spec.kind == "ultrasonic"


def test_array_rejects_bad_arguments() -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(ModelError, match="at least 3"):
        DistanceSensorArray(LAYOUT[:2], rng=rng)
    with pytest.raises(ModelError, match="collinear"):
        DistanceSensorArray([[0, 0, 0], [0.1, 0, 0], [0.3, 0, 0.05]], rng=rng)
    with pytest.raises(ModelError, match="shape"):
        DistanceSensorArray(np.zeros((3, 4)), rng=rng)
    with pytest.raises(ModelError, match="Generator"):
        DistanceSensorArray(LAYOUT, rng=np.random.RandomState(0))
    with pytest.raises(ModelError, match="calibration_offsets"):
        DistanceSensorArray(LAYOUT, rng=rng, calibration_offsets=[0.0, 0.0])
    with pytest.raises(ModelError, match="axis"):
        DistanceSensorArray(LAYOUT, rng=rng, axis=(0, 0, 0))
    with pytest.raises(ModelError, match="spec"):
        DistanceSensorArray(LAYOUT, {"kind": "laser"}, rng=rng)
    sensors = DistanceSensorArray(LAYOUT, rng=rng)
    with pytest.raises(ModelError, match="rotation"):
        sensors.measure(make_pose(2 * UPRIGHT, (0, 0, 0.2)), FLOOR)
    with pytest.raises(ModelError, match="4×4"):
        sensors.measure(np.eye(3), FLOOR)
    with pytest.raises(ModelError, match="Surface"):
        sensors.measure(pose(), "floor")


def test_layout_collinear_along_the_beam_is_rejected() -> None:
    """Three beams in one vertical plane cannot sense the tilt about it."""
    with pytest.raises(ModelError, match="collinear"):
        array(positions=[[0, 0, 0], [0, 0, 0.1], [0.1, 0, 0.0]], axis=(1.0, 0.0, 0.0))


@pytest.mark.parametrize("n", [3, 4, 7])
def test_any_number_of_sensors_from_three(n: int) -> None:
    angles = 2 * np.pi * np.arange(n) / n
    positions = 0.06 * np.column_stack([np.cos(angles), np.sin(angles)])  # (n, 2): z = 0
    sensors = array(DistanceSensorSpec(), positions=positions)
    assert len(sensors) == n
    assert sensors.positions.shape == (n, 3) and np.all(sensors.positions[:, 2] == 0.0)
    assert sensors.calibration_offsets.shape == (n,)
    for out in (sensors.measure(pose(), FLOOR), sensors.true_distances(pose(), FLOOR)):
        assert out.shape == (n,) and np.all(np.isfinite(out))
    assert sensors.echo_points(pose(), FLOOR).shape == (n, 3)


def test_properties_are_read_only() -> None:
    sensors = array(DistanceSensorSpec())
    for arr in (sensors.positions, sensors.axis, sensors.calibration_offsets,
                sensors.ray_directions):
        with pytest.raises(ValueError):
            arr[0] = 1.0


# ------------------------------------------------------------------------------ beam models


@settings(max_examples=40, deadline=None)
@given(x=st.floats(-1, 1), y=st.floats(-1, 1), z=st.floats(0.05, 0.35),
       yaw=st.floats(-np.pi, np.pi))
def test_laser_on_a_level_plane_reads_exactly_the_height(x, y, z, yaw) -> None:
    t = pose(x, y, z, yaw=yaw)
    for spec in (EXACT_LASER, EXACT):
        np.testing.assert_allclose(array(spec).measure(t, FLOOR), z, rtol=4 * EPS)


def test_laser_reads_along_its_axis_on_a_tilted_platform() -> None:
    t = pose(tilt_axis=(0.3, 1.0, 0.0), tilt=0.2)
    expected = sensor_heights(t) / math.cos(0.2)
    np.testing.assert_allclose(array(EXACT_LASER).measure(t, FLOOR), expected, rtol=1e-14)


def test_a_custom_axis_is_used() -> None:
    axis = np.array([0.0, 0.3, 1.0]) / math.hypot(0.3, 1.0)  # in F_p
    sensors = array(EXACT_LASER, axis=axis)
    np.testing.assert_allclose(sensors.axis, axis)
    t = pose()
    # The beam makes the angle atan(0.3) with the vertical.
    np.testing.assert_allclose(sensors.true_distances(t, FLOOR),
                               sensor_heights(t) * math.hypot(0.3, 1.0), rtol=1e-14)


@settings(max_examples=60, deadline=None)
@given(frac=st.floats(0.0, 0.98), azimuth=st.floats(0.0, 2 * np.pi), yaw=st.floats(-3, 3))
def test_cone_within_alpha_reads_the_perpendicular_distance(frac, azimuth, yaw) -> None:
    tilt = frac * ALPHA
    t = pose(tilt_axis=(math.cos(azimuth), math.sin(azimuth), 0.0), tilt=tilt, yaw=yaw)
    # The foot of the perpendicular is inside the cone: its ray is cast, exactly.
    np.testing.assert_allclose(array().true_distances(t, FLOOR), sensor_heights(t),
                               rtol=16 * EPS)


@settings(max_examples=60, deadline=None)
@given(excess=st.floats(0.02, 6.0), azimuth=st.floats(0.0, 2 * np.pi), yaw=st.floats(-3, 3))
def test_cone_beyond_alpha_reads_the_edge_ray(excess, azimuth, yaw) -> None:
    tilt = ALPHA * (1.0 + excess)
    t = pose(tilt_axis=(math.cos(azimuth), math.sin(azimuth), 0.0), tilt=tilt, yaw=yaw)
    # The nearest echo in the cone comes along the edge ray in the foot's azimuth, at the
    # angle tilt − α from the normal; that ray is cast, so the reading is exact.
    expected = sensor_heights(t) / math.cos(tilt - ALPHA)
    np.testing.assert_allclose(array().true_distances(t, FLOOR), expected, rtol=16 * EPS)
    laser = array(EXACT_LASER).true_distances(t, FLOOR)
    assert np.all(array().true_distances(t, FLOOR) < laser)


@settings(max_examples=40, deadline=None)
@given(tilt_frac=st.floats(0.0, 3.0), azimuth=st.floats(0.0, 2 * np.pi))
def test_cone_rings_alone_read_the_best_sampled_ray(tilt_frac, azimuth) -> None:
    """Without the foot ray, the reading over a plane is s⊥ / max_u(u·n) over the sampled rays.

    This is the sampling's accuracy, exactly: ray u meets the plane at s⊥ / (u·n).
    """
    tilt = tilt_frac * ALPHA
    t = pose(tilt_axis=(math.cos(azimuth), math.sin(azimuth), 0.0), tilt=tilt)
    sensors = array()
    rays_w = sensors.ray_directions @ t[:3, :3].T
    best = np.max(rays_w @ np.array([0.0, 0.0, -1.0]))
    np.testing.assert_allclose(sensors.true_distances(t, NoFoot(FLOOR)),
                               sensor_heights(t) / best, rtol=16 * EPS)


def test_cone_sampling_is_axis_plus_rings_inside_the_cone() -> None:
    for rings in (1, 2, 3, 5):
        dirs = array(DistanceSensorSpec(cone_rings=rings)).ray_directions
        assert dirs.shape == (1 + 3 * rings * (rings + 1), 3)
        np.testing.assert_allclose(np.linalg.norm(dirs, axis=1), 1.0, atol=4 * EPS)
        polar = np.arccos(np.clip(dirs[:, 2], -1.0, 1.0))
        assert polar.max() == pytest.approx(ALPHA, abs=1e-12)
        np.testing.assert_array_equal(dirs[0], [0.0, 0.0, 1.0])
    assert array(EXACT_LASER).ray_directions.shape == (1, 3)


def test_cone_sees_the_panel_before_the_crease_and_the_laser_does_not() -> None:
    """Paper Fig. 6: s1 dips as the platform reaches the panel."""
    scene = fuselage_scene(crease_y=0.55)
    one = np.array([[0.0, 0.0, 0.0], [0.01, 0.01, 0.0], [-0.01, 0.01, 0.0]])
    cone, laser = array(positions=one), array(EXACT_LASER, positions=one)
    s = 0.2
    # The cone's edge reaches the floor s·tan α beyond the axis: far from the crease both read
    # s; once the edge ray meets the rising panel, the cone reads less while the laser still
    # reads s.
    far = pose(y=0.55 - s * math.tan(ALPHA) - 0.02, z=s)
    assert cone.true_distances(far, scene)[0] == pytest.approx(s, abs=4 * EPS)
    near = pose(y=0.55 - 0.005, z=s)
    assert laser.true_distances(near, scene)[0] == pytest.approx(s, abs=4 * EPS)
    reading = cone.true_distances(near, scene)[0]
    assert reading < s - 1e-3
    # The echo is a real one: on the panel, inside the cone, at the reported distance...
    echo = cone.echo_points(near, scene)[0]
    origin = near[:3, 3]
    assert echo[1] > 0.55
    assert echo[2] == pytest.approx(float(scene.height(echo[0], echo[1])), abs=1e-15)
    assert np.linalg.norm(echo - origin) == pytest.approx(reading, rel=1e-14)
    beam = near[:3, :3] @ [0.0, 0.0, 1.0]
    assert (echo - origin) @ beam / reading >= math.cos(ALPHA) - 1e-15
    # ... and the nearest: no ray of a dense sampling of the cone (by symmetry the nearest
    # one lies in the y-z plane, where the foot ray is clamped to the cone's edge) is nearer.
    polar = np.linspace(0.0, ALPHA, 81)
    az = np.linspace(0.0, 2 * np.pi, 721)
    p, a = np.meshgrid(polar, az)
    local = np.column_stack([(np.sin(p) * np.cos(a)).ravel(), (np.sin(p) * np.sin(a)).ravel(),
                             np.cos(p).ravel()])
    dense = scene.ray_cast(origin, local @ near[:3, :3].T)
    assert reading <= dense.min() + 1e-12


def test_no_echo_gives_nan_everywhere() -> None:
    x = np.linspace(0.0, 0.2, 5)
    small = HeightMap(x, x, np.zeros((5, 5)))  # defined on [0, 0.2]² only
    sensors = array(DistanceSensorSpec())
    t = pose(x=2.0, y=2.0)
    assert np.all(np.isnan(sensors.true_distances(t, small)))
    assert np.all(np.isnan(sensors.measure(t, small)))
    assert np.all(np.isnan(sensors.echo_points(t, small)))
    # Beams pointing up see nothing either.
    up = make_pose(np.eye(3), (0.5, 0.3, 0.2))
    assert np.all(np.isnan(sensors.measure(up, FLOOR)))


@pytest.mark.parametrize("z", [0.02, 0.45, 5.0])
def test_out_of_range_gives_nan(z: float) -> None:
    sensors = array(DistanceSensorSpec())
    assert np.all(np.isnan(sensors.measure(pose(z=z), FLOOR)))
    # The true distance is still known (ground truth has no window).
    np.testing.assert_allclose(sensors.true_distances(pose(z=z), FLOOR), z, rtol=4 * EPS)


def test_range_window_applies_to_the_sensors_own_reading() -> None:
    """With a +10 mm offset the window [0.03, 0.40] m is met at true distances [0.02, 0.39]."""
    offsets = np.array([0.01, 0.0, -0.01])
    spec = DistanceSensorSpec(noise_std=0.0, quantum=0.0)
    sensors = array(spec, calibration_offsets=offsets)
    r = sensors.measure(pose(z=0.395), FLOOR)
    assert np.isnan(r[0]) and r[1] == pytest.approx(0.395) and r[2] == pytest.approx(0.385)
    r = sensors.measure(pose(z=0.035), FLOOR)
    assert r[0] == pytest.approx(0.045) and r[1] == pytest.approx(0.035) and np.isnan(r[2])


# ------------------------------------------------------------------------------ error model


def test_offsets_are_drawn_once_per_array() -> None:
    spec = DistanceSensorSpec(noise_std=0.0, quantum=0.0)
    sensors = array(spec, seed=3)
    t = pose()
    first = sensors.measure(t, FLOOR)
    for _ in range(5):
        np.testing.assert_array_equal(sensors.measure(t, FLOOR), first)
    np.testing.assert_allclose(first - 0.2, sensors.calibration_offsets, atol=4 * EPS)
    assert not np.allclose(array(spec, seed=4).calibration_offsets, sensors.calibration_offsets)
    given_offsets = np.array([1e-3, -2e-3, 0.5e-3])
    np.testing.assert_array_equal(array(spec, calibration_offsets=given_offsets)
                                  .calibration_offsets, given_offsets)


def test_offsets_have_the_spec_std_over_many_arrays() -> None:
    """N = 9000 offsets from 3000 arrays: mean within 5 σ/√N, std within 5 σ/√(2N)."""
    spec = DistanceSensorSpec()
    rng = np.random.default_rng(2024)
    offsets = np.concatenate([DistanceSensorArray(LAYOUT, spec, rng=rng).calibration_offsets
                              for _ in range(3000)])
    n, sigma = offsets.size, spec.calibration_std
    assert abs(offsets.mean()) <= 5 * sigma / math.sqrt(n)
    assert abs(offsets.std(ddof=1) - sigma) <= 5 * sigma / math.sqrt(2 * n)


def test_readings_are_quantised_to_the_step() -> None:
    spec = DistanceSensorSpec(noise_std=0.0, calibration_std=0.0)
    q = spec.quantum
    sensors = array(spec)
    heights = 0.2 + np.linspace(0.0, 10.0, 101) * q  # steps of a tenth of a quantum
    readings = np.array([sensors.measure(pose(z=z), FLOOR) for z in heights])
    steps = readings / q
    np.testing.assert_allclose(steps, np.round(steps), rtol=0, atol=1e-9)
    assert np.all(np.abs(readings - heights[:, None]) <= q / 2 * (1 + 1e-9))
    # Successive readings differ by 0 or exactly one step; eleven levels over ten quanta.
    diffs = np.diff(readings[:, 0]) / q
    np.testing.assert_allclose(diffs[np.abs(diffs) > 0.5], 1.0, rtol=1e-9)
    assert np.unique(np.round(steps[:, 0])).size in (10, 11)


def test_readings_have_the_spec_mean_and_std() -> None:
    """20 000 readings (2000 sensors × 10 reads) over a level plane at 0.2 m, offsets zero.

    Reading = Q(s + n), n ~ N(0, σ²), Q rounding to q. For σ/q = 1.44, Sheppard's
    corrections are exact up to terms in exp(−2π²σ²/q²) ≈ 1e-18: mean s, variance
    σ² + q²/12, fourth central moment μ4 = 3σ⁴ + 6σ² q²/12 + q⁴/80 (noise plus an independent
    uniform rounding error). Tolerances: 5 standard errors, SE(mean) = sd/√N,
    SE(sd) = sqrt(μ4 − sd⁴) / (2 sd √N).
    """
    spec = DistanceSensorSpec()
    gx, gy = np.meshgrid(np.linspace(-0.1, 0.1, 40), np.linspace(-0.1, 0.1, 50))
    positions = np.column_stack([gx.ravel(), gy.ravel()])
    sensors = array(spec, positions=positions, seed=77, calibration_offsets=np.zeros(2000))
    s = 0.2 + 0.3 * spec.quantum  # off the quantisation grid
    t = pose(z=s)
    readings = np.concatenate([sensors.measure(t, FLOOR) for _ in range(10)])
    n = readings.size
    sigma, q = spec.noise_std, spec.quantum
    var = sigma**2 + q**2 / 12
    mu4 = 3 * sigma**4 + 6 * sigma**2 * q**2 / 12 + q**4 / 80
    sd = math.sqrt(var)
    assert abs(readings.mean() - s) <= 5 * sd / math.sqrt(n)
    assert abs(readings.std(ddof=1) - sd) <= 5 * math.sqrt(mu4 - var**2) / (2 * sd * math.sqrt(n))


def test_seeds_reproduce_readings() -> None:
    spec = DistanceSensorSpec()
    a, b, c = array(spec, seed=9), array(spec, seed=9), array(spec, seed=10)
    t = pose()
    ra = [a.measure(t, FLOOR) for _ in range(4)]
    rb = [b.measure(t, FLOOR) for _ in range(4)]
    rc = [c.measure(t, FLOOR) for _ in range(4)]
    np.testing.assert_array_equal(ra, rb)
    assert not np.array_equal(ra, rc)


def test_every_read_draws_n_noise_values_whatever_the_geometry() -> None:
    """The random stream must not depend on which sensors have an echo."""
    spec = DistanceSensorSpec(quantum=0.0)
    offsets = np.zeros(3)
    a = array(spec, seed=5, calibration_offsets=offsets)
    b = array(spec, seed=5, calibration_offsets=offsets)
    up = make_pose(np.eye(3), (0.5, 0.3, 0.2))
    a.measure(pose(z=0.2), FLOOR)
    a.measure(pose(z=0.2), FLOOR)
    assert np.all(np.isnan(b.measure(pose(z=2.0), FLOOR)))  # out of range: still draws
    assert np.all(np.isnan(b.measure(up, FLOOR)))  # no echo at all: still draws
    np.testing.assert_array_equal(a.measure(pose(z=0.2), FLOOR), b.measure(pose(z=0.2), FLOOR))
    twin = np.random.default_rng(5)
    c = array(spec, seed=5, calibration_offsets=offsets)
    np.testing.assert_allclose(c.measure(pose(z=0.2), FLOOR) - 0.2,
                               twin.normal(0.0, spec.noise_std, 3), atol=4 * EPS)
