"""Closed-loop outcomes of the paper's experiment, against ground truth.

Tolerances come from the sensing. The distance floor and the orientation floor are what this
run's calibration offsets alone impose (metrics.sensing_floor); what remains is the sensors'
noise, averaged over the final window. :func:`floor_tolerances` derives the bounds from the
scenario: a reading's σ is ``sqrt(noise_std² + quantum²/12)`` (0.204 mm: σ 0.2 mm, quantum
0.14 mm); the final window (1 s) holds ``n = window / sensors.period`` readings per sensor
(12 at 0.08 s), so the mean over the window of one sensor has σ_s = σ / sqrt(n) (0.059 mm)
and the mean of the three sensors σ_d = σ_s / sqrt(3) (0.034 mm); the tilt of the plane
through three points on a circle of radius r (0.07 m), each off by σ_s, has σ_s / (r
sqrt(3/2)) per axis, sqrt(2) of it in magnitude (0.055°). A run must match its floors within
K_SIGMA = 4 of these σ (0.14 mm and 0.22°). Runs match to ≤ 0.09 mm and ≤ 0.09° (seeds 0–7);
a bias of 0.8 mm in e1 moves the true distance by 0.8 mm and fails.

(The loop averages the noise further — the platform follows the readings with the time
constant 1/λ1 ≈ 1.1 s — so these σ are upper bounds of the run's own scatter.)
"""

from __future__ import annotations

import copy
import dataclasses
import math
from typing import Any

import numpy as np
import pytest

from cdprfollow.control.controller import Measurements
from cdprfollow.study.build import build_experiment
from cdprfollow.study.experiment import run_experiment
from cdprfollow.study.scenario import Scenario, load_scenario
from cdprfollow.study.experiment import simulate

K_SIGMA = 4.0
"""How many σ of the window-averaged noise a run may stand off its sensing floors."""


def floor_tolerances(s: Scenario, window: float = 1.0) -> tuple[float, float]:
    """(distance tolerance (mm), orientation tolerance (deg)) of a run against its floors:
    K_SIGMA σ of the noise averaged over the final ``window`` s (module docstring)."""
    sc = s.sensors
    sigma = math.hypot(sc.noise_std, sc.quantum / math.sqrt(12.0))
    positions = np.asarray(sc.positions, dtype=float)
    n_sensors = positions.shape[0]
    per_sensor = sigma / math.sqrt(max(1, int(window / sc.period + 1e-9)))
    centred = positions[:, :2] - positions[:, :2].mean(axis=0)
    radius = float(np.sqrt(np.mean(np.sum(centred ** 2, axis=1))))
    sigma_d = per_sensor / math.sqrt(n_sensors)
    sigma_tilt = math.sqrt(2.0) * per_sensor / (radius * math.sqrt(n_sensors / 2.0))
    return K_SIGMA * sigma_d * 1e3, K_SIGMA * math.degrees(sigma_tilt)


def assert_at_the_sensing_floor(m: dict[str, Any], s: Scenario) -> None:
    """The run's final true errors equal its sensing floors, within the noise."""
    tol_d, tol_o = floor_tolerances(s)
    off_d = abs(m["final_distance_error_mm"]) - m["distance_floor_mm"]
    off_o = m["final_orientation_error_deg"] - m["orientation_floor_deg"]
    assert abs(off_d) <= tol_d, (
        f"|final distance error| {abs(m['final_distance_error_mm']):.3f} mm is "
        f"{off_d:+.3f} mm off its sensing floor {m['distance_floor_mm']:.3f} mm "
        f"(noise allows ±{tol_d:.3f} mm, {K_SIGMA:g} σ)")
    assert abs(off_o) <= tol_o, (
        f"final orientation error {m['final_orientation_error_deg']:.3f}° is {off_o:+.3f}° "
        f"off its sensing floor {m['orientation_floor_deg']:.3f}° (noise allows "
        f"±{tol_o:.3f}°, {K_SIGMA:g} σ)")


def test_floor_tolerances_of_the_default_sensors(default_scenario) -> None:
    """The numbers of the module docstring."""
    tol_d, tol_o = floor_tolerances(default_scenario)
    assert tol_d == pytest.approx(0.136, abs=0.002)
    assert tol_o == pytest.approx(0.22, abs=0.005)
    assert tol_d < 0.8 / 4  # a 0.8 mm bias is far outside


@pytest.fixture(scope="module")
def default_run():
    return run_experiment(load_scenario("acrobot"))


