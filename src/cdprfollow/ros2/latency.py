"""Latency statistics of the controller node (no rclpy).

Three delays are measured on every distance reading (s):

* ``transport``: header stamp → arrival at the controller node (DDS);
* ``command``: header stamp → publication of the first command computed with it (transport,
  the wait for the next control tick, and the computation);
* ``compute``: start of a control tick → its publication;

and the ``period`` of the published commands. Each is summarised by its median, 95th
percentile and jitter (standard deviation).
"""

from __future__ import annotations

from typing import Any

import numpy as np


def summarise(samples: list[float]) -> dict[str, Any]:
    """count, median, p95, jitter (std), min, max of a list of delays, in ms."""
    a = np.asarray(samples, dtype=float) * 1e3
    a = a[np.isfinite(a)]
    if a.size == 0:
        return {"count": 0, "median_ms": float("nan"), "p95_ms": float("nan"),
                "jitter_ms": float("nan"), "min_ms": float("nan"), "max_ms": float("nan")}
    return {"count": int(a.size), "median_ms": float(np.median(a)),
            "p95_ms": float(np.percentile(a, 95)), "jitter_ms": float(np.std(a)),
            "min_ms": float(a.min()), "max_ms": float(a.max())}


class LatencyRecorder:
    """Collects the delays of :mod:`cdprfollow.ros2.latency` (bounded memory).

    Args:
        capacity: most samples kept per kind (the oldest are dropped).
    """

    KINDS = ("command", "transport", "compute", "period")

    def __init__(self, capacity: int = 200_000) -> None:
        self.capacity = capacity
        self.samples: dict[str, list[float]] = {k: [] for k in self.KINDS}
        self._pending: list[float] = []
        self._last_publish: float | None = None

    def _add(self, kind: str, value: float) -> None:
        s = self.samples[kind]
        s.append(value)
        if len(s) > self.capacity:
            del s[: len(s) - self.capacity]

    def reading(self, stamp: float, arrival: float) -> None:
        """A distance reading stamped ``stamp`` arrived at ``arrival`` (s)."""
        if stamp > 0.0:
            self._add("transport", arrival - stamp)
            self._pending.append(stamp)

    def published(self, tick_start: float, publish: float) -> None:
        """A command computed from ``tick_start`` was published at ``publish`` (s)."""
        self._add("compute", publish - tick_start)
        for stamp in self._pending:
            self._add("command", publish - stamp)
        self._pending.clear()
        if self._last_publish is not None:
            self._add("period", publish - self._last_publish)
        self._last_publish = publish

    def discard_pending(self) -> None:
        """Readings that no command used (the node was not active)."""
        self._pending.clear()

    def summary(self) -> dict[str, dict[str, Any]]:
        """:func:`summarise` of every kind."""
        return {k: summarise(v) for k, v in self.samples.items()}
