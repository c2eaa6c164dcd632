"""An input that never arrives is a fault event and a failed check, not a silent hold.

Each case runs the CLI in-process (``run --check``) for a short run with a short
``safety.max_wait``: the run must exit 1, ``metrics.json`` must say ``passed: false`` with the
reason of the ``completed`` check, and ``events.csv`` must name what never arrived.
"""

from __future__ import annotations

import csv
import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from cdprfollow.cli import main
from cdprfollow.control.controller import ControllerConfig, Measurements, SurfaceFollowingController
from cdprfollow.study.build import mp_tag_mounting, nominal_robot

SHORT = ["simulation.duration=1.6", "trajectory.start_time=0.5", "safety.max_wait=1"]

CASES = {
    # the target's centre is in the image, its corners are not (a tag whose centre the geometry
    # puts out of the image is refused before the run: test_a_tag_out_of_view_is_refused)
    "target tag off-camera": (["camera.look_at=[0.6,-0.2,0.0]"], {"camera target"}),
    "camera errors ×30": (["camera.error_scale=30"], {"camera mp"}),
    "sensor latency": (["sensors.latency=1e6"], {"sensor 1", "sensor 2", "sensor 3"}),
    "platform tag lost from 0": (['faults=[{kind="camera_loss",tag="mp"}]'], {"camera mp"}),
    "start tag lost from 0": (['faults=[{kind="camera_loss",tag="start"}]'], {"camera start"}),
    "target tag lost from 0": (['faults=[{kind="camera_loss",tag="target"}]'],
                               {"camera target"}),
}


def _run(out: Path, sets: list[str]) -> int:
    argv = ["run", "--out", str(out), "--no-figures", "--check"]
    for item in SHORT + sets:
        argv += ["--set", item]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return main(argv)


def _events(out: Path) -> list[dict[str, str]]:
    with (out / "events.csv").open(newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize("case", list(CASES))
def test_an_input_never_seen_is_an_event_and_a_failed_check(tmp_path: Path, case: str) -> None:
    sets, sources = CASES[case]
    out = tmp_path / "run"
    assert _run(out, sets) == 1
    m = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    assert m["passed"] is False and m["checks"]["completed"] is False
    never = [e for e in _events(out) if e["kind"] == "never_seen"]
    assert {e["source"] for e in never} == sources
    assert all("never seen" in e["message"] or "no valid reading" in e["message"]
               for e in never)
    assert all(float(e["time_s"]) == pytest.approx(1.0) for e in never)
    assert m["path_refused"] and "in 1 s" in m["path_refused"]
    assert m["check_reasons"]["completed"].startswith("the path never started: ")


def test_a_tag_out_of_view_is_refused_before_the_run(tmp_path: Path) -> None:
    """A start tag the camera's geometry puts out of the image: exit 2 naming it, no run."""
    out = tmp_path / "run"
    assert _run(out, ["camera.look_at=[5.0,5.0,0.0]"]) == 2
    assert not (out / "metrics.json").exists()


def test_the_report_gives_the_reason(tmp_path: Path) -> None:
    out = tmp_path / "run"
    argv = ["run", "--out", str(out), "--check"]
    for item in SHORT + ['faults=[{kind="camera_loss",tag="target"}]']:
        argv += ["--set", item]
    assert main(argv) == 1
    report = (out / "report.md").read_text(encoding="utf-8")
    assert "FAIL: the path never started: camera: target tag never seen in 1 s" in report
    assert "target tag never seen" in (out / "report.html").read_text(encoding="utf-8")


def test_a_short_run_with_every_input_has_no_never_seen_event(tmp_path: Path) -> None:
    """The wait does not trigger when every input arrives (the short run still fails
    ``completed``, for another reason)."""
    out = tmp_path / "run"
    assert _run(out, []) == 1
    assert not [e for e in _events(out) if e["kind"] == "never_seen"]
    m = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    assert m["path_refused"] is None
    assert m["check_reasons"]["completed"] == ("the platform did not arrive at the target "
                                               "before the run ended")


def test_controller_refuses_after_max_wait_and_brakes(default_scenario) -> None:
    """Unit level: no tag at all for ``max_wait`` → one event per missing input, phase
    ``fault``, command zero; nothing before the deadline."""
    s = default_scenario
    ctrl = SurfaceFollowingController(nominal_robot(s), np.array(s.sensors.positions),
                                      mp_tag_mounting(s), ControllerConfig(max_wait=2.0))
    d = np.full(3, s.task.desired_distance)
    for k in range(20):
        out = ctrl.update(Measurements(time=0.1 * k, distances=d))
        assert out.phase == "waiting" and not out.events
    out = ctrl.update(Measurements(time=2.0, distances=d))
    assert out.phase == "fault"
    assert [(e.source, e.kind) for e in out.events] == [
        ("camera mp", "never_seen"), ("camera start", "never_seen"),
        ("camera target", "never_seen")]
    assert ctrl.refused is not None and "platform tag never seen in 2 s" in ctrl.refused
    out = ctrl.update(Measurements(time=2.1, distances=d))
    assert out.phase == "fault" and not out.events  # one event, not one per tick
    np.testing.assert_array_equal(out.cable_velocity, np.zeros(8))
