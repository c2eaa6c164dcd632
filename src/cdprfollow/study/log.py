"""The run log: every signal of every control tick, written incrementally to CSV.

:class:`RunLog` is a :class:`~cdprfollow.sim.record.Recorder` of the loop: it turns each
:class:`~cdprfollow.sim.record.TickRecord` into one row. Its columns are the groups of
:data:`cdprfollow.sim.record.LOG_COLUMNS` (the one table of them), then the plant's own.

One row per control tick. Columns (SI units; poses as position + unit quaternion w, x, y, z):

* ``t`` (s), ``phase`` (0 waiting, 1 hold above the start, 2 on the path, 3 path ended, 4 fault:
  command braked to zero — stale camera, fewer than two distance sensors, a refused path or a
  numerical failure of the law; 5 degraded: path paused on a lost sensor or a slack cable;
  see ``events.csv`` and docs/faults.md);
* ``true_*``: true platform pose ʷT_p; ``cam_*``: the camera's estimate of it (NaN before
  the first frame);
* ``s_i``: distance readings as the controller holds them (m); ``strue_i``: what each beam
  sees with no error (m) and ``dist_err``: mean of ``strue_i`` minus s* (m) — recorded on
  the ticks where the sensors sample (NaN on the others); ``tilt``: angle between z_p and
  the true surface normal under the platform (rad);
* ``e1_i`` (m), ``e2_j`` (m, rad): task errors; ``wp_*``: current waypoint (m);
* ``u_i``: commanded cable velocities (m/s); ``lcmd_i``: commanded lengths (integral of the
  command from the initial true lengths, m); ``l_i``: true geometric lengths (m);
  ``tension_i``: true tensions (N); ``incompat``: norm of the command outside the range of
  the true A (m/s, on the sensor ticks); ``saturation``: uniform scale applied by the
  velocity saturation;
* ``gt_*``: true platform position in the true target frame F_t (m) — the paper's C-Track
  ground truth (Fig. 8); ``vis_*``: the camera's platform position in the camera's target
  frame (m) and θu of the platform relative to the desired pose (rad) — the paper's Fig. 7;
* ``meas_mp_*``, ``meas_start_*``, ``meas_target_*``: the tag poses ʷT̂_tag the controller
  received at this tick (NaN when the tag was not in its input), ``meas_tension_i``: the
  measured tensions it received (N, NaN without tension sensing), ``meas_winch_i``: the winch
  encoder lengths it received (m), ``stamp_s_i``: when each distance it received was
  measured (s, −inf before the first sample; NaN: no stamp given), ``stamp_mp``,
  ``stamp_start``, ``stamp_target``: when each tag pose was measured (s; NaN: no stamp or
  tag) — with ``t`` and ``s_i``, every input of the tick, so that ``cdpr-follow replay`` can
  feed them through a controller again (docs/replay.md);
* ``cam_age``: age of the platform-tag estimate the controller used (s; inf before the first);
  ``sensors_used``: the distance sensors the law used, bit i−1 for sensor i (7: all three;
  the bits of the sensors a fault excluded are clear); ``events``: number of fault events of
  the tick (their text is in ``events.csv``, docs/faults.md);
* then the plant's own signals, if it has any (``extra_columns``, from
  :attr:`Plant.diagnostic_names <cdprfollow.sim.plants.base.Plant.diagnostic_names>`; the MuJoCo
  plant logs the platform's speed and its swing away from the quasi-static pose).

The file is flushed every ``flush_every`` rows, so an interrupted run keeps what it had.
"""

from __future__ import annotations

import csv
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.spatial.transform import Rotation

from cdprfollow.errors import CdprFollowError, OutputError
from cdprfollow.model import spatial
from cdprfollow.sim.record import MEASURED_TAGS, PHASES, TickRecord, counts, log_columns
from cdprfollow.study.signals import deferred

if TYPE_CHECKING:
    from cdprfollow.model.cdpr import Cdpr
    from cdprfollow.sim.surfaces import Surface
    from cdprfollow.sim.world import World

__all__ = ["MEASURED_TAGS", "PHASES", "RunLog", "read_csv_log"]

_FLIP_COLUMNS = np.array([1.0, -1.0, -1.0])
_NAN3, _NAN9 = np.full(3, np.nan), np.full(9, np.nan)  # copied into each row, never written
_NAN3.setflags(write=False)
_NAN9.setflags(write=False)


