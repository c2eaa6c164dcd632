"""The error while the platform moves, above the run's own floor (``motion`` in metrics.json).

Unit tests on synthetic logs (a known deviation profile gives a known RMS, max and time
above), then the default scene on seeds 0–3, with bounds derived from the noise and from the
loop's first-order lag, not copied from a run.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cdprfollow.model import spatial
from cdprfollow.sim.record import PHASES
from cdprfollow.sim.surfaces import Plane, fuselage_scene
from cdprfollow.study.metrics import (MetricSettings, deviation_stats, motion_metrics,
                                      motion_segments)

LEVEL = np.diag([1.0, -1.0, -1.0])
POSITIONS = ((0.0, -0.07, 0.0), (0.0606, 0.035, 0.0), (-0.0606, 0.035, 0.0))
S_STAR = 0.2


class FakeLog:
    """The columns :func:`motion_metrics` reads, as a run log gives them."""

    def __init__(self, t: np.ndarray, phase: np.ndarray, rotations: np.ndarray,
                 positions: np.ndarray, strue: np.ndarray, e1: np.ndarray) -> None:
        q = np.array([_quaternion(r) for r in rotations])
        self.cols = {"t": t, "phase": phase.astype(float), "strue": strue, "e1": e1,
                     **{f"true_{k}": positions[:, i] for i, k in enumerate("xyz")},
                     **{f"true_q{k}": q[:, i] for i, k in enumerate("wxyz")}}

    def __getitem__(self, name: str) -> np.ndarray:
        return self.cols[name]


def _quaternion(r: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(r).as_quat()
    return np.array([w, x, y, z])


def _straight_run(dev: np.ndarray, offsets: np.ndarray, *, dt: float = 0.01,
                  roll: np.ndarray | None = None, n_hold: int = 10, n_end: int = 10
                  ) -> tuple[FakeLog, np.ndarray]:
    """A level platform moving along +y over the plane z = 0 (phase path), with the true
    beams at s* − o_i + dev_i; before it ``n_hold`` ticks of hold, after it ``n_end`` of
    arrived. ``roll``: an extra rotation about x_w (rad) on each path tick."""
    k = dev.shape[0]
    n = n_hold + k + n_end
    t = np.arange(n) * dt
    phase = np.full(n, PHASES["path"])
    phase[:n_hold] = PHASES["hold"]
    phase[n_hold + k:] = PHASES["arrived"]
    y = 0.3 + 0.04 * np.clip(t - t[n_hold], 0.0, None)
    pos = np.column_stack([np.full(n, 0.6), y, np.full(n, S_STAR)])
    rot = np.repeat(LEVEL[None], n, axis=0)
    if roll is not None:
        for j in range(k):
            rot[n_hold + j] = spatial.so3_exp([roll[j], 0.0, 0.0]) @ LEVEL
    full = np.zeros((n, 3))
    full[n_hold:n_hold + k] = dev
    strue = S_STAR - offsets[None, :] + full
    e1 = strue + offsets[None, :] - S_STAR
    return FakeLog(t, phase, rot, pos, strue, e1), t


def test_a_sine_deviation_gives_its_rms_max_and_time_above() -> None:
    """A ± 4 mm sine over whole periods: RMS A/√2, max A, time above x a fraction
    1 − (2/π) asin(x/A) of the duration."""
    a, n = 4e-3, 200_000
    dev = a * np.sin(2 * np.pi * 5 * np.arange(n) / n)
    stats = deviation_stats(dev, 10.0)
    assert stats["rms_mm"] == pytest.approx(4.0 / math.sqrt(2), rel=1e-4)
    assert stats["max_mm"] == pytest.approx(4.0, rel=1e-6)
    for x in (1.0, 3.0):
        frac = 1 - 2 / math.pi * math.asin(x / 4.0)
        assert stats[f"time_above_{x:g}mm_s"] == pytest.approx(10.0 * frac, abs=1e-3)


def test_missing_samples_are_left_out_and_an_empty_segment_is_nan() -> None:
    dev = np.array([np.nan, 2e-3, -2e-3, np.nan])
    stats = deviation_stats(dev, 4.0)
    assert stats["rms_mm"] == pytest.approx(2.0) and stats["max_mm"] == pytest.approx(2.0)
    assert stats["time_above_1mm_s"] == pytest.approx(4.0)
    assert stats["time_above_3mm_s"] == 0.0
    assert math.isnan(deviation_stats(np.array([np.nan]), 1.0)["rms_mm"])


def test_motion_metrics_are_relative_to_each_beams_offset() -> None:
    """Beams at s* − o_i exactly (the floor): no deviation whatever the offsets; a known
    profile on one beam shows on that beam and a third of it on the mean."""
    offsets = np.array([2e-3, -1.5e-3, 3e-3])
    k = 400
    dev = np.zeros((k, 3))
    log, _ = _straight_run(dev, offsets)
    m = motion_metrics(log, offsets, Plane(), MetricSettings(sensor_positions=POSITIONS), None)
    for name in ("mean", "beam_1", "beam_2", "beam_3"):
        assert m["true"][name]["max_mm"] == pytest.approx(0.0, abs=1e-9)
        assert m["measured"][name]["max_mm"] == pytest.approx(0.0, abs=1e-9)
    dev[:, 0] = 3e-3 * np.sin(np.linspace(0, 2 * np.pi, k, endpoint=False))
    log, _ = _straight_run(dev, offsets)
    m = motion_metrics(log, offsets, Plane(), MetricSettings(sensor_positions=POSITIONS), None)
    assert m["true"]["beam_1"]["rms_mm"] == pytest.approx(3.0 / math.sqrt(2), rel=1e-9)
    assert m["true"]["beam_1"]["max_mm"] == pytest.approx(3.0, rel=1e-3)
    assert m["true"]["max_beam_mm"] == m["true"]["beam_1"]["max_mm"]
    assert m["true"]["beam_2"]["max_mm"] == pytest.approx(0.0, abs=1e-9)
    assert m["true"]["mean"]["max_mm"] == pytest.approx(1.0, rel=1e-3)
    assert m["path_duration_s"] == pytest.approx(k * 0.01)
    # the hold before and the stop after are not "while the path runs"
    assert set(m["segments"]) == {"approach", "end"}


def _level_beams(roll: float, height: float = S_STAR) -> np.ndarray:
    """The perpendicular distances from the sensors of a platform rolled by ``roll`` (rad)
    about x_w at ``height`` above the plane z = 0 (the ultrasonic beam's nearest echo)."""
    rot = spatial.so3_exp([roll, 0.0, 0.0]) @ LEVEL
    return height + (np.asarray(POSITIONS) @ rot.T)[:, 2]


def test_tilt_deviation_is_measured_from_the_floors_tilt() -> None:
    """The offsets put the platform at rest rolled by β against the plane; rolled by β + φ
    it deviates by asin(sin(β + φ) − sin β) ≈ φ cos β (the readings' plane), not β + φ; the
    floor's own tilt β is reported apart."""
    k = 100
    beta, phi = math.radians(2.0), math.radians(0.5)
    offsets = S_STAR - _level_beams(beta)            # at rest: every reading at s*
    log, _ = _straight_run(np.zeros((k, 3)), offsets, roll=np.full(k, beta + phi))
    log.cols["strue"][10:10 + k] = _level_beams(beta + phi)
    floor = spatial.make_pose(spatial.so3_exp([beta, 0.0, 0.0]) @ LEVEL, [0.6, 0.7, S_STAR])
    m = motion_metrics(log, offsets, Plane(), MetricSettings(sensor_positions=POSITIONS), floor)
    expected = math.degrees(math.asin(math.sin(beta + phi) - math.sin(beta)))
    assert expected == pytest.approx(0.5, abs=0.001)
    assert m["tilt"]["floor_deg"] == pytest.approx(2.0, abs=1e-9)
    assert m["tilt"]["rms_deg"] == pytest.approx(expected, abs=1e-9)
    assert m["tilt"]["max_deg"] == pytest.approx(expected, abs=1e-9)
    assert m["tilt"]["off_creases"]["max_deg"] == pytest.approx(expected, abs=1e-9)
    assert "at_creases" not in m["tilt"]  # no crease


def test_a_platform_holding_its_readings_on_a_curve_has_no_tilt_deviation() -> None:
    """Rolling with a cylinder's normal while every reading stays at s*: zero deviation,
    although the platform's tilt against the normal under its origin is not zero (its
    sensors are not centred)."""
    k = 50
    rolls = np.linspace(0.0, math.radians(6.0), k)
    offsets = np.array([1e-3, -2e-3, 0.5e-3])
    log, _ = _straight_run(np.zeros((k, 3)), offsets, roll=rolls)
    m = motion_metrics(log, offsets, Plane(), MetricSettings(sensor_positions=POSITIONS), None)
    assert m["tilt"]["max_deg"] == pytest.approx(0.0, abs=1e-9)


def test_the_laser_beam_model_measures_the_plane_of_its_hit_points() -> None:
    """A laser (``beam="ray"``) reading a plane tilted by φ about x_p: the hit points' plane
    is tilted by φ."""
    k = 20
    phi = math.radians(1.5)
    log, _ = _straight_run(np.zeros((k, 3)), np.zeros(3))
    y = np.asarray(POSITIONS)[:, 1]
    log.cols["strue"][10:10 + k] = S_STAR + np.tan(phi) * y
    m = motion_metrics(log, np.zeros(3), Plane(), MetricSettings(sensor_positions=POSITIONS),
                       None, beam="ray")
    assert m["tilt"]["max_deg"] == pytest.approx(1.5, abs=1e-9)


def test_segments_follow_the_surface_along_the_path() -> None:
    """On the fuselage: the floor before the crease (approach), the crease from the first
    sensor within reach until ``crease_tail`` after the last one, the panel after it
    (curved), then the stop (end)."""
    k = 1000  # 10 s at 0.04 m/s from y = 0.3: 0.3 … 0.7 m
    log, t = _straight_run(np.zeros((k, 3)), np.zeros(3), n_end=500)
    settings = MetricSettings(creases=(0.55,), sensor_positions=POSITIONS, crease_reach=0.03,
                              crease_tail=1.5, end_window=3.0)
    seg = motion_segments(log, fuselage_scene(crease_y=0.55, radius=0.9), settings)
    assert list(seg) == ["approach", "crease_1", "curved", "end"]
    y = log["true_y"]
    # the leading sensor (y_p = −0.07, i.e. y_w + 0.07) comes within 30 mm at y = 0.55 − 0.1
    start = t[seg["crease_1"]][0]
    assert y[seg["crease_1"]][0] == pytest.approx(0.55 - 0.03 - 0.07, abs=0.04 * 0.01 + 1e-9)
    # the trailing sensors (y_w − 0.035) leave it at y = 0.55 + 0.065, plus 1.5 s
    left = (0.55 + 0.03 + 0.035 - 0.3) / 0.04 + t[10]
    assert t[seg["crease_1"]][-1] == pytest.approx(left + 1.5, abs=0.011)
    assert t[seg["approach"]][-1] < start
    assert np.all(t[seg["curved"]] > t[seg["crease_1"]][-1])
    assert np.all(y[seg["curved"]] > 0.55)
    assert seg["end"].sum() == pytest.approx(300, abs=1)


# -- the default scene, seeds 0–3 --------------------------------------------------------------

@pytest.fixture(scope="module")
def default_runs():
    from cdprfollow.study.experiment import run_experiment
    from cdprfollow.study.scenario import load_scenario

    return [run_experiment(load_scenario("acrobot", [f"simulation.seed={seed}"]))
            for seed in range(4)]


def test_default_scene_motion_metrics_on_seeds_0_to_3(default_runs) -> None:
    for r in default_runs:
        s, m = r.experiment.scenario, r.metrics
        mo = m["motion"]
        noise = s.sensors.noise_std * 1e3                      # mm, one reading
        q = s.sensors.quantum * 1e3 / math.sqrt(12)            # mm, its quantisation
        lam = s.lambda1
        v = s.trajectory.v_max
        slope = math.tan(math.radians(s.surface.crease_slope_deg))
        lag = v * slope / lam * 1e3                            # mm, a first-order loop's ramp lag
        # the panel after the crease's tail is short, and where the platform truly ends (the
        # camera's error) decides whether any of it is left
        assert [k for k in mo["segments"] if k != "curved"] == ["approach", "crease_1", "end"]
        true, meas = mo["true"], mo["measured"]
        # on the floor the surface asks nothing of the distance task; what is left is noise
        # and what leaks from the pose task through the camera-built Â: at worst all of the
        # planned line's vertical speed v_z, lagged by 1/λ1 (seed 3 shows ≈ 40 % of it)
        on_path = r.log["phase"] == 2
        wp_z = r.log["wp_z"][on_path]
        v_z = float(np.max(np.abs(np.diff(wp_z)))) / s.control.period
        approach = true["mean"]["segments"]["approach"]
        assert approach["max_mm"] <= v_z / lam * 1e3 + 3 * math.hypot(noise, q)
        # measured = true + noise on the floor (the held reading of a level beam)
        approach_gap = abs(meas["mean"]["segments"]["approach"]["rms_mm"]
                           - true["mean"]["segments"]["approach"]["rms_mm"])
        assert approach_gap <= 3 * math.hypot(noise, q)
        # the crease is the largest disturbance of the path, and the leading beam meets it
        crease = true["mean"]["segments"]["crease_1"]
        assert crease["max_mm"] == pytest.approx(true["mean"]["max_mm"])
        assert true["max_beam_mm"] == pytest.approx(true["beam_1"]["max_mm"])
        # … by more than the floor's 1 mm band and less than the ramp's full lag
        assert 1.0 < crease["max_mm"] < lag
        assert lag / 2 < true["beam_1"]["max_mm"] < lag
        assert 0.0 < true["mean"]["time_above_1mm_s"] < mo["path_duration_s"]
        assert (true["mean"]["time_above_3mm_s"] > 0) == (true["mean"]["max_mm"] > 3.0)
        assert true["mean"]["time_above_3mm_s"] < true["mean"]["time_above_1mm_s"]
        # on the panel the tilt lags by (v/R)/λ1; off the creases it never exceeds that by
        # more than the orientation check's 0.5°
        tilt_lag = math.degrees(v / s.surface.radius / lam)
        assert mo["tilt"]["off_creases"]["max_deg"] <= tilt_lag + 0.5
        assert mo["tilt"]["at_creases"]["max_deg"] > mo["tilt"]["off_creases"]["max_deg"]
        # the tilt floor is the orientation floor of the final metrics
        assert mo["tilt"]["floor_deg"] == pytest.approx(m["orientation_floor_deg"], abs=1e-6)


def test_compare_summarises_the_motion_metrics() -> None:
    from cdprfollow.study.compare import SUMMARY_METRICS

    keys = [k for k, _ in SUMMARY_METRICS]
    for key in ("motion.true.mean.rms_mm", "motion.true.mean.max_mm", "motion.true.max_beam_mm",
                "motion.tilt.off_creases.rms_deg", "surface_map.shape_rms_mm"):
        assert key in keys


def test_sweep_rows_carry_the_motion_metrics(default_runs) -> None:
    from cdprfollow.study.sweep import flatten

    row = flatten(default_runs[0].metrics)
    assert row["motion.true.mean.rms_mm"] == default_runs[0].metrics["motion"]["true"]["mean"][
        "rms_mm"]
    assert "motion.true.beam_1.segments.crease_1.max_mm" in row
    assert "surface_map.shape_rms_mm" in row


def test_the_report_shows_the_motion_tables(default_runs) -> None:
    from cdprfollow.study.report import motion_tables

    titles = [tb.title for tb in motion_tables(default_runs[0].metrics)]
    assert titles == ["While moving, above this run's floor", "Per segment of the path",
                      "The surface it measured (surface_points.ply)"]


def test_the_tilt_is_measured_with_the_layout_the_controller_knows() -> None:
    """Sensors mounted 3 mm off their nominal places (``sensors.mount_position_std``): a
    platform that holds its readings at s* is tilted against the surface by their height
    differences over the layout, which is the floor's tilt. The tilt's plane takes the nominal
    layout: 0.12° RMS off the creases (seed 0, gpm-preview); with the true layout it read 5.1°."""
    import warnings

    from cdprfollow.study.experiment import run_experiment
    from cdprfollow.study.scenario.loading import load_scenario
    s = load_scenario("acrobot", ["task.law=gpm-preview", "sensors.mount_position_std=0.003"],
                      seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = run_experiment(s, None, make_figures=False)
    assert result.metrics["motion"]["tilt"]["off_creases"]["rms_deg"] < 0.5
