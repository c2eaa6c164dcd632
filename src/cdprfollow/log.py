"""The run log: every signal of every control tick, written incrementally to CSV.

One row per control tick. Columns (SI units; poses as position + unit quaternion w, x, y, z):

* ``t`` (s), ``phase`` (0 waiting, 1 hold above the start, 2 on the path, 3 path ended);
* ``true_*``: true platform pose ʷT_p; ``cam_*``: the camera's estimate of it (NaN before
  the first frame);
* ``s_i``: distance readings as the controller holds them (m); ``strue_i``: what each beam
  sees with no error (m); ``dist_err``: mean of ``strue_i`` minus s* (m); ``tilt``: angle
  between z_p and the true surface normal under the platform (rad);
* ``e1_i`` (m), ``e2_j`` (m, rad): task errors; ``wp_*``: current waypoint (m);
* ``u_i``: commanded cable velocities (m/s); ``lcmd_i``: commanded lengths (integral of the
  command from the initial true lengths, m); ``l_i``: true geometric lengths (m);
  ``tension_i``: true tensions (N); ``incompat``: norm of the command outside the range of
  the true A (m/s); ``saturation``: uniform scale applied by the velocity saturation;
* ``gt_*``: true platform position in the true target frame F_t (m) — the paper's C-Track
  ground truth (Fig. 8); ``vis_*``: the camera's platform position in the camera's target
  frame (m) and θu of the platform relative to the desired pose (rad) — the paper's Fig. 7.

The file is flushed every ``flush_every`` rows, so an interrupted run keeps what it had.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cdprfollow import spatial
from cdprfollow.trajectory import target_pose_from_tag

if TYPE_CHECKING:
    from cdprfollow.controller import ControlOutput, Measurements
    from cdprfollow.simulation import World

PHASES = {"waiting": 0, "hold": 1, "path": 2, "arrived": 3}

_POSE = ["x", "y", "z", "qw", "qx", "qy", "qz"]


def _pose_row(pose: np.ndarray | None) -> list[float]:
    if pose is None:
        return [np.nan] * 7
    return [*pose[:3, 3], *spatial.quaternion_from_rotation(pose[:3, :3])]


class RunLog:
    """Per-tick record of a run, in memory and optionally on disk.

    Args:
        n_sensors: number of distance sensors.
        n_cables: number of cables.
        path: CSV file to write incrementally (None: memory only).
        desired_distance: s* (m), for ``dist_err``.
        flush_every: rows between two writes to disk.
    """

    def __init__(self, n_sensors: int, n_cables: int, path: str | Path | None = None,
                 desired_distance: float = 0.2, flush_every: int = 50) -> None:
        self.n_sensors = n_sensors
        self.n_cables = n_cables
        self.desired_distance = desired_distance
        s = range(1, n_sensors + 1)
        c = range(1, n_cables + 1)
        self.columns: list[str] = (
            ["t", "phase"]
            + [f"true_{k}" for k in _POSE] + [f"cam_{k}" for k in _POSE]
            + [f"s_{i}" for i in s] + [f"strue_{i}" for i in s] + ["dist_err", "tilt"]
            + [f"e1_{i}" for i in s] + [f"e2_{j}" for j in range(1, 7)]
            + ["wp_x", "wp_y", "wp_z"]
            + [f"u_{i}" for i in c] + [f"lcmd_{i}" for i in c] + [f"l_{i}" for i in c]
            + [f"tension_{i}" for i in c] + ["incompat", "saturation"]
            + ["gt_x", "gt_y", "gt_z"]
            + ["vis_x", "vis_y", "vis_z", "vis_tux", "vis_tuy", "vis_tuz"]
        )
        self.index = {name: i for i, name in enumerate(self.columns)}
        self._rows: list[np.ndarray] = []
        self._written = 0
        self._flush_every = flush_every
        self._file = None
        self._writer: Any = None
        self._target_estimate: np.ndarray | None = None
        self._target_estimate_inv = np.eye(4)
        self._desired_rotation = np.eye(3)
        self._target_true: np.ndarray | None = None
        self._target_true_inv = np.eye(4)
        if path is not None:
            self._file = open(path, "w", newline="", encoding="utf-8")  # noqa: SIM115
            self._writer = csv.writer(self._file)
            self._writer.writerow(self.columns)

    # -- recording ----------------------------------------------------------------------------

    def record(self, t: float, world: World, meas: Measurements, out: ControlOutput,
               commanded_lengths: np.ndarray) -> None:
        """Append one tick."""
        plant = world.plant
        pose = plant.pose
        true_d = world.sensors.true_distances(pose, world.surface)
        dist_err = float(np.mean(true_d) - self.desired_distance)
        tilt = _tilt(pose, world.surface)
        target_true = world.tag_poses.get("target")
        estimate = meas.tags.get("target")
        if estimate is not None and estimate is not self._target_estimate:
            # cache what depends only on the (held) target estimate
            self._target_estimate = estimate
            self._target_estimate_inv = spatial.se3_inv(estimate)
            self._desired_rotation = target_pose_from_tag(estimate, self.desired_distance)[:3, :3]
        gt = [np.nan] * 3
        if target_true is not None:
            if target_true is not self._target_true:
                self._target_true = target_true
                self._target_true_inv = spatial.se3_inv(target_true)
            gt = self._target_true_inv[:3, :3] @ pose[:3, 3] + self._target_true_inv[:3, 3]
        vis = [np.nan] * 6
        if self._target_estimate is not None and out.platform_pose is not None:
            t_inv = self._target_estimate_inv
            p_t = t_inv[:3, :3] @ out.platform_pose[:3, 3] + t_inv[:3, 3]
            tu = spatial.so3_log(self._desired_rotation.T @ out.platform_pose[:3, :3])
            vis = [*p_t, *tu]
        wp = out.waypoint.position if out.waypoint is not None else np.full(3, np.nan)
        row = np.concatenate([
            [t, PHASES[out.phase]], _pose_row(pose), _pose_row(out.platform_pose),
            meas.distances, true_d, [dist_err, tilt], out.e1, out.e2, wp,
            out.cable_velocity, commanded_lengths, plant.cable_lengths, plant.tensions,
            [plant.incompatibility, out.saturation], gt, vis,
        ])
        self._rows.append(row)
        if self._writer is not None and len(self._rows) - self._written >= self._flush_every:
            self.flush()

    def flush(self) -> None:
        """Write the rows not yet on disk."""
        if self._writer is None:
            return
        for row in self._rows[self._written:]:
            self._writer.writerow([f"{v:.9g}" for v in row])
        self._written = len(self._rows)
        assert self._file is not None
        self._file.flush()

    def close(self) -> None:
        """Flush and close the file."""
        self.flush()
        if self._file is not None:
            self._file.close()
            self._file = None
            self._writer = None

    # -- reading ------------------------------------------------------------------------------

    def array(self) -> np.ndarray:
        """All rows as a (ticks, columns) array."""
        return np.vstack(self._rows) if self._rows else np.empty((0, len(self.columns)))

    def __getitem__(self, name: str) -> np.ndarray:
        """One column (or a group: ``"s"`` gives s_1..s_n as (ticks, n))."""
        data = self.array()
        if name in self.index:
            return data[:, self.index[name]]
        group = [c for c in self.columns if c.rsplit("_", 1)[0] == name
                 and c.rsplit("_", 1)[-1].isdigit()]
        if not group:
            raise KeyError(f"no column or column group named {name!r}")
        return data[:, [self.index[c] for c in group]]

    def __len__(self) -> int:
        return len(self._rows)


def _tilt(pose: np.ndarray, surface: Any) -> float:
    """Angle (rad) between z_p and minus the true surface normal below the platform."""
    z_p = pose[:3, 2]
    d = surface.ray_cast(pose[:3, 3][None, :], z_p[None, :])[0]
    if not np.isfinite(d):
        return float("nan")
    n = surface.normal((pose[:3, 3] + d * z_p)[None, :])[0]
    return spatial.angle_between(z_p, -n)


def read_csv_log(path: str | Path) -> dict[str, np.ndarray]:
    """Read a run's ``log.csv`` back as a dict of columns."""
    data = np.genfromtxt(path, delimiter=",", names=True)
    return {name: np.asarray(data[name]) for name in data.dtype.names}