class RunLog:
    """Per-tick record of a run, in memory and optionally on disk.

    Recording a tick stores raw numbers only; the derived columns (quaternions, θu) are
    computed in batches when rows are flushed or read, which keeps the per-tick cost low.

    Args:
        n_sensors: number of distance sensors.
        n_cables: number of cables.
        path: CSV file to write incrementally (None: memory only).
        desired_distance: s* (m), for ``dist_err``.
        flush_every: rows between two writes to disk.
        extra_columns: the plant's own columns (:attr:`Plant.diagnostic_names
            <cdprfollow.sim.plants.base.Plant.diagnostic_names>`).
        robot: the true robot (for ``l_i`` and ``incompat``).
        surface: the true surface (for ``tilt``).
    """

    def __init__(self, n_sensors: int, n_cables: int, path: str | Path | None = None,
                 desired_distance: float = 0.2, flush_every: int = 60,
                 extra_columns: tuple[str, ...] | list[str] = (), *,
                 robot: Cdpr, surface: Surface) -> None:
        self.n_sensors = n_sensors
        self.n_cables = n_cables
        self.desired_distance = desired_distance
        self.columns: list[str] = log_columns(n_sensors, n_cables, extra_columns)
        self._n_extra = len(extra_columns)
        self.write_time = 0.0
        """Seconds spent formatting and writing rows to disk (the CSV's cost)."""
        self.index = {name: i for i, name in enumerate(self.columns)}
        self._raw: list[np.ndarray] = []
        self._blocks: list[np.ndarray] = []
        self._derived = 0
        self._written = 0
        self._flush_every = flush_every
        self._file = None
        self._writer: Any = None
        self._target_estimate: np.ndarray | None = None
        self._target_estimate_inv = np.eye(4)
        self._desired_rotation = np.eye(3)
        self._target_true: np.ndarray | None = None
        self._target_true_inv = np.eye(4)
        self._nan_pose = np.full(12, np.nan)
        self._nan_cables = np.full(n_cables, np.nan)
        self._nan_sensors = np.full(n_sensors, np.nan)
        self._surface: Any = surface
        self._robot: Any = robot
        self.path = Path(path) if path is not None else None
        if path is not None:
            try:
                self._file = open(path, "w", newline="", encoding="utf-8")  # noqa: SIM115
                self._writer = csv.writer(self._file)
                self._writer.writerow(self.columns)
            except OSError as exc:
                self._fail(exc)

    # -- recording ----------------------------------------------------------------------------

    @classmethod
    def for_world(cls, world: World, path: str | Path | None = None, *,
                  desired_distance: float = 0.2, flush_every: int = 60) -> RunLog:
        """The log of a run in ``world``: its sensors, cables, plant columns, true robot and
        the surface its beams hit."""
        plant = world.plant
        return cls(world.sensors.positions.shape[0], plant.robot.n_cables, path=path,
                   desired_distance=desired_distance, flush_every=flush_every,
                   extra_columns=plant.diagnostic_names, robot=plant.robot,
                   surface=world.beam_surface)

    # -- recording ----------------------------------------------------------------------------

    def record(self, tick: TickRecord) -> None:
        """Append one tick (the :class:`~cdprfollow.sim.record.Recorder` protocol).

        The beam ground truth (``strue_*``, ``dist_err``, ``incompat``) is NaN on the ticks
        where the sensors did not sample (``tick.true_distances`` is None).
        """
        t, meas, out = tick.time, tick.measurements, tick.output
        commanded_lengths, true_distances = tick.commanded_lengths, tick.true_distances
        pose = tick.pose
        if true_distances is not None:
            true_d = np.asarray(true_distances, dtype=float)
            # np.mean's sum and division, without its wrapper (the same bits)
            dist_err = float(np.add.reduce(true_d) / true_d.shape[0] - self.desired_distance)
            incompat = 0.0  # filled in by _derive, batched
        else:
            true_d = self._nan_sensors
            dist_err = incompat = float("nan")
        target_true = tick.target_pose
        estimate = meas.tags.get("target")
        if estimate is not None and estimate is not self._target_estimate:
            # cache what depends only on the (held) target estimate
            self._target_estimate = estimate
            self._target_estimate_inv = spatial.se3_inv(estimate)
            # ʷR_p* of target_pose_from_tag: z_p = −z_tag, x_p = x_tag
            self._desired_rotation = estimate[:3, :3] * _FLIP_COLUMNS
        gt = _NAN3
        if target_true is not None:
            if target_true is not self._target_true:
                self._target_true = target_true
                self._target_true_inv = spatial.se3_inv(target_true)
            gt = self._target_true_inv[:3, :3] @ pose[:3, 3] + self._target_true_inv[:3, 3]
        cam = self._nan_pose
        vis_p = _NAN3
        rel = _NAN9
        est = out.platform_pose
        if est is not None:
            cam = np.concatenate([est[:3, :3].ravel(), est[:3, 3]])
            if self._target_estimate is not None:
                t_inv = self._target_estimate_inv
                vis_p = t_inv[:3, :3] @ est[:3, 3] + t_inv[:3, 3]
                rel = (self._desired_rotation.T @ est[:3, :3]).ravel()
        wp = out.waypoint.position if out.waypoint is not None else _NAN3
        received = []
        tag_stamps = getattr(meas, "tag_stamps", None) or {}
        stamps = []
        for name in MEASURED_TAGS:
            tag = meas.tags.get(name)
            received.append(self._nan_pose if tag is None else
                            np.concatenate([tag[:3, :3].ravel(), tag[:3, 3]]))
            stamps.append(float(tag_stamps.get(name, np.nan)) if tag is not None else np.nan)
        distance_stamps = getattr(meas, "distance_stamps", None)
        parts = [
            [t, PHASES[out.phase]], pose[:3, :3].ravel(), pose[:3, 3], cam,
            meas.distances, true_d, [dist_err, np.nan], out.e1, out.e2, wp,
            out.cable_velocity, commanded_lengths, self._nan_cables, tick.tensions,
            [incompat, out.saturation], gt, vis_p, rel, *received,
            self._nan_cables if meas.tensions is None else meas.tensions,
            self._nan_cables if meas.cable_lengths is None else meas.cable_lengths,
            self._nan_sensors if distance_stamps is None else distance_stamps, stamps,
            [out.camera_age, _sensor_mask(out.sensors_in_use), len(out.events)],
        ]
        if self._n_extra:
            parts.append(tick.diagnostics)
        self._raw.append(np.concatenate(parts))
        if self._writer is not None and len(self._raw) - self._written >= self._flush_every:
            self.flush()

    def _derive(self) -> None:
        """Turn the raw rows not yet derived into log rows (batched rotations)."""
        if self._derived == len(self._raw):
            return
        raw = np.vstack(self._raw[self._derived:])
        n, m = self.n_sensors, self.n_cables
        i = 2
        true_r, true_p = raw[:, i:i + 9], raw[:, i + 9:i + 12]
        i += 12
        cam_r, cam_p = raw[:, i:i + 9], raw[:, i + 9:i + 12]
        i += 12
        middle = raw[:, i:i + 3 * n + 2 + 6 + 3 + 4 * m + 2 + 3 + 3]
        i += middle.shape[1]
        rel = raw[:, i:i + 9]
        vis_tu = _rotvec(rel)
        # batched ground truth: tilt against the true surface, true cable lengths
        rot = true_r.reshape(-1, 3, 3)
        tilt_col = 2 * n + 1  # `middle` is s (n), strue (n), dist_err, tilt, ...
        middle[:, tilt_col] = _tilts(rot, true_p, self._surface)
        l_col = 3 * n + 2 + 6 + 3 + 2 * m
        middle[:, l_col:l_col + m] = _lengths(rot, true_p, self._robot)
        inc_col = l_col + 2 * m
        sampled = np.isfinite(middle[:, inc_col])
        if sampled.any():
            u_col = 3 * n + 2 + 6 + 3
            middle[sampled, inc_col] = _incompatibility(
                rot[sampled], true_p[sampled], middle[sampled, u_col:u_col + m], self._robot)
        i += 9
        received = []
        for _ in MEASURED_TAGS:
            tag_r, tag_p = raw[:, i:i + 9], raw[:, i + 9:i + 12]
            received += [tag_p, _quaternions(tag_r)]
            i += 12
        block = np.hstack([raw[:, :2], true_p, _quaternions(true_r), cam_p, _quaternions(cam_r),
                           middle, vis_tu, *received, raw[:, i:]])
        if block.shape[1] != len(self.columns):
            raise CdprFollowError(f"run log: a row has {block.shape[1]} values for "
                                  f"{len(self.columns)} columns (LOG_COLUMNS and "
                                  f"RunLog.record disagree)")
        self._blocks.append(block)
        self._derived = len(self._raw)

    def flush(self) -> None:
        """Write the rows not yet on disk."""
        self._derive()
        if self._writer is None or not self._blocks:
            return
        data = np.vstack(self._blocks) if len(self._blocks) > 1 else self._blocks[0]
        self._blocks = [data]
        assert self._file is not None
        start = time.perf_counter()
        text = "".join(",".join(map(repr, row)) + "\n" for row in data[self._written:].tolist())
        # A signal that interrupted the run (RunInterrupted) between the write and the count
        # would make the last flush write these rows a second time: it waits until both are
        # done.
        with deferred():
            try:
                end = self._file.tell()
                self._file.write(text)
                self._file.flush()
            except OSError as exc:  # a full disk: cut back to the last whole row, then say so
                self._fail(exc, end)
            self._written = data.shape[0]
        self.write_time += time.perf_counter() - start

    def _fail(self, exc: OSError, keep: int | None = None) -> None:
        """Stop writing after an OSError: truncate to ``keep`` bytes (the whole rows written
        before), close the file and raise :class:`OutputError` naming it."""
        f, self._file, self._writer = self._file, None, None
        if f is not None:
            try:
                if keep is not None:
                    f.seek(keep)
                    f.truncate()
                f.close()
            except OSError:
                pass  # the reader leaves a cut last row out (read_csv_log)
        raise OutputError(f"{self.path}: cannot write the log "
                          f"({exc.strerror or exc}); the run stopped after "
                          f"{self._written} whole rows") from None

    def close(self) -> None:
        """Flush and close the file.

        Raises:
            OutputError: the file cannot be written (a full disk: ``ENOSPC``); it keeps only
                whole rows.
        """
        if self._raw and self._file is not None:
            self.flush()
        if self._file is not None:
            f, self._file, self._writer = self._file, None, None
            try:
                f.close()
            except OSError as exc:
                self._file = f
                self._fail(exc)

    # -- reading ------------------------------------------------------------------------------

    def array(self) -> np.ndarray:
        """All rows as a (ticks, columns) array."""
        self._derive()
        if not self._blocks:
            return np.empty((0, len(self.columns)))
        if len(self._blocks) > 1:
            self._blocks = [np.vstack(self._blocks)]
        return self._blocks[0]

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
        return len(self._raw)

    def as_columns(self) -> dict[str, np.ndarray]:
        """Every column by name (views of :meth:`array`), as :func:`read_csv_log` gives them."""
        data = self.array()
        return {name: data[:, i] for i, name in enumerate(self.columns)}