def test_default_run_meets_the_papers_outcomes(default_run) -> None:
    m = default_run.metrics
    assert 2.5 <= m["settling_time_s"] <= 4.5
    assert m["reconverged"] and m["reconvergence_time_s"] <= 4.0
    assert abs(m["final_distance_error_mm"]) <= 3.0
    assert_at_the_sensing_floor(m, default_run.experiment.scenario)
    lo, hi = m["tension_band_n"]
    assert lo <= m["tension_min_n"] and m["tension_max_n"] <= hi
    # a ratio of two random draws: gated for the default run only
    assert m["accuracy_ratio"] >= 15.0
    assert m["completed"]


def test_accuracy_ratio_is_gated_on_the_default_run_only(default_run) -> None:
    """Issue 3: "a ratio of two random draws: gate on it for this default run only"."""
    from cdprfollow.study.report import outcome_checks

    assert default_run.metrics["accuracy_ratio_gated"] is True
    assert "accuracy ratio" in default_run.metrics["checks"]
    other = dict(default_run.metrics, accuracy_ratio_gated=False, accuracy_ratio=3.0)
    names = [c.name for c in outcome_checks(other, 3.4)]
    assert "accuracy ratio" not in names and "final distance error" in names
    from cdprfollow.study.experiment import is_default_run

    assert not is_default_run(load_scenario("acrobot", seed=1))
    assert not is_default_run(load_scenario("acrobot", ["camera.model=rendered"]))


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_other_seeds_reach_the_sensing_floor(seed: int) -> None:
    s = load_scenario("acrobot", seed=seed)
    m = run_experiment(s).metrics
    assert m["completed"]
    assert_at_the_sensing_floor(m, s)
    assert m["reconverged"]
    lo, hi = m["tension_band_n"]
    assert lo <= m["tension_min_n"] and m["tension_max_n"] <= hi
    # the vision error is the camera's, the distance error the sensors': an order apart
    assert m["vision_position_error_mm"] > 5.0 * abs(m["final_distance_error_mm"])


class _Recorder:
    """Passes the world's measurements to the controller and keeps a copy of each, with the
    command."""

    def __init__(self, controller: Any) -> None:
        self.controller = controller
        self.measurements: list[Measurements] = []
        self.commands: list[np.ndarray] = []

    def update(self, meas: Measurements) -> Any:
        self.measurements.append(copy.deepcopy(meas))
        out = self.controller.update(meas)
        self.commands.append(out.cable_velocity.copy())
        return out


class _Replay(_Recorder):
    """Gives the controller recorded measurements, tick by tick, instead of its world's."""

    def __init__(self, controller: Any, measurements: list[Measurements]) -> None:
        super().__init__(controller)
        self._recorded = iter(measurements)

    def update(self, meas: Measurements) -> Any:
        return super().update(copy.deepcopy(next(self._recorded)))


TWIN_SECONDS = 12.0
"""Settling on the floor, then the path's first 4 s (it starts at 8 s)."""

TWIN_TRUTH = ["initial.position=[0.625, 0.355, 0.262]", "initial.rpy_deg=[-3.0, 5.0, 2.0]",
              "surface.crease_y=0.5", "surface.radius=1.1"]
"""A different true state for the twin: start pose, surface; its seed 7 (below) also draws
another true robot (exit points, anchors, stiffness), other sensor offsets, camera biases."""


@pytest.fixture(scope="module")
def twin_runs():
    """World A runs with its own measurements; its twin B, built from another seed with
    another start pose and surface, runs its own plant while its controller receives A's
    measurements, tick by tick."""
    a = build_experiment(load_scenario("acrobot"))
    rec = _Recorder(a.controller)
    log_a = simulate(a.world, rec, TWIN_SECONDS, a.rates)
    b = build_experiment(load_scenario("acrobot", TWIN_TRUTH, seed=7))
    replay = _Replay(b.controller, rec.measurements)
    log_b = simulate(b.world, replay, TWIN_SECONDS, b.rates)
    return a, b, rec, replay, log_a, log_b


