"""The event log of a run (``events.csv``); the atomic writers are :mod:`cdprfollow.files`.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterable
from pathlib import Path

from cdprfollow.control.monitoring import FaultEvent
from cdprfollow.files import (atomic_path, jsonable, write_bytes_atomic, write_json_atomic,
                              write_text_atomic)

__all__ = ["EVENT_COLUMNS", "atomic_path", "events_csv", "jsonable", "read_events_csv",
           "write_bytes_atomic", "write_json_atomic", "write_text_atomic"]

EVENT_COLUMNS = ("time_s", "source", "kind", "message")


def events_csv(events: Iterable[FaultEvent]) -> str:
    """The event log as CSV text (columns :data:`EVENT_COLUMNS`)."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(EVENT_COLUMNS)
    writer.writerows(e.as_row() for e in events)
    return buffer.getvalue()


def read_events_csv(path: str | Path) -> list[FaultEvent]:
    """Read an event log written by :func:`events_csv`."""
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    return [FaultEvent(float(r["time_s"]), r["source"], r["kind"], r["message"]) for r in rows]
