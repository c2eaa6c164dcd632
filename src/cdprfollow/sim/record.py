"""What the loop hands its recorder: one truth snapshot per control tick, and the log's columns.

The loop (:func:`cdprfollow.sim.world.simulate`) knows nothing of files or figures: at each
control tick it builds a :class:`TickRecord` — the truth (pose, tensions, beams), what the
controller received (:class:`~cdprfollow.control.controller.Measurements`) and what it
commanded (:class:`~cdprfollow.control.controller.ControlOutput`) — and passes it to a
:class:`Recorder`. The run log (:class:`cdprfollow.study.log.RunLog`) is one recorder; a list
that appends the records is another.

:data:`LOG_COLUMNS` is the one table of the log's column groups, in file order: the CSV
writer, :func:`cdprfollow.study.log.read_csv_log`, the replay (its inputs are the groups marked
``replayed``) and the MCAP writer all take their column names from it (:func:`group_columns`).
Units are SI; poses are position + unit quaternion (w, x, y, z).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

if TYPE_CHECKING:
    from cdprfollow.control.controller import ControlOutput, Measurements

POSE = ("x", "y", "z", "qw", "qx", "qy", "qz")
"""Suffixes of a pose's columns: position (m), then the unit quaternion w, x, y, z."""

MEASURED_TAGS = ("mp", "start", "target")
"""The camera's tags whose received poses are logged (``meas_<tag>_*``)."""

SENSORS = "sensors"
"""Suffix kind of a group with one column per distance sensor (``name_1 … name_n``)."""

CABLES = "cables"
"""Suffix kind of a group with one column per cable (``name_1 … name_m``)."""

PHASES = {"waiting": 0, "hold": 1, "path": 2, "arrived": 3, "fault": 4, "degraded": 5}
"""The ``phase`` column's code of each controller phase."""


@dataclass(frozen=True)
class TickRecord:
    """The truth and the controller's exchange at one control tick.

    Attributes:
        time: simulated time (s).
        pose: true ʷT_p (4×4).
        tensions: true cable tensions (N), (m,).
        commanded_lengths: integral of the command from the initial true lengths (m), (m,).
        true_distances: what each beam sees with no error (m), (n,), on the ticks where the
            sensors sampled; None on the others (a beam cast costs time).
        target_pose: true ʷT_t of the target tag, or None.
        measurements: what the controller received.
        output: what it commanded.
        diagnostics: the plant's own signals (:attr:`Plant.diagnostic_names
            <cdprfollow.sim.plants.base.Plant.diagnostic_names>`), () when it has none.
    """

    time: float
    pose: np.ndarray
    tensions: np.ndarray
    commanded_lengths: np.ndarray
    true_distances: np.ndarray | None
    target_pose: np.ndarray | None
    measurements: Measurements
    output: ControlOutput
    diagnostics: np.ndarray | tuple[()] = ()


class Recorder(Protocol):
    """Where the loop puts its ticks."""

    def record(self, tick: TickRecord) -> None:
        """Store one tick."""

    def flush(self) -> None:
        """Called once when the loop ends (normally or not)."""


@dataclass(frozen=True)
class ColumnGroup:
    """A group of the log's columns.

    Attributes:
        name: the group's name: its column is ``name``, or its columns ``name_<suffix>``.
        suffixes: ``()`` for a single column; :data:`SENSORS` / :data:`CABLES` for one column
            per sensor / cable (``_1``, ``_2`` …); else the suffixes themselves.
        unit: the unit of its values.
        doc: what it holds.
        replayed: a controller input that ``cdpr-follow replay`` feeds back
            (docs/replay.md).
    """

    name: str
    suffixes: tuple[str, ...] | str
    unit: str
    doc: str
    replayed: bool = False

    def columns(self, n_sensors: int, n_cables: int) -> list[str]:
        """The group's column names for ``n_sensors`` sensors and ``n_cables`` cables."""
        if self.suffixes == ():
            return [self.name]
        if self.suffixes == SENSORS:
            return [f"{self.name}_{i}" for i in range(1, n_sensors + 1)]
        if self.suffixes == CABLES:
            return [f"{self.name}_{i}" for i in range(1, n_cables + 1)]
        return [f"{self.name}_{k}" for k in self.suffixes]