def _sensor_mask(mask: np.ndarray | None) -> float:
    """Bit i set for sensor i + 1 in use (NaN when the controller did not say)."""
    if mask is None:
        return float("nan")
    return float(np.left_shift(1, np.flatnonzero(mask)).sum())


def _quaternions(flat_rotations: np.ndarray) -> np.ndarray:
    """(k, 9) row-major rotations → (k, 4) unit quaternions (w, x, y, z), w ≥ 0; NaN rows kept."""
    out = np.full((flat_rotations.shape[0], 4), np.nan)
    ok = np.all(np.isfinite(flat_rotations), axis=1)
    if ok.any():
        q = Rotation.from_matrix(flat_rotations[ok].reshape(-1, 3, 3)).as_quat()  # x, y, z, w
        q = q[:, [3, 0, 1, 2]]
        q[q[:, 0] < 0] *= -1.0
        out[ok] = q
    return out


def _rotvec(flat_rotations: np.ndarray) -> np.ndarray:
    """(k, 9) row-major rotations → (k, 3) θu vectors (rad); NaN rows kept."""
    out = np.full((flat_rotations.shape[0], 3), np.nan)
    ok = np.all(np.isfinite(flat_rotations), axis=1)
    if ok.any():
        out[ok] = Rotation.from_matrix(flat_rotations[ok].reshape(-1, 3, 3)).as_rotvec()
    return out