def test_command_does_not_depend_on_the_true_state(twin_runs) -> None:
    """Belief sees measurements only (docs/design.md §1): a twin world with another true
    robot, start pose and surface, fed the same measurements, commands the same cable
    velocities at every tick; a controller that read the plant's pose, the true robot, the
    surface or any other truth would differ."""
    a, b, rec, replay, log_a, log_b = twin_runs
    # the twin's truth differs from the first tick: geometry, surface, start pose
    assert np.abs(a.world.plant.robot.exit_points - b.world.plant.robot.exit_points).max() \
        > 1e-3
    assert abs(a.world.surface.height(np.array([0.6]), np.array([0.6]))[0]
               - b.world.surface.height(np.array([0.6]), np.array([0.6]))[0]) > 1e-3
    assert abs(log_a["true_x"][0] - log_b["true_x"][0]) > 0.02
    assert len(replay.commands) == len(rec.commands)
    # identical up to round-off: numpy's vectorised kernels may take alignment-dependent
    # paths (a last-bit difference), while any use of the true state shows at ≥ 1e-9
    for k, (ua, ub) in enumerate(zip(rec.commands, replay.commands)):
        np.testing.assert_allclose(
            ub, ua, rtol=1e-12, atol=1e-15,
            err_msg=f"tick {k} (t = {k * a.rates.control_period:.1f} s): same measurements, "
                    f"other truth, other command: the controller reads the true state")
    # and the same commands moved the two platforms differently (other robot, other start)
    moving = np.array([np.abs(u).max() for u in rec.commands])
    assert (moving > 1e-3).sum() > 50  # the platform moves for most of the run
    true_a = np.column_stack([log_a["true_x"], log_a["true_y"], log_a["true_z"]])
    true_b = np.column_stack([log_b["true_x"], log_b["true_y"], log_b["true_z"]])
    assert np.linalg.norm(true_a - true_b, axis=1).min() > 5e-3


def _perturbed(measurements: list[Measurements], t0: float, **change: Any) -> list[Measurements]:
    out = []
    for m in measurements:
        if m.time >= t0:
            fields = {}
            if "distance" in change and m.distances is not None:
                fields["distances"] = m.distances + change["distance"]
            if "tag_shift" in change and "mp" in m.tags:
                tags = dict(m.tags)
                mp = tags["mp"].copy()
                mp[:3, 3] += change["tag_shift"]
                tags["mp"] = mp
                fields["tags"] = tags
            m = dataclasses.replace(m, **fields)
        out.append(m)
    return out


@pytest.mark.parametrize("change", [{"distance": np.array([5e-4, 0.0, 0.0])},
                                    {"tag_shift": np.array([0.0, 0.01, 0.0])}],
                         ids=["distance", "platform-tag"])
def test_command_depends_on_the_measurements(twin_runs, change) -> None:
    """The converse, so the twin test cannot pass by ignoring inputs: the same world's
    controller, with one measurement stream changed from t = 9 s on (0.5 mm on sensor 1, or
    the platform tag 10 mm along y_w, on the path), commands other cable velocities."""
    a, _, rec, _, _, _ = twin_runs
    fresh = build_experiment(load_scenario("acrobot"))
    replay = _Replay(fresh.controller, _perturbed(rec.measurements, 9.0, **change))
    simulate(fresh.world, replay, TWIN_SECONDS, fresh.rates)
    k0 = int(round(9.0 / a.rates.control_period))
    np.testing.assert_allclose(replay.commands[:k0], rec.commands[:k0], rtol=1e-12,
                               atol=1e-15)
    diff = max(np.abs(ub - ua).max() for ua, ub in zip(rec.commands[k0:], replay.commands[k0:]))
    assert diff > 1e-5, f"the command ignored a changed measurement (max |Δu| {diff:.2e} m/s)"


def test_converges_from_twenty_degrees_of_yaw() -> None:
    """docs/design.md §2: with eq. (7)–(9) copied (L_ω = I) the yaw feedback has the wrong sign.
    With the correct ᵖL2 the yaw error decays; a perfect camera isolates the law."""
    s = load_scenario("acrobot", ["initial.rpy_deg=[0.0, 0.0, 20.0]", "camera.error_scale=0.0",
                                  "simulation.duration=14.0", "trajectory.start_time=13.0"])
    r = run_experiment(s)
    tu = np.column_stack([r.log["vis_tux"], r.log["vis_tuy"], r.log["vis_tuz"]])
    t = r.log["t"]
    first = np.nonzero(np.isfinite(tu[:, 2]))[0][0]
    assert abs(np.degrees(tu[first, 2])) > 15.0
    # yaw is the pose task's (roll and pitch belong to the distance task, which keeps the
    # platform parallel to the floor while the desired orientation is the tilted target's)
    assert abs(np.degrees(tu[-1, 2])) < 0.5
    # monotone-ish decay: after 2 time constants it is below 20 % of the start
    k = np.searchsorted(t, t[first] + 2.0 / s.lambda1)
    assert abs(tu[k, 2]) < 0.2 * abs(tu[first, 2])


def test_kinematic_plant_follows_the_surface_too() -> None:
    s = load_scenario("acrobot", ["plant.model=kinematic"])
    m = run_experiment(s).metrics
    assert m["completed"]
    assert_at_the_sensing_floor(m, s)
