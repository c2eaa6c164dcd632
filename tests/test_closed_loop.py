"""Closed-loop outcomes of the paper's experiment, against ground truth.

Tolerances come from the sensing: the distance floor and the orientation floor are what
this run's calibration offsets alone impose (metrics.sensing_floor); the noise (σ 0.2 mm,
quantum 0.14 mm) averaged over the final second adds well under 0.1 mm.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from cdprfollow.model import spatial
from cdprfollow.control.controller import Measurements
from cdprfollow.study.build import build_experiment
from cdprfollow.study.experiment import run_experiment
from cdprfollow.study.scenario import load_scenario
from cdprfollow.sim.world import simulate


@pytest.fixture(scope="module")
def default_run():
    return run_experiment(load_scenario("acrobot"))


def test_default_run_meets_the_papers_outcomes(default_run) -> None:
    m = default_run.metrics
    assert 2.5 <= m["settling_time_s"] <= 4.5
    assert m["reconverged"] and m["reconvergence_time_s"] <= 4.0
    assert abs(m["final_distance_error_mm"]) <= 3.0
    assert abs(abs(m["final_distance_error_mm"]) - m["distance_floor_mm"]) <= 1.0
    assert abs(m["final_orientation_error_deg"] - m["orientation_floor_deg"]) <= 0.5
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
    m = run_experiment(load_scenario("acrobot", seed=seed)).metrics
    assert m["completed"]
    assert abs(abs(m["final_distance_error_mm"]) - m["distance_floor_mm"]) <= 1.0
    assert abs(m["final_orientation_error_deg"] - m["orientation_floor_deg"]) <= 0.5
    assert m["reconverged"]
    lo, hi = m["tension_band_n"]
    assert lo <= m["tension_min_n"] and m["tension_max_n"] <= hi
    # the vision error is the camera's, the distance error the sensors': an order apart
    assert m["vision_position_error_mm"] > 5.0 * abs(m["final_distance_error_mm"])


def test_command_does_not_depend_on_the_true_state() -> None:
    """Change the plant's true state, keep the measurements: the command is identical."""
    exp = build_experiment(load_scenario("acrobot"))
    simulate(exp.world, exp.controller, 3.0, exp.rates)
    meas = Measurements(time=3.02, distances=np.array([0.201, 0.199, 0.2005]),
                        tags=exp.world.camera.observe(
                            {**exp.world.tag_poses,
                             "mp": exp.world.plant.pose @ exp.world.mp_tag_mounting}),
                        tensions=exp.world.plant.tensions.copy())
    twin = copy.deepcopy(exp.controller)
    before = exp.controller.update(meas).cable_velocity
    plant = exp.world.plant
    plant._pose = spatial.integrate_twist(plant.pose, [0.05, -0.03, 0.02, 0.1, -0.2, 0.3], 1.0)
    plant._tensions = plant.tensions * 3.0
    after = twin.update(meas).cable_velocity
    # identical up to round-off: numpy's vectorised kernels may take alignment-dependent
    # paths (a last-bit difference), while any use of the true state would show at 1e-3
    np.testing.assert_allclose(before, after, rtol=1e-12, atol=1e-16)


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
    m = run_experiment(load_scenario("acrobot", ["plant.model=kinematic"])).metrics
    assert m["completed"]
    assert abs(abs(m["final_distance_error_mm"]) - m["distance_floor_mm"]) <= 1.0
    assert abs(m["final_orientation_error_deg"] - m["orientation_floor_deg"]) <= 0.5
