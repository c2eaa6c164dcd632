"""The ROS 2 nodes on real rclpy: bad parameters refuse to configure; the watchdog stops the
platform when a sensor topic is cut."""

from __future__ import annotations

import itertools
import os
import subprocess
import sys
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.lifecycle import TransitionCallbackReturn  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import Range  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from cdprfollow.ros2 import messages  # noqa: E402
from cdprfollow.ros2.controller_node import ControllerNode  # noqa: E402
from cdprfollow.ros2.sim_core import SimCore  # noqa: E402
from cdprfollow.scenario import load_scenario  # noqa: E402

_DOMAINS = itertools.count(100 + os.getpid() % 50)


def ros_env(domain: int) -> dict[str, str]:
    """Environment of a ROS process isolated on this machine."""
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1")
    env.pop("ROS_LOCALHOST_ONLY", None)
    return env


@pytest.fixture
def context(monkeypatch):
    domain = next(_DOMAINS) % 200
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    yield ctx
    rclpy.try_shutdown(context=ctx)


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("acrobot")


@pytest.mark.parametrize("name, value", [
    ("distance_topics", ["sensors/range_1", "sensors/range_2"]),
    ("control_rate", -10.0),
    ("max_age.distance", float("nan")),
    ("joint_scale", [1.0, 1.0]),
])
def test_bad_parameter_fails_configure_with_its_name(context, scenario, name, value) -> None:
    node = ControllerNode(scenario, context=context,
                          parameter_overrides=[Parameter(name, value=value)])
    try:
        assert node.trigger_configure() == TransitionCallbackReturn.FAILURE
        assert node.failure is not None and "\n" not in node.failure
        assert node.failure.startswith(f"configure failed: parameter {name}: ")
        assert node.core is None  # nothing subscribed, nothing published
    finally:
        node.destroy_node()


def test_cli_node_with_a_bad_parameter_exits_with_a_clear_message() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "cdprfollow.cli", "ros2", "controller", "--ros-args",
         "-p", "autostart:=true", "-p", "control_rate:=-5.0"],
        capture_output=True, text=True, timeout=60, env=ros_env(next(_DOMAINS) % 200))
    assert proc.returncode == 2, proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert last == ("cdpr-follow: error: configure failed: parameter control_rate: expected "
                    "a value > 0, got -5")


def test_watchdog_stops_the_platform_when_a_sensor_topic_is_cut(context, scenario) -> None:
    """Feed the controller node consistent inputs, then stop publishing sensor 2: the command
    ramps to zero within the acceleration limit and stays there."""
    sim = SimCore(scenario)
    sim.start()
    samples = sim.poll()
    ranges = next(s.data for s in samples if s.kind == "ranges")
    tags = next(s.data for s in samples if s.kind == "tags")
    assert {"reference", "mp", "start", "target"} <= set(tags)

    node = ControllerNode(scenario, context=context, parameter_overrides=[
        Parameter("joint_states_topic", value="")])
    assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS
    feeder = rclpy.create_node("feeder", context=context)
    range_pubs = [feeder.create_publisher(Range, f"sensors/range_{i + 1}", 10)
                  for i in range(3)]
    tag_pubs = {n: feeder.create_publisher(messages.tag_message_class("PoseStamped"),
                                           f"tags/{n}", 10) for n in tags}
    commands: list[tuple[float, np.ndarray]] = []
    feeder.create_subscription(Float64MultiArray, "cable_velocity_controller/commands",
                               lambda m: commands.append((time.monotonic(),
                                                          np.array(m.data))), 10)
    cut = {"on": False}

    def publish_ranges() -> None:
        now = feeder.get_clock().now().nanoseconds * 1e-9
        for i, pub in enumerate(range_pubs):
            if not (cut["on"] and i == 1):
                pub.publish(messages.range_message(ranges[i], now, f"s{i}", ultrasound=True,
                                                   field_of_view=0.14, min_range=0.03,
                                                   max_range=0.4))

    def publish_tags() -> None:
        now = feeder.get_clock().now().nanoseconds * 1e-9
        for n, pub in tag_pubs.items():
            pub.publish(messages.pose_message("PoseStamped", tags[n], now, "camera"))

    feeder.create_timer(0.08, publish_ranges)
    feeder.create_timer(1.0 / 30.0, publish_tags)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(feeder)

    def spin(seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)

    try:
        spin(1.0)  # discovery
        assert node.trigger_activate() == TransitionCallbackReturn.SUCCESS
        spin(2.5)
        moving = [u for _, u in commands if np.abs(u).max() > 1e-3]
        assert moving, "the controller never moved the platform before the cut"
        cut["on"] = True
        t_cut = time.monotonic()
        spin(2.5)
    finally:
        executor.shutdown()
        node.destroy_node()
        feeder.destroy_node()

    cfg = node.scenario.control
    max_step = cfg.max_cable_acceleration * cfg.period
    u = np.array([c for _, c in commands])
    assert np.all(np.isfinite(u))
    steps = np.abs(np.diff(u, axis=0)).max(axis=1)
    assert steps.max() <= max_step + 1e-9, "a command jumped beyond the acceleration limit"
    after = [c for t, c in commands if t > t_cut + 1.0]
    assert len(after) >= 10
    assert all(not np.any(c) for c in after), "the command did not stay at zero"
