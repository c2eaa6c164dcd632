"""A ROS domain of one's own on this machine (for tests and side-by-side runs).

Processes on different ``ROS_DOMAIN_ID`` s do not discover each other. :func:`reserve_domain`
takes an id that no other process on this machine holds through it (an exclusive lock on a
file in the temporary directory, released when the context exits or the process dies), so
two test runs at the same time never talk to each other's nodes.
"""

from __future__ import annotations

import contextlib
import fcntl
import itertools
import os
import tempfile
from pathlib import Path
from typing import Iterator

_CALLS = itertools.count()

DOMAIN_RANGE = range(1, 102)
"""Ids tried: 1–101, the range whose DDS ports stay below the ephemeral ports on Linux
(0, the default, is left to the machine's other ROS users)."""


@contextlib.contextmanager
def reserve_domain(start: int | None = None) -> Iterator[int]:
    """Hold a free ROS domain id for the duration of the ``with`` block.

    Args:
        start: first id tried (default: one derived from the process id and moved on at
            each call, so concurrent processes seldom try the same ids first and successive
            reservations of a process do not reuse a domain where the discovery data of
            processes just stopped may linger).

    Yields:
        The domain id.

    Raises:
        RuntimeError: every id of :data:`DOMAIN_RANGE` is held.
    """
    ids = list(DOMAIN_RANGE)
    first = (os.getpid() + 17 * next(_CALLS) if start is None else start) % len(ids)
    folder = Path(tempfile.gettempdir())
    for domain in ids[first:] + ids[:first]:
        handle = open(folder / f"cdpr-follow-ros-domain-{domain}.lock", "a")  # noqa: SIM115
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        try:
            yield domain
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
            handle.close()
        return
    raise RuntimeError(f"no free ROS domain id in {DOMAIN_RANGE.start}–{DOMAIN_RANGE.stop - 1}")


def isolated_environment(domain: int, base: dict[str, str] | None = None) -> dict[str, str]:
    """An environment for a ROS process on ``domain``, discovering on this machine only."""
    env = dict(os.environ if base is None else base)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1")
    env.pop("ROS_LOCALHOST_ONLY", None)
    return env
