"""The run's outputs: the loop's rates, the incremental log, the floors, the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cdprfollow.model import spatial
from cdprfollow.cli import main
from cdprfollow.study.build import LEVEL, build_experiment
from cdprfollow.study.experiment import run_experiment
from cdprfollow.study.log import read_csv_log
from cdprfollow.study.metrics import sensing_floor
from cdprfollow.study.scenario import load_scenario
from cdprfollow.sim.sensors.distance import DistanceSensorArray, DistanceSensorSpec
from cdprfollow.sim.world import _SampledInput
from cdprfollow.sim.surfaces import Plane

SHORT = ["simulation.duration=10.0", "trajectory.start_time=6.0"]


def test_sampled_input_rate_and_latency() -> None:
    calls: list[float] = []
    src = _SampledInput(period=0.08, latency=0.05, initial=None)
    seen = []
    for k in range(31):
        t = k * 0.02
        src.advance(t, lambda t=t: calls.append(t) or t)
        seen.append(src.value)
    # one sample per 80 ms, each delivered 50 ms after it was taken
    assert len(calls) == 8
    assert seen[2] is None and seen[3] == 0.0   # 0.06 s ≥ 0 + 0.05 s
    assert seen[6] == 0.0 and seen[7] == pytest.approx(0.08)


def test_sensing_floor_on_a_plane_is_the_mean_offset() -> None:
    """On a plane with laser beams, holding s_i + o_i = s* puts the platform at s* − mean(o)
    with a tilt set by the offsets' plane: the floor formula, analytically."""
    offsets = np.array([0.002, -0.001, 0.0025])
    pos = np.array([[0.0, -0.07, 0.0], [0.0606, 0.035, 0.0], [-0.0606, 0.035, 0.0]])
    sensors = DistanceSensorArray(pos, DistanceSensorSpec(kind="laser"),
                                  rng=np.random.default_rng(0), calibration_offsets=offsets)
    plane = Plane(point=(0, 0, 0), normal=(0, 0, 1))
    pose = spatial.make_pose(LEVEL, [0.6, 0.5, 0.21])
    dist, tilt, _ = sensing_floor(sensors, plane, pose, 0.2)
    assert dist == pytest.approx(abs(offsets.mean()), abs=1e-6)
    # tilt of the plane through the points (x_i, y_i, −o_i)
    pts = np.column_stack([pos[:, :2], -offsets])
    n = np.cross(pts[1] - pts[0], pts[2] - pts[0])
    assert tilt == pytest.approx(spatial.angle_between(n, [0, 0, 1]), abs=1e-6)