def _tilts(rotations: np.ndarray, positions: np.ndarray, surface: Any) -> np.ndarray:
    """Batched :func:`_tilt`: (k, 3, 3) rotations and (k, 3) positions → (k,) angles (rad)."""
    z_p = rotations[:, :, 2]
    d = surface.ray_cast(positions, z_p)
    out = np.full(positions.shape[0], np.nan)
    ok = np.isfinite(d)
    if ok.any():
        n = surface.normal(positions[ok] + d[ok, None] * z_p[ok])
        cross = np.linalg.norm(np.cross(z_p[ok], -n), axis=1)
        out[ok] = np.arctan2(cross, np.einsum("ij,ij->i", z_p[ok], -n))
    return out


def _lengths(rotations: np.ndarray, positions: np.ndarray, robot: Any) -> np.ndarray:
    """True geometric cable lengths (k, m) of k poses (batched inverse kinematics)."""
    anchors_w = np.einsum("kij,mj->kmi", rotations, robot.anchors) + positions[:, None, :]
    return np.linalg.norm(anchors_w - robot.exit_points[None], axis=2)


def _incompatibility(rotations: np.ndarray, positions: np.ndarray, commands: np.ndarray,
                     robot: Any) -> np.ndarray:
    """Norm of each command's part outside the range of the true A at its pose, (k,) m/s
    (batched: A of eq. 14 for k poses, one stacked QR)."""
    anchors_w = np.einsum("kij,mj->kmi", rotations, robot.anchors) + positions[:, None, :]
    d = anchors_w - robot.exit_points[None]
    u_w = d / np.linalg.norm(d, axis=2, keepdims=True)
    u_p = np.einsum("kji,kmj->kmi", rotations, u_w)          # Rᵀ u, in F_p
    a = np.concatenate([u_p, np.cross(robot.anchors[None], u_p)], axis=2)
    q, _ = np.linalg.qr(a)
    proj = np.einsum("kmi,km->ki", q, commands)
    return np.linalg.norm(commands - np.einsum("kmi,ki->km", q, proj), axis=1)


