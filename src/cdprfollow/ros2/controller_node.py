"""The controller node: a managed (lifecycle) node around :class:`ControllerCore`.

* *unconfigured* → **configure**: reads and validates the parameters
  (:mod:`cdprfollow.ros2.params`); a bad one fails the transition with one line naming it;
  else creates the subscriptions and publishers;
* *inactive* → **activate**: starts the controller's clock (t = 0) and the control timer;
* **deactivate** / **shutdown**: ramps the cable velocities to zero within the acceleration
  limit and publishes zero, then waits (at most :data:`ACK_TIMEOUT`) until every subscriber
  of the command topic has acknowledged it, so that a process exiting on SIGTERM does not
  drop the last command.

Nothing is published on the command topic outside the *active* state, except that ramp.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.duration import Duration
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import JointState, Range
from std_msgs.msg import Float64MultiArray, String

from cdprfollow.ros2 import messages
from cdprfollow.ros2.controller_core import ControllerCore
from cdprfollow.ros2.params import (CONTROLLER_PARAMETERS, TAG_NAMES, ParameterError,
                                    controller_defaults, validate_controller)

NODE_NAME = "cdpr_follow_controller"

ACK_TIMEOUT = 2.0
"""How long a stop waits for the subscribers to acknowledge the ramp to zero (s)."""


class ControllerNode(LifecycleNode):
    """The surface-following controller behind ROS 2 topics.

    Args:
        scenario: the scenario giving the nominal robot, sensor layout and gains.
        node_name: the node's name.
        **kwargs: passed to :class:`rclpy.lifecycle.LifecycleNode` (e.g. ``context``,
            ``parameter_overrides``, ``cli_args``).
    """

    def __init__(self, scenario: Any, node_name: str = NODE_NAME, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.scenario = scenario
        self.core: ControllerCore | None = None
        self.failure: str | None = None
        self._subs: list[Any] = []
        self._command_pub: Any = None
        self._status_pub: Any = None
        self._timer: Any = None
        docs = {p.name: p for p in CONTROLLER_PARAMETERS}
        for name, value in controller_defaults(scenario).items():
            spec = docs[name]
            self.declare_parameter(name, value, ParameterDescriptor(
                description=f"{spec.doc} [{spec.unit}]", dynamic_typing=True))

    # -- helpers -----------------------------------------------------------------------------

    def now(self) -> float:
        """The node clock (s): system time, or /clock with use_sim_time."""
        return self.get_clock().now().nanoseconds * 1e-9

    def _log_events(self, events: list[str]) -> None:
        log = self.get_logger()
        for e in events:  # one call site per severity (rclpy's logger requires it)
            if e.startswith("watchdog: inputs fresh") or e.endswith("holding"):
                log.info(e)
            else:
                log.warning(e)

    def _publish_command(self, values: Any) -> None:
        self._command_pub.publish(messages.command_message(values))

    # -- transitions ---------------------------------------------------------------------------

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        values = {p.name: self.get_parameter(p.name).value for p in CONTROLLER_PARAMETERS}
        try:
            params = validate_controller(values, len(self.scenario.sensors.positions))
            self.core = ControllerCore(self.scenario, params)
        except ParameterError as exc:
            self.failure = f"configure failed: parameter {exc}"
            self.get_logger().error(self.failure)
            return TransitionCallbackReturn.FAILURE
        self.failure = None
        t = params.topics
        q = messages.SENSOR_QOS
        for i, topic in enumerate(t.distance_topics):
            self._subs.append(self.create_subscription(
                Range, topic, lambda msg, i=i: self._on_range(i, msg), q))
        tag_cls = messages.tag_message_class(t.tag_message_type)
        for name in TAG_NAMES:
            self._subs.append(self.create_subscription(
                tag_cls, t.tag_topics[name], lambda msg, n=name: self._on_tag(n, msg), q))
        if t.joint_states_topic:
            self._subs.append(self.create_subscription(JointState, t.joint_states_topic,
                                                       self._on_joint_state, q))
        self._command_pub = self.create_publisher(Float64MultiArray, t.command_topic,
                                                  messages.RELIABLE_QOS)
        self._status_pub = self.create_publisher(String, params.status_topic,
                                                 messages.RELIABLE_QOS)
        self.get_logger().info(
            f"configured: {len(t.distance_topics)} distance topics, tags "
            f"{', '.join(t.tag_topics[n] for n in TAG_NAMES)} ({t.tag_message_type}), "
            f"joint states {t.joint_states_topic or 'none'}, command "
            f"{self._command_pub.topic_name} at {params.control_rate:g} Hz")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        assert self.core is not None
        self.core.activate(self.now())
        self._timer = self.create_timer(1.0 / self.core.params.control_rate, self._tick)
        self.get_logger().info("activated: control runs (t = 0 now; the path starts at "
                               f"t = {self.core.controller.config.path_start_time:g} s)")
        return super().on_activate(state)

    def _stop(self, why: str) -> None:
        if self.core is None:
            return
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = None
        was_active = self.core.active
        ramp = self.core.deactivate()
        if not was_active:
            return
        period = 1.0 / self.core.params.control_rate
        self.get_logger().warning(f"{why}: ramping the cable velocities to zero in "
                                  f"{len(ramp)} step(s) of {period:g} s")
        for k, cmd in enumerate(ramp):
            if k:
                time.sleep(period)
            self._publish_command(cmd)
        # publish() only queues the message: wait until every subscriber has acknowledged
        # the ramp (reliable QoS) before going on, so that a process that exits right after
        # (SIGTERM) does not take the zero command down with it
        if not self._command_pub.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT)):
            self.get_logger().warning(f"{why}: the zero command was not acknowledged by every "
                                      f"subscriber within {ACK_TIMEOUT:g} s")
        self.get_logger().info(f"{why}: cable velocities at zero")
        self._write_latency_report()

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop("deactivated")
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._teardown()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._stop("shutdown")  # ramps only if it was active
        self._teardown()
        return TransitionCallbackReturn.SUCCESS

    def stop_for_exit(self) -> None:
        """Ramp to zero before the process exits (signal, end of the executor)."""
        if self.core is not None and self.core.active:
            self._stop("shutdown")

    def _teardown(self) -> None:
        for s in self._subs:
            self.destroy_subscription(s)
        self._subs.clear()
        for pub in (self._command_pub, self._status_pub):
            if pub is not None:
                self.destroy_publisher(pub)
        self._command_pub = self._status_pub = None
        self.core = None

    # -- callbacks -------------------------------------------------------------------------------

    def _on_range(self, index: int, msg: Range) -> None:
        if self.core is None:
            return
        self._log_events(self.core.on_range(index, msg.range, msg.min_range, msg.max_range,
                                            messages.stamp_seconds(msg.header.stamp),
                                            self.now()))

    def _on_tag(self, name: str, msg: Any) -> None:
        if self.core is None:
            return
        self._log_events(self.core.on_tag(name, messages.pose_of(msg), msg.header.frame_id,
                                          messages.stamp_seconds(msg.header.stamp),
                                          self.now()))

    def _on_joint_state(self, msg: JointState) -> None:
        if self.core is None:
            return
        self._log_events(self.core.on_joint_state(msg.name, msg.position, msg.effort,
                                                  messages.stamp_seconds(msg.header.stamp),
                                                  self.now()))

    def _tick(self) -> None:
        core = self.core
        if core is None or not core.active:
            return
        start = self.now()
        command, status, events = core.tick(start)
        self._publish_command(command)
        core.latency.published(start, self.now())
        self._status_pub.publish(messages.status_message(status))
        self._log_events(events)

    def _write_latency_report(self) -> None:
        if self.core is None or not self.core.params.latency_report:
            return
        path = Path(self.core.params.latency_report)
        summary = self.core.latency.summary()
        path.write_text(json.dumps(summary, indent=2) + "\n")
        c = summary["command"]
        self.get_logger().info(f"latency (sensor stamp → command): median {c['median_ms']:.1f} "
                               f"ms, p95 {c['p95_ms']:.1f} ms, jitter {c['jitter_ms']:.1f} ms "
                               f"over {c['count']} readings; written to {path}")