def test_run_writes_log_metrics_figures_report(default_scenario, tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert main(["run", "acrobot", "--out", str(out), "--set", SHORT[0], "--set", SHORT[1]]) == 0
    for name in ("log.csv", "metrics.json", "scenario.json", "report.md", "report.html",
                 "fig6_distance_error.png", "fig7a_vision_position.png",
                 "fig7b_vision_rotation.png", "fig8_ground_truth.png", "side_view.png",
                 "tensions.png", "truth.png", "safety.png", "events.csv"):
        assert (out / name).stat().st_size > 0, name
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("settling_time_s", "final_distance_error_mm", "final_orientation_error_deg",
                "final_position_error_mm", "vision_position_error_mm", "accuracy_ratio",
                "max_transient_mm", "reconvergence_time_s", "steady_rms_mm", "tension_min_n",
                "tension_max_n", "completed", "orientation_floor_deg", "distance_floor_mm"):
        assert key in metrics, key
    assert metrics["distance_floor_mm"] >= 0 and metrics["orientation_floor_deg"] >= 0
    log = read_csv_log(out / "log.csv")
    period = default_scenario.control.period
    assert len(log["t"]) == int(round(10.0 / period)) + 1
    assert np.all(np.diff(log["t"]) > 0)
    html = (out / "report.html").read_text()
    assert "data:image/png;base64," in html and "this run" in html
    # the final files (written atomically through a temporary file) have the ordinary
    # permissions of a file this process creates, those of log.csv (not mkstemp's 0600)
    mode = (out / "log.csv").stat().st_mode & 0o777
    for name in ("metrics.json", "scenario.json", "events.csv", "report.md", "report.html",
                 "fig6_distance_error.png"):
        assert (out / name).stat().st_mode & 0o777 == mode, name
    # a second run into the same directory is refused, then allowed with --force
    assert main(["run", "acrobot", "--out", str(out), "--set", SHORT[0]]) == 2
    assert main(["run", "acrobot", "--out", str(out), "--no-figures", "--force",
                 "--set", SHORT[0], "--set", SHORT[1]]) == 0


def test_log_is_written_incrementally(tmp_path: Path) -> None:
    """An interrupted run keeps what it had: rows reach the disk while the run goes on."""
    from cdprfollow.study.log import RunLog
    from cdprfollow.sim.world import simulate

    exp = build_experiment(load_scenario("acrobot", SHORT))
    path = tmp_path / "log.csv"
    log = RunLog.for_world(exp.world, path, flush_every=10)
    sizes = []
    simulate(exp.world, exp.controller, 3.0, exp.rates, log,
             on_tick=lambda t, out: sizes.append(path.stat().st_size))
    assert sizes[0] == sizes[5]                # header only at first
    assert sizes[5] < sizes[12] < sizes[25]    # rows appended while the run goes on
    log.close()


def test_cli_errors_are_one_line_and_exit_2(capsys) -> None:
    assert main(["run", "acrobot", "--out", "/tmp/x", "--set", "task.gain_ratio=-1"]) == 2
    err = capsys.readouterr().err
    assert err.strip().count("\n") == 0
    assert "task.gain_ratio: expected a value > 0, got -1" in err
    assert main([]) == 2


def test_scenarios_lists_the_builtins(capsys) -> None:
    assert main(["scenarios"]) == 0
    assert "acrobot" in capsys.readouterr().out


def test_same_seed_same_run() -> None:
    a = run_experiment(load_scenario("acrobot", SHORT)).metrics
    b = run_experiment(load_scenario("acrobot", SHORT)).metrics
    for key in ("final_distance_error_mm", "vision_position_error_mm", "tension_min_n"):
        assert a[key] == b[key]


class _ListRecorder:
    """The smallest recorder: a list of the loop's ticks (no RunLog)."""

    def __init__(self) -> None:
        self.ticks: list = []
        self.flushes = 0

    def record(self, tick) -> None:
        self.ticks.append(tick)

    def flush(self) -> None:
        self.flushes += 1


def test_the_loop_records_into_any_recorder() -> None:
    """The loop hands a recorder one TickRecord per tick, knowing nothing of RunLog; a RunLog
    fed those records afterwards holds exactly the log of a run recorded directly."""
    from cdprfollow.sim.record import TickRecord
    from cdprfollow.sim.world import simulate as loop
    from cdprfollow.study.experiment import simulate
    from cdprfollow.study.log import RunLog

    scenario = load_scenario("acrobot", SHORT)
    exp = build_experiment(scenario)
    recorder = _ListRecorder()
    assert loop(exp.world, exp.controller, 3.0, exp.rates, recorder) is recorder
    ticks = recorder.ticks
    assert recorder.flushes == 1 and len(ticks) == 31
    assert all(isinstance(k, TickRecord) for k in ticks)
    np.testing.assert_allclose([k.time for k in ticks], np.arange(31) * 0.1)
    assert ticks[0].true_distances.shape == (3,)  # the beams' truth (sensor ticks)
    assert not np.array_equal(ticks[0].pose, ticks[-1].pose)  # snapshots, not the plant's own
    # the records hold everything the log needs
    replayed = RunLog.for_world(exp.world, desired_distance=scenario.task.desired_distance)
    for k in ticks:
        replayed.record(k)
    again = build_experiment(scenario)
    direct = simulate(again.world, again.controller, 3.0, again.rates,
                      RunLog.for_world(again.world,
                                       desired_distance=scenario.task.desired_distance))
    assert replayed.columns == direct.columns
    np.testing.assert_array_equal(replayed.array(), direct.array())
    assert loop(again.world, again.controller, 0.2, again.rates) is None  # nothing recorded


def test_read_csv_log_refuses_a_file_that_is_not_a_run_log(tmp_path: Path) -> None:
    from cdprfollow.errors import CdprFollowError

    path = tmp_path / "other.csv"
    path.write_text("t,s_1,u_1\n0.0,0.2,0.0\n1.0,0.2,0.0\n", encoding="utf-8")
    with pytest.raises(CdprFollowError, match="not a run log: no column 'phase'"):
        read_csv_log(path)


def test_atomic_writes_follow_the_umask(tmp_path: Path) -> None:
    import os

    from cdprfollow.files import write_json_atomic

    old = os.umask(0o027)
    try:
        write_json_atomic(tmp_path / "m.json", {"a": 1})
        (tmp_path / "plain.txt").write_text("x")
    finally:
        os.umask(old)
    assert (tmp_path / "m.json").stat().st_mode & 0o777 == 0o640
    assert (tmp_path / "plain.txt").stat().st_mode & 0o777 == 0o640
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_speed_is_information_not_an_outcome_check(tmp_path: Path) -> None:
    """A slow machine must not fail a correct run: no check reads the wall time; the
    real-time factor is in the report and metrics.json, as information."""
    from cdprfollow.study.report import outcome_checks, write_report

    m = run_experiment(load_scenario("acrobot", SHORT)).metrics
    assert "real_time_factor" in m and "speed" not in m["checks"]
    slow = dict(m, real_time_factor=1e-3, wall_time_s=1e4)
    assert [c.passed for c in outcome_checks(slow, 3.4)] == \
        [c.passed for c in outcome_checks(m, 3.4)]
    md, _ = write_report(tmp_path, "acrobot", slow, 3.4)
    text = md.read_text()
    assert "real-time factor 0×; information, not an outcome check" in text
    assert "| speed |" not in text and "wall time ≤" not in text


def test_run_check_exits_1_when_an_outcome_check_fails(tmp_path: Path, capsys) -> None:
    """A short run whose path never arrives fails "completed": exit 0 without --check, 1 with
    it, after writing everything; metrics.json's "passed" is false either way."""
    args = ["run", "acrobot", "--no-figures", "--set", SHORT[0], "--set", SHORT[1]]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    assert main([*args, "--out", str(tmp_path / "b"), "--check"]) == 1
    err = capsys.readouterr().err
    assert "outcome checks failed (" in err and "completed" in err and "--check" in err
    for run in ("a", "b"):
        m = json.loads((tmp_path / run / "metrics.json").read_text())
        assert m["passed"] is False and m["checks"]["completed"] is False
        assert (tmp_path / run / "log.csv").stat().st_size > 0
        assert (tmp_path / run / "events.csv").exists()


def test_run_check_exits_0_when_every_outcome_check_holds(tmp_path: Path) -> None:
    assert main(["run", "acrobot", "--no-figures", "--check", "--out", str(tmp_path)]) == 0
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["passed"] is True and all(m["checks"].values()) and m["unavailable"] == {}


def test_run_help_describes_check(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "--check exit with status 1 when an outcome check fails" in out
    assert "1 with --check when an outcome check failed" in out


@pytest.mark.filterwarnings("error::RuntimeWarning")
@pytest.mark.parametrize("override, lost", [
    # (a platform started below the floor is refused before the run: tests/study/test_workspace.py)
    ("initial.rpy_deg=[179,0,0]", "sensors 1, 2, 3"),           # the beams point up
    ("sensors.positions=[[0.0,-5.0,0.0],[4.0,2.5,0.0],[-4.0,2.5,0.0]]", "sensor 3"),
])
def test_a_true_beam_off_the_surface_gives_null_metrics_and_failed_checks(
        tmp_path: Path, capsys, override: str, lost: str) -> None:
    """The sensing floor cannot be computed when a true beam meets no surface at the final
    pose: the run still ends with a metrics.json whose floors are null with a reason, the
    checks that need them fail, and no traceback or numpy warning reaches the user."""
    out = tmp_path / "run"
    assert main(["run", "acrobot", "--no-figures", "--out", str(out), "--set", override]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["distance_floor_mm"] is None and m["orientation_floor_deg"] is None
    assert m["unavailable"]["distance_floor_mm"].startswith("the true beam")
    assert lost in m["unavailable"]["distance_floor_mm"]
    assert all("\n" not in why for why in m["unavailable"].values())
    assert m["checks"]["distance error vs sensing floor"] is False
    assert m["checks"]["orientation vs sensing floor"] is False
    assert m["checks"]["reconvergence after the crease"] is False
    assert m["passed"] is False
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err and "Warning" not in captured.err
    assert "not computed: distance_floor_mm: the true beam" in captured.out
    assert main(["run", "acrobot", "--no-figures", "--out", str(out), "--force", "--check",
                 "--set", override]) == 1