def _tilt(pose: np.ndarray, surface: Any) -> float:
    """Angle (rad) between z_p and minus the true surface normal below the platform."""
    z_p = pose[:3, 2]
    d = surface.ray_cast(pose[:3, 3][None, :], z_p[None, :])[0]
    if not np.isfinite(d):
        return float("nan")
    n = surface.normal((pose[:3, 3] + d * z_p)[None, :])[0]
    return spatial.angle_between(z_p, -n)


def read_csv_log(path: str | Path) -> dict[str, np.ndarray]:
    """Read a run's ``log.csv`` back as a dict of columns (the MCAP writer takes it as is).

    A last row cut short (a run killed, or a disk that filled up, while it was written: fewer
    fields than the header, or no final newline) is left out; any other row of the wrong
    width is refused.

    Raises:
        CdprFollowError: a column of :data:`~cdprfollow.sim.record.LOG_COLUMNS` is missing
            (not a run log), or a row other than the last has the wrong number of fields.
    """
    try:
        with open(path, encoding="utf-8", newline="") as f:
            lines = f.read().split("\n")
    except (OSError, UnicodeDecodeError) as exc:
        raise CdprFollowError(f"{path}: cannot read the log ({exc})") from None
    if lines and lines[-1] == "":
        lines.pop()  # the final newline
        width = lines[0].count(",") + 1 if lines else 0
        if len(lines) > 1 and lines[-1].count(",") + 1 < width:
            lines.pop()  # a last row cut short
    elif len(lines) > 1:
        lines.pop()  # no final newline: the last row was cut while it was written
    width = lines[0].count(",") + 1 if lines else 0
    for i, line in enumerate(lines[1:], start=2):
        if line.count(",") + 1 != width:
            raise CdprFollowError(f"{path}: line {i} has {line.count(',') + 1} fields, the "
                                  f"header {width}: not a whole run log")
    data = np.genfromtxt(lines, delimiter=",", names=True)
    names = data.dtype.names
    if names is None:  # genfromtxt read no header row of names
        raise CdprFollowError(f"{path}: no header row of column names: not a run log")
    columns = {name: np.asarray(data[name]) for name in names}
    missing = [c for c in log_columns(*counts(columns)) if c not in columns]
    if missing:
        raise CdprFollowError(f"{path}: not a run log: no column {missing[0]!r} "
                              f"({len(missing)} of its columns missing)")
    return columns