LOG_COLUMNS: tuple[ColumnGroup, ...] = (
    ColumnGroup("t", (), "s", "time", replayed=True),
    ColumnGroup("phase", (), "", "controller phase (code of :data:`PHASES`)"),
    ColumnGroup("true", POSE, "m, 1", "true platform pose ʷT_p"),
    ColumnGroup("cam", POSE, "m, 1", "the camera's estimate of ʷT_p (NaN before the first frame)"),
    ColumnGroup("s", SENSORS, "m", "distance readings as the controller holds them",
                replayed=True),
    ColumnGroup("strue", SENSORS, "m", "what each beam sees with no error (sensor ticks)"),
    ColumnGroup("dist_err", (), "m", "mean of strue_i minus s* (sensor ticks)"),
    ColumnGroup("tilt", (), "rad", "angle between z_p and the true surface normal under it"),
    ColumnGroup("e1", SENSORS, "m", "main task error s − s*"),
    ColumnGroup("e2", ("1", "2", "3", "4", "5", "6"), "m, rad", "secondary task error"),
    ColumnGroup("wp", ("x", "y", "z"), "m", "current waypoint"),
    ColumnGroup("u", CABLES, "m/s", "commanded cable velocities"),
    ColumnGroup("lcmd", CABLES, "m", "commanded lengths (integral of the command)"),
    ColumnGroup("l", CABLES, "m", "true geometric cable lengths"),
    ColumnGroup("tension", CABLES, "N", "true tensions"),
    ColumnGroup("incompat", (), "m/s", "norm of the command outside the range of the true A"),
    ColumnGroup("saturation", (), "", "uniform scale applied by the velocity saturation"),
    ColumnGroup("gt", ("x", "y", "z"), "m", "true platform position in the true F_t (Fig. 8)"),
    ColumnGroup("vis", ("x", "y", "z", "tux", "tuy", "tuz"), "m, rad",
                "camera's platform position in its F_t, θu to the desired pose (Fig. 7)"),
    *(ColumnGroup(f"meas_{tag}", POSE, "m, 1", f"the {tag} tag's pose ʷT̂_tag received",
                  replayed=True) for tag in MEASURED_TAGS),
    ColumnGroup("meas_tension", CABLES, "N", "measured tensions received", replayed=True),
    ColumnGroup("meas_winch", CABLES, "m", "winch encoder lengths received", replayed=True),
    ColumnGroup("stamp_s", SENSORS, "s", "when each distance received was measured",
                replayed=True),
    *(ColumnGroup(f"stamp_{tag}", (), "s", f"when the {tag} tag pose was measured",
                  replayed=True) for tag in MEASURED_TAGS),
    ColumnGroup("cam_age", (), "s", "age of the platform-tag estimate used"),
    ColumnGroup("sensors_used", (), "", "bit i−1 set for sensor i used by the law"),
    ColumnGroup("events", (), "", "number of fault events of the tick (events.csv)"),
)
"""The log's column groups, in file order (the plant's own columns follow them)."""

GROUPS: dict[str, ColumnGroup] = {g.name: g for g in LOG_COLUMNS}
""":data:`LOG_COLUMNS` by name."""


def log_columns(n_sensors: int, n_cables: int, extra: tuple[str, ...] | list[str] = ()
                ) -> list[str]:
    """Every column name of a log, in file order, then the plant's ``extra`` columns."""
    return [c for g in LOG_COLUMNS for c in g.columns(n_sensors, n_cables)] + list(extra)


def group_columns(name: str, n_sensors: int, n_cables: int) -> list[str]:
    """The column names of the group ``name`` of :data:`LOG_COLUMNS`."""
    return GROUPS[name].columns(n_sensors, n_cables)


def group(columns: Mapping[str, np.ndarray], name: str, n_sensors: int,
          n_cables: int) -> np.ndarray:
    """The group ``name`` of a mapping of columns as one (ticks, width) array (a single
    column: (ticks,))."""
    names = group_columns(name, n_sensors, n_cables)
    if GROUPS[name].suffixes == ():
        return np.asarray(columns[names[0]], dtype=float)
    return np.column_stack([np.asarray(columns[c], dtype=float) for c in names])


def counts(columns: Mapping[str, np.ndarray] | list[str]) -> tuple[int, int]:
    """(sensors, cables) of a log, from its ``s_i`` and ``u_i`` columns."""
    names = set(columns)
    n = 0
    while f"s_{n + 1}" in names:
        n += 1
    m = 0
    while f"u_{m + 1}" in names:
        m += 1
    return n, m
