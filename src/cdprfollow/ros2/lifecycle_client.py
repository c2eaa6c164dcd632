"""Drive a managed node through its transitions (``lifecycle_msgs`` services).

``cdpr-follow ros2 lifecycle NODE configure`` does what ``ros2 lifecycle set`` does, for
installations without the ``ros2`` command line (the PyPI wheels).
"""

from __future__ import annotations

from typing import Any

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState

TRANSITIONS = {
    "configure": Transition.TRANSITION_CONFIGURE,
    "cleanup": Transition.TRANSITION_CLEANUP,
    "activate": Transition.TRANSITION_ACTIVATE,
    "deactivate": Transition.TRANSITION_DEACTIVATE,
    "shutdown": Transition.TRANSITION_ACTIVE_SHUTDOWN,
}
"""Transition names → ids (``shutdown`` from any primary state is resolved at call time)."""

_SHUTDOWN_FROM = {"unconfigured": Transition.TRANSITION_UNCONFIGURED_SHUTDOWN,
                  "inactive": Transition.TRANSITION_INACTIVE_SHUTDOWN,
                  "active": Transition.TRANSITION_ACTIVE_SHUTDOWN}


def _call(node: Any, client: Any, request: Any, timeout: float) -> Any:
    from rclpy.executors import SingleThreadedExecutor

    if not client.wait_for_service(timeout_sec=timeout):
        raise TimeoutError(f"service {client.srv_name} not available after {timeout:g} s")
    future = client.call_async(request)
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        executor.spin_until_future_complete(future, timeout_sec=timeout)
    finally:
        executor.remove_node(node)
        executor.shutdown()
    if not future.done():
        raise TimeoutError(f"service {client.srv_name} did not answer within {timeout:g} s")
    return future.result()


def get_state(node: Any, target: str, timeout: float = 10.0, retry: float = 2.0) -> str:
    """The primary state label (``unconfigured``, ``inactive``, ``active``, ...) of
    ``target`` (a node name, e.g. ``/cdpr_follow_controller``).

    The query is repeated every ``retry`` seconds until ``timeout``: a request sent while
    discovery is still matching the service (or matched a node that just stopped) may get
    no answer. Asking the state first makes the transitions that follow reliable.
    """
    import time

    client = node.create_client(GetState, f"{target}/get_state")
    end = time.monotonic() + timeout
    try:
        while True:
            left = end - time.monotonic()
            try:
                return _call(node, client, GetState.Request(),
                             max(0.1, min(retry, left))).current_state.label
            except TimeoutError:
                if time.monotonic() >= end:
                    raise TimeoutError(f"{target}/get_state: no answer within {timeout:g} s")\
                        from None
    finally:
        node.destroy_client(client)


_GOALS = {"configure": "inactive", "activate": "active", "deactivate": "inactive",
          "cleanup": "unconfigured", "shutdown": "finalized"}


def change_state(node: Any, target: str, transition: str, timeout: float = 10.0,
                 retry: float = 2.0) -> bool:
    """Ask ``target`` to take ``transition``; True when it succeeded.

    A request that gets no answer within ``retry`` seconds is checked against the node's
    state (it may have been carried out and only its answer lost) and sent again if the
    node has not moved, until ``timeout``.

    Args:
        node: a node of ours to call the service from.
        target: the managed node's fully qualified name.
        transition: a key of :data:`TRANSITIONS`.
        timeout: seconds to wait for the service and its answer.
        retry: seconds before a request without an answer is checked and sent again.
    """
    import time

    if transition not in TRANSITIONS:
        raise ValueError(f"transition: expected one of {', '.join(TRANSITIONS)}, "
                         f"got {transition!r}")
    end = time.monotonic() + timeout
    state = get_state(node, target, timeout)
    if state == _GOALS[transition]:
        return True
    tid = _SHUTDOWN_FROM.get(state, TRANSITIONS[transition]) if transition == "shutdown" \
        else TRANSITIONS[transition]
    client = node.create_client(ChangeState, f"{target}/change_state")
    try:
        while True:
            request = ChangeState.Request()
            request.transition.id = tid
            try:
                left = end - time.monotonic()
                return bool(_call(node, client, request, max(0.1, min(retry, left))).success)
            except TimeoutError:
                if time.monotonic() >= end:
                    raise TimeoutError(f"{target}/change_state: no answer within "
                                       f"{timeout:g} s") from None
                now = get_state(node, target, max(0.1, end - time.monotonic()))
                if now == _GOALS[transition]:
                    return True
                if now != state:  # it moved elsewhere (e.g. a failed configure)
                    return False
    finally:
        node.destroy_client(client)
