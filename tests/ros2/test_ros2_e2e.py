"""End to end over real ROS 2: the simulated robot and the controller node in two processes,
talking only through topics, run the paper's experiment; its outcome checks hold as in the
in-process run. The command latency is measured and printed (not asserted beyond sanity)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")

from cdprfollow.study.experiment import run_experiment  # noqa: E402
from cdprfollow.ros2.domain import isolated_environment, reserve_domain  # noqa: E402
from cdprfollow.ros2.lifecycle_client import change_state, get_state  # noqa: E402
from cdprfollow.study.scenario import load_scenario  # noqa: E402

SIM_TIMEOUT = 80.0
"""Wall-clock seconds the 26 s run may take (it runs in real time)."""


def _start(args: list[str], env: dict[str, str], log: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "cdprfollow.cli", "ros2", *args],
                            stdout=log.open("w"), stderr=subprocess.STDOUT, env=env)


def _stop(proc: subprocess.Popen) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


@pytest.fixture
def domain():
    """A ROS domain id no other process on this machine uses meanwhile."""
    with reserve_domain() as d:
        yield d


def test_paper_experiment_over_ros2(default_scenario, tmp_path: Path, domain: int, monkeypatch) -> None:
    env = isolated_environment(domain)
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")  # this process too
    out = tmp_path / "sim"
    latency_file = tmp_path / "latency.json"
    sim = _start(["sim", "--ros-args", "-p", f"out_dir:={out}"], env, tmp_path / "sim.log")
    ctl = _start(["controller", "--ros-args", "-p", f"latency_report:={latency_file}"], env,
                 tmp_path / "controller.log")
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("e2e_lifecycle_manager", context=ctx)
    try:
        target = "/cdpr_follow_controller"
        assert get_state(node, target, timeout=30.0) == "unconfigured"
        assert change_state(node, target, "configure")
        assert get_state(node, target) == "inactive"
        assert change_state(node, target, "activate")
        sim.wait(timeout=SIM_TIMEOUT)
        assert change_state(node, target, "deactivate")  # ramps to zero, writes the latency
        assert get_state(node, target) == "inactive"
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        _stop(sim)
        ctl_code = _stop(ctl)
    sim_log = (tmp_path / "sim.log").read_text()
    ctl_log = (tmp_path / "controller.log").read_text()
    assert sim.returncode == 0, sim_log[-3000:]
    assert ctl_code == 0, ctl_log[-3000:]
    assert "Traceback" not in ctl_log and "Traceback" not in sim_log

    ros = json.loads((out / "metrics.json").read_text())
    assert (out / "log.csv").exists()
    ref = run_experiment(default_scenario, make_figures=False).metrics
    for m in (ros, ref):
        failed = [k for k, ok in m["checks"].items() if not ok and k != "speed"]
        assert not failed, (failed, m)
    # the same outcome, within what transport delays and the noise draws change
    assert abs(ros["settling_time_s"] - ref["settling_time_s"]) <= 0.8
    assert abs(ros["final_distance_error_mm"] - ref["final_distance_error_mm"]) <= 1.0
    assert abs(ros["distance_floor_mm"] - ref["distance_floor_mm"]) <= 0.1
    assert ros["completed"] and ref["completed"]

    lat = json.loads(latency_file.read_text())
    cmd = lat["command"]
    assert cmd["count"] > 100
    assert 0.0 < cmd["median_ms"] < 1000.0 and 0.0 < cmd["p95_ms"] < 1000.0
    print("\nROS 2 end to end (sensor stamp → command publish): "
          f"median {cmd['median_ms']:.1f} ms, p95 {cmd['p95_ms']:.1f} ms, "
          f"jitter {cmd['jitter_ms']:.1f} ms; transport median "
          f"{lat['transport']['median_ms']:.2f} ms; command period jitter "
          f"{lat['period']['jitter_ms']:.1f} ms")
    keys = ("settling_time_s", "final_distance_error_mm", "distance_floor_mm",
            "final_orientation_error_deg", "vision_position_error_mm", "accuracy_ratio",
            "reconvergence_time_s", "tension_min_n", "tension_max_n")
    for k in keys:
        print(f"  {k:30s} ros2 {ros[k]:9.3f}   in-process {ref[k]:9.3f}")
    (tmp_path / "comparison.json").write_text(json.dumps(
        {"latency": lat, "ros2": {k: ros[k] for k in keys},
         "in_process": {k: ref[k] for k in keys}}, indent=2))
