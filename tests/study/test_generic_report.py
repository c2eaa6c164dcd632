"""A generic report: s*, crease rows and checks come from the scenario's surface and tasks."""

from __future__ import annotations

import json
import math

import matplotlib.pyplot as plt
import pytest

from cdprfollow.study import figures
from cdprfollow.study.experiment import run_experiment
from cdprfollow.study.metrics import crossed_creases
from cdprfollow.study.report import comparison_rows, outcome_checks
from cdprfollow.study.scenario import load_scenario


@pytest.fixture(scope="module")
def plane_run(tmp_path_factory: pytest.TempPathFactory):
    out = tmp_path_factory.mktemp("plane")
    result = run_experiment(load_scenario("acrobot", ['surface.kind="plane"']), out)
    return out, result.metrics


def test_a_plane_has_no_crease_rows_line_or_check(plane_run) -> None:
    out, m = plane_run
    assert m["has_crease"] is False and math.isnan(m["crease_time_s"])
    assert m["passed"] is True and m["unavailable"] == {}
    report = (out / "report.md").read_text()
    table = report.split("## Outcome checks")[0]
    assert "crease" not in table
    assert "| reconvergence after the crease | ≤ 4 s (the planned path crosses no crease) | n/a |" \
        in report
    assert "pass 0.00" not in report and "n/a" in (out / "report.html").read_text()
    # every metric stays in metrics.json; the report just does not judge them
    assert json.loads((out / "metrics.json").read_text())["checks"][
        "reconvergence after the crease"] is True


def test_no_crease_line_in_the_figures_of_a_plane(plane_run) -> None:
    _, m = plane_run
    fig, ax = plt.subplots()
    figures._events(ax, {**m, "crease_time_s": 12.0}, 8.0)  # even with a time: no crease
    assert [t.get_text().strip() for t in ax.texts] == ["path starts"]
    figures._events(ax, {"has_crease": True, "crease_time_s": 12.0}, 8.0)
    assert "crease" in [t.get_text().strip() for t in ax.texts]
    plt.close(fig)


def test_creases_come_from_the_surface_and_the_planned_path() -> None:
    assert crossed_creases(load_scenario("acrobot")) == (0.55,)
    assert crossed_creases(load_scenario("acrobot", ['surface.kind="plane"'])) == ()
    # a path that stays on the floor crosses no crease
    assert crossed_creases(load_scenario("acrobot", ["tags.target.xy=[0.6, 0.5]"])) == ()


def test_default_rows_keep_the_crease_and_take_s_star_from_the_scenario() -> None:
    m = {"settling_time_s": 3.6, "settling_band_mm": 1.1, "settling_band": 0.02,
         "final_distance_error_mm": -1.0, "distance_floor_mm": 1.0,
         "final_orientation_error_deg": 2.0, "orientation_floor_deg": 2.0,
         "vision_position_error_mm": 80.0, "vision_offset_mm": [1.0, 2.0, 3.0],
         "accuracy_ratio": 80.0, "camera_final_z_mm": 250.0,
         "camera_final_position_mm": [1.0, 2.0, 250.0], "final_position_error_mm": 70.0,
         "max_transient_mm": 13.0, "reconvergence_time_s": 3.4, "e1_converged_time_s": 19.0,
         "steady_rms_mm": 0.2, "tension_min_n": 4.0, "tension_max_n": 13.0,
         "desired_distance_mm": 250.0, "has_crease": True, "reconverged": True,
         "tension_band_n": [2.0, 80.0], "completed": True}
    rows = {r[0]: r for r in comparison_rows(m)}
    assert rows["camera z of the platform at the end (mm)"][3] == "true s* = 250 mm"
    assert rows["reconvergence after the crease (s)"][1] == "3.40"
    assert "max transient at the crease (mm)" in rows
    checks = {c.name: c for c in outcome_checks(m, 3.4)}
    assert checks["reconvergence after the crease"].applicable
    no_crease = {r[0] for r in comparison_rows({**m, "has_crease": False})}
    assert not any("crease" in r for r in no_crease)


class _Excursion:
    """A run log whose true distance error has an extra excursion of 5 mm over [t0, t1]."""

    def __init__(self, log, t0: float, t1: float) -> None:
        self._log, self._t0, self._t1 = log, t0, t1

    def __getitem__(self, name: str):
        v = self._log[name]
        if name == "dist_err":
            t = self._log["t"]
            v = v.copy()
            v[(t >= self._t0) & (t <= self._t1)] += 5e-3
        return v

    def __getattr__(self, name: str):
        return getattr(self._log, name)


def test_an_excursion_before_the_crease_is_not_the_crease() -> None:
    from cdprfollow.study.metrics import compute_metrics

    result = run_experiment(load_scenario("acrobot"), None)
    exp, log, m = result.experiment, result.log, result.metrics
    assert m["crease_time_s"] == pytest.approx(11.8)  # the leading sensor meets the panel
    early = compute_metrics(_Excursion(log, 9.0, 9.5), exp.world.sensors, exp.world.beam_surface,
                            exp.metric_settings)
    assert early["crease_time_s"] == pytest.approx(m["crease_time_s"])
    assert early["reconvergence_time_s"] == pytest.approx(m["reconvergence_time_s"])
