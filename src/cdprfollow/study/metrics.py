"""Metrics of a run, against ground truth and against the sensing floor (``metrics.json``).

Definitions (every "final" value is the mean over the last ``final_window`` seconds):

* ``settling_time_s`` — main task on the first plane: from the first controlled tick until
  max_i |e1_i| (measured, as the paper's Fig. 6) last leaves the band ``settling_band`` ×
  its initial value (never narrower than ``settling_floor``, 4σ of a reading: below it the
  noise alone leaves the band), before the path starts. The designed value is the scenario's
  ``task.settling_time`` (λ1 = ln(1/band)/τ).
* ``final_distance_error_mm`` — eq. (26)'s idea against ground truth: the true per-beam
  distances on the true surface (no noise, no calibration offset), averaged, minus s*.
* ``final_orientation_error_deg`` — angle between z_p and minus the true surface normal below
  the platform.
* ``final_position_error_mm`` — true tangential distance of the platform to the target
  (x, y of the platform origin in the true target frame F_t).
* ``vision_position_error_mm`` — eq. (25), final: ‖x_p,v − x_p,c‖, the camera's platform
  position in its estimated F_t against the true one in the true F_t; ``vision_offset_mm``
  gives the per-axis (x, y, z) offsets (the paper's 35, 50, 36 mm).
* ``accuracy_ratio`` — vision_position_error_mm / |final_distance_error_mm| (paper: > 15).
* ``has_crease`` — the planned path crosses a crease of the surface (``MetricSettings.creases``,
  from the scenario's surface: :func:`crossed_creases`); the two crease metrics below are
  computed only then (NaN otherwise, and their report rows and checks do not apply).
* ``crease_time_s`` — the first moment, once the platform's sensors have come within
  ``crease_reach`` of the crease line (true pose), that the true distance error leaves
  ``distance_floor_mm + 1 mm``: the crease's disturbance, not any excursion.
* ``max_transient_mm`` — largest measured |e1_i| from the first settling on, at the crease.
* ``reconvergence_time_s`` — from ``crease_time_s`` until the true distance error is back
  within ``distance_floor_mm + 1 mm`` for good (0 if it never leaves).
* ``desired_distance_mm`` — s*, for the report.
* ``steady_rms_mm`` — RMS of the measured e1 over the last ``steady_window`` seconds.
* ``tension_min_n``, ``tension_max_n`` — extreme true cable tensions over the run.
* ``tension_min_path_n`` — the lowest true cable tension once the path has started (phases
  ``path`` and ``arrived``): after the start-up, whose homing errors a run cannot undo at t = 0.
* ``completed`` — the path ran to its end and nothing diverged.
* ``orientation_floor_deg``, ``distance_floor_mm`` — magnitudes (≥ 0) of the final
  orientation and distance errors of a platform that holds every *measured* distance exactly
  at s* with no noise, given this run's calibration offsets, on the true surface at the final
  position: what sensing alone imposes, not the controller's fault.

A metric that cannot be computed (a true beam that meets no surface at the final pose, a run
without a single controlled tick, …) is NaN — ``null`` in ``metrics.json`` — and
``unavailable`` maps its name to the reason, in one line; the outcome checks that need it
fail. Computing the metrics never raises on a finished run's log.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.optimize import least_squares

from cdprfollow.control.tasks import Beam, estimate_plane
from cdprfollow.errors import ModelError
from cdprfollow.model import spatial
from cdprfollow.study.log import PHASES, RunLog, _tilt
from cdprfollow.sim.sensors.distance import DistanceSensorArray
from cdprfollow.sim.surfaces import Composite, Surface

if TYPE_CHECKING:
    from cdprfollow.study.scenario import Scenario

PAPER = {
    "settling_time_s": 3.4,
    "final_distance_error_mm": 3.0,
    "vision_position_error_mm": 50.0,
    "vision_offset_mm": [35.0, 50.0, 36.0],
    "accuracy_ratio": 15.0,
    "camera_final_z_mm": 238.0,
    "camera_final_xy_mm": 10.0,
    "e1_converged_time_s": 17.0,
}
"""The paper's reported values (§III-B, III-C), for the side-by-side table."""


@dataclass(frozen=True)
class MetricSettings:
    """Parameters of the metric definitions."""

    desired_distance: float = 0.2
    settling_band: float = 0.05
    path_start_time: float = 8.0
    final_window: float = 1.0
    steady_window: float = 5.0
    reconvergence_band: float = 1e-3
    settling_floor: float = 0.0
    """The settling band never narrower than this (m): a band below the readings' noise would
    be left by noise alone, however settled the platform (with a small initial error, 2 % of
    it is a fraction of a reading's σ). The scenario sets 4σ of a reading."""
    creases: tuple[float, ...] = ()
    """y_w (m) of each crease line (along x_w) that the planned path crosses."""
    sensor_positions: tuple[tuple[float, ...], ...] = ()
    """Distance sensors in F_p (m), to tell when they reach a crease; none: the platform
    origin."""
    crease_reach: float = 0.03
    """A crease's disturbance is looked for once a sensor is this close to it (m): the beams'
    footprint (a 4° cone at 0.2 m is 14 mm wide) and the readings' period."""
    crease_tail: float = 1.5
    """A crease's motion segment lasts this long (s) after the last sensor has left
    ``crease_reach`` of it: ≈ 1.7/λ1, the lag left behind decays to ≈ 18 %."""
    curvature_threshold: float = 0.1
    """A motion segment is ``curved`` where the surface under the platform has a principal
    curvature above this (1/m; a radius below 10 m)."""
    end_window: float = 3.0
    """The ``end`` motion segment: the first this many seconds (s) after the path ends."""
    distance_correction: tuple[float, ...] = ()
    """Offsets (m) the controller subtracts from the readings (a calibration file); the floors
    are those of the residual offsets. Empty: none."""


def crossed_creases(s: Scenario, surface: Surface | None = None) -> tuple[float, ...]:
    """The creases of the scenario's surface that the planned path, from the start tag to the
    target tag, crosses: y_w (m) of each crossing (the crease lines are taken along x_w).

    The ``fuselage`` has one, at ``surface.crease_y``. A ``composite`` has one wherever the
    member on top changes along the path, found on the surface itself (``surface``: the built
    one) by sampling the path and bisecting each change to 1e-9 m. Other surfaces have none.
    """
    y0, y1 = float(s.tags.start.xy[1]), float(s.tags.target.xy[1])
    if s.surface.kind == "fuselage":
        y = float(getattr(s.surface, "crease_y"))
        return (y,) if min(y0, y1) < y < max(y0, y1) else ()
    if not isinstance(surface, Composite):
        return ()
    a, b = np.asarray(s.tags.start.xy, dtype=float), np.asarray(s.tags.target.xy, dtype=float)

    def top(u: np.ndarray) -> np.ndarray:
        p = a[None, :] + u[:, None] * (b - a)[None, :]
        return surface.top_member(p[:, 0], p[:, 1])

    u = np.linspace(0.0, 1.0, 2001)
    members = top(u)
    creases = []
    for k in np.flatnonzero(members[1:] != members[:-1]):
        lo, hi = float(u[k]), float(u[k + 1])
        while (hi - lo) * float(np.linalg.norm(b - a)) > 1e-9:
            mid = 0.5 * (lo + hi)
            if top(np.array([mid]))[0] == members[k]:
                lo = mid
            else:
                hi = mid
        creases.append(float(a[1] + 0.5 * (lo + hi) * (b[1] - a[1])))
    return tuple(creases)


def sensing_floor(sensors: DistanceSensorArray, surface: Surface, pose: np.ndarray,
                  desired_distance: float,
                  correction: tuple[float, ...] = ()) -> tuple[float, float, np.ndarray]:
    """Distance and orientation errors of a platform holding every measured distance at s*.

    Keeps the platform origin's horizontal position and the yaw of ``pose``; solves height,
    roll and pitch so that true distance + calibration offset = s* for every sensor (least
    squares for more than three), with no noise; ``correction``: offsets (m) the controller
    subtracts from the readings (a calibration), the floor is then that of the residual.

    Returns:
        (|distance error| (m), orientation error (rad), the pose found); NaN errors (and
        ``pose`` itself) when a true beam meets no surface at ``pose`` or the solution is not
        finite (:func:`floor_unavailable` says why).
    """
    offsets = sensors.calibration_offsets
    if correction:  # the controller subtracts calibrated offsets: what remains sets the floor
        offsets = offsets - np.asarray(correction, dtype=float)
    nan = float("nan")
    if floor_unavailable(sensors, surface, pose) is not None:
        return nan, nan, pose

    def at(x: np.ndarray) -> np.ndarray:
        p = pose.copy()
        p[:3, :3] = spatial.so3_exp([x[1], x[2], 0.0]) @ pose[:3, :3]
        p[2, 3] = pose[2, 3] + x[0]
        return p

    def residual(x: np.ndarray) -> np.ndarray:
        return sensors.true_distances(at(x), surface) + offsets - desired_distance

    def finite_residual(x: np.ndarray) -> np.ndarray:
        r = residual(x)  # a step that takes a beam off the surface: a large, finite residual
        return np.where(np.isfinite(r), r, 1e3)

    try:
        sol = least_squares(finite_residual, np.zeros(3), x_scale=[0.01, 0.01, 0.01],
                            xtol=1e-12, ftol=1e-12, gtol=1e-12)
    except ValueError:  # scipy: residuals or Jacobian not finite
        return nan, nan, pose
    p = at(sol.x)
    true = sensors.true_distances(p, surface)
    if not np.all(np.isfinite(true)) or not np.all(np.isfinite(p)):
        return nan, nan, pose
    d = float(np.mean(true) - desired_distance)
    tilt = float(_tilt(p, surface))
    return abs(d), (tilt if np.isfinite(tilt) else nan), p


def floor_unavailable(sensors: DistanceSensorArray, surface: Surface,
                      pose: np.ndarray) -> str | None:
    """Why the sensing floor cannot be computed at ``pose`` (one line), or None if it can."""
    if not np.all(np.isfinite(pose)):
        return "the final true pose is not finite (the run diverged)"
    with np.errstate(all="ignore"):
        true = sensors.true_distances(pose, surface)
    missing = [i + 1 for i in np.nonzero(~np.isfinite(true))[0]]
    if missing:
        which = ", ".join(str(i) for i in missing)
        many = len(missing) > 1
        return (f"the true beam{'s' if many else ''} of sensor{'s' if many else ''} {which} "
                f"meet{'' if many else 's'} no surface at the final pose")
    return None


def _final(values: np.ndarray, t: np.ndarray, window: float) -> Any:
    """Mean over the last ``window`` s, ignoring NaN; NaN (no warning) if nothing is finite."""
    sel = t >= t[-1] - window + 1e-12
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # "Mean of empty slice": NaN is meant
        return np.nanmean(values[sel], axis=0)


def compute_metrics(log: RunLog, sensors: DistanceSensorArray, surface: Surface,
                    settings: MetricSettings = MetricSettings()) -> dict[str, Any]:
    """All metrics of a run (see the module docstring for the definitions).

    Args:
        log: the run's log.
        sensors: the run's distance sensors (their drawn offsets give the floors).
        surface: the true surface.
        settings: metric parameters.

    Returns:
        A JSON-serialisable dict; ``unavailable`` names the metrics that could not be
        computed, with the reason.
    """
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        # NaN is how a missing value is carried here (all-NaN windows, no reading): numpy's
        # warnings about it are not news, the ``unavailable`` reasons are
        warnings.simplefilter("ignore", RuntimeWarning)
        return _compute_metrics(log, sensors, surface, settings)


CHECKED = ("settling_time_s", "final_distance_error_mm", "distance_floor_mm",
           "final_orientation_error_deg", "orientation_floor_deg", "reconvergence_time_s",
           "vision_position_error_mm", "accuracy_ratio")
"""Metrics the outcome checks need: a NaN among them always gets a reason."""


CREASE_METRICS = ("max_transient_mm", "reconvergence_time_s", "crease_time_s")
"""Metrics that exist only when the planned path crosses a crease."""


def _near_crease(log: RunLog, settings: MetricSettings) -> np.ndarray:
    """Ticks from the first one at which a sensor (true pose; vertical projection) is within
    ``crease_reach`` of a crease line, on (all False without a crease)."""
    t = log["t"]
    if not settings.creases:
        return np.zeros(t.shape, dtype=bool)
    q = np.column_stack([log[f"true_q{k}"] for k in "wxyz"])
    y0 = log["true_y"]
    sensors = np.asarray(settings.sensor_positions or ((0.0, 0.0, 0.0),), dtype=float)
    # y_w of each sensor: y0 + (R s)_y, with R from the quaternion's second row
    w, x, y, z = q.T
    row = np.column_stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)])
    ys = y0[:, None] + row @ sensors.T
    near = np.zeros(t.shape, dtype=bool)
    for c in settings.creases:
        near |= np.any(np.abs(ys - c) <= settings.crease_reach, axis=1)
    first = int(np.argmax(near)) if near.any() else len(t)
    out = np.zeros(t.shape, dtype=bool)
    out[first:] = True
    return out


def _nanmax(a: np.ndarray) -> float:
    return float(np.nanmax(a)) if a.size else float("nan")


def _compute_metrics(log: RunLog, sensors: DistanceSensorArray, surface: Surface,
                     settings: MetricSettings) -> dict[str, Any]:
    t = log["t"]
    if t.size == 0:
        return {"completed": False, "unavailable": {"all": "the log holds no tick"}}
    phase = log["phase"]
    e1 = log["e1"]
    e1max = np.fmax.reduce(np.abs(e1), axis=1) if e1.size else np.array([])  # NaN: all NaN
    dist_err = log["dist_err"]
    tilt = log["tilt"]
    active = np.isfinite(e1max)
    out: dict[str, Any] = {}
    why: dict[str, str] = {}

    # settling on the first plane
    settling = float("nan")
    t_settled = float("nan")
    band = float("nan")
    if active.any():
        i0 = int(np.argmax(active))
        before = (t < settings.path_start_time) & active
        band = max(settings.settling_band * float(e1max[i0]), settings.settling_floor)
        outside = np.nonzero(before & (e1max > band))[0]
        last_out = outside[-1] if outside.size else i0
        t_settled = float(t[min(last_out + 1, len(t) - 1)])
        settling = t_settled - float(t[i0])
    out["settling_time_s"] = settling
    out["settling_band"] = settings.settling_band
    out["settling_band_mm"] = band * 1e3
    out["settling_floor_mm"] = settings.settling_floor * 1e3

    # final values and floors
    final_pose = log.array()[-1]
    idx = log.index
    pose = spatial.make_pose(
        spatial.rotation_from_quaternion([final_pose[idx[f"true_q{k}"]] for k in "wxyz"]),
        [final_pose[idx[f"true_{k}"]] for k in "xyz"])
    floor_d, floor_o, floor_pose = sensing_floor(sensors, surface, pose,
                                                 settings.desired_distance,
                                                 settings.distance_correction)
    if not (np.isfinite(floor_d) and np.isfinite(floor_o)):
        reason = floor_unavailable(sensors, surface, pose) or \
            "no pose holds every measured distance at s* near the final pose"
        why["distance_floor_mm"] = why["orientation_floor_deg"] = reason
    out["distance_floor_mm"] = floor_d * 1e3
    out["orientation_floor_deg"] = float(np.degrees(floor_o))
    out["final_distance_error_mm"] = float(_final(dist_err, t, settings.final_window) * 1e3)
    out["final_orientation_error_deg"] = float(np.degrees(_final(tilt, t, settings.final_window)))
    gt = np.column_stack([log["gt_x"], log["gt_y"], log["gt_z"]])
    vis = np.column_stack([log["vis_x"], log["vis_y"], log["vis_z"]])
    gt_f = _final(gt, t, settings.final_window)
    vis_f = _final(vis, t, settings.final_window)
    out["final_position_error_mm"] = float(np.hypot(gt_f[0], gt_f[1]) * 1e3)
    offset = (vis_f - gt_f) * 1e3
    out["vision_offset_mm"] = [float(v) for v in offset]
    out["vision_position_error_mm"] = float(np.linalg.norm(offset))
    out["camera_final_position_mm"] = [float(v) for v in vis_f * 1e3]
    out["true_final_position_mm"] = [float(v) for v in gt_f * 1e3]
    fde = abs(out["final_distance_error_mm"])
    out["accuracy_ratio"] = (float(out["vision_position_error_mm"] / fde) if fde > 0
                             else float("inf") if fde == 0 else float("nan"))

    # the crease: transient and reconvergence
    after = (t > t_settled) if np.isfinite(t_settled) else np.zeros_like(t, dtype=bool)
    has_crease = bool(settings.creases)
    out["has_crease"] = has_crease
    out["desired_distance_mm"] = settings.desired_distance * 1e3
    out["max_transient_mm"] = (float(np.nanmax(e1max[after]) * 1e3) if after.any()
                               and has_crease else float("nan"))
    band = floor_d + settings.reconvergence_band
    reached = after & _near_crease(log, settings)
    off = reached & ~(np.abs(dist_err) <= band)  # NaN (no true distance) counts as off
    if not has_crease:
        out["crease_time_s"] = float("nan")
        out["reconvergence_time_s"] = float("nan")
        out["reconverged"] = True  # nothing to reconverge from
    elif not np.isfinite(band):
        out["crease_time_s"] = float("nan")
        out["reconvergence_time_s"] = float("nan")
        out["reconverged"] = False
        why["reconvergence_time_s"] = ("its band is the distance floor + 1 mm, and the floor "
                                       "is unavailable")
    elif off.any():
        first = int(np.argmax(off))
        last = int(np.nonzero(off)[0][-1])
        out["crease_time_s"] = float(t[first])
        end = t[min(last + 1, len(t) - 1)]
        out["reconvergence_time_s"] = float(end - t[first])
        out["reconverged"] = bool(last < len(t) - 1)
    else:
        out["crease_time_s"] = float("nan")
        out["reconvergence_time_s"] = 0.0
        out["reconverged"] = True
    steady = t >= t[-1] - settings.steady_window
    out["steady_rms_mm"] = float(np.sqrt(np.nanmean(e1[steady] ** 2)) * 1e3)
    # when the measured e1 is back near zero for good (the paper: t ≥ 17 s)
    big = np.nonzero(after & (e1max > 1e-3))[0]
    out["e1_converged_time_s"] = float(t[min(big[-1] + 1, len(t) - 1)]) if big.size else t_settled

    tensions = log["tension"]
    finite = np.isfinite(tensions)
    out["tension_min_n"] = float(np.min(tensions[finite])) if finite.any() else float("nan")
    out["tension_max_n"] = float(np.max(tensions[finite])) if finite.any() else float("nan")
    moving = np.isin(phase, (PHASES["path"], PHASES["arrived"]))[:, None] & finite
    out["tension_min_path_n"] = (float(np.min(tensions[moving])) if moving.any()
                                 else float("nan"))
    out["max_incompatibility_mm_s"] = _nanmax(log["incompat"]) * 1e3
    out["min_saturation_scale"] = -_nanmax(-log["saturation"])
    diverged = not np.all(np.isfinite(log["true_x"]))
    out["completed"] = bool(np.any(phase == PHASES["arrived"]) and not diverged
                            and out["reconverged"])
    out["camera_final_z_mm"] = float(vis_f[2] * 1e3)
    generic = {
        "settling_time_s": "no controlled tick before the path starts",
        "final_distance_error_mm": "no true distance in the final window (a true beam meets "
                                   "no surface)",
        "final_orientation_error_deg": "no true surface normal below the platform in the "
                                       "final window",
        "vision_position_error_mm": "the camera saw the platform or the target in no tick of "
                                    "the final window",
        "accuracy_ratio": "its vision or distance error is unavailable",
    }
    for name in CHECKED:
        if name in CREASE_METRICS and not has_crease:
            continue  # not applicable: the path crosses no crease
        if not np.isfinite(out[name]) and name not in why:
            why[name] = generic.get(name, "not finite")
    residual = sensors.calibration_offsets  # what the controller does not subtract
    if settings.distance_correction:
        residual = residual - np.asarray(settings.distance_correction, dtype=float)
    # the tilt's plane with the layout the controller knows: a sensor mounted off its nominal
    # place (sensors.mount_position_std) tilts a platform that holds its readings at s*, which
    # is the floor's tilt, not a deviation from it
    nominal = np.asarray(settings.sensor_positions or sensors.positions, dtype=float)
    out["motion"] = motion_metrics(log, residual, surface, settings,
                                   floor_pose if np.isfinite(floor_o) else None,
                                   sensor_positions=nominal,
                                   sensor_axis=tuple(map(float, sensors.axis)),
                                   beam="ray" if sensors.spec.kind == "laser" else "normal")
    out["unavailable"] = why
    return out


# -- motion: the error while the platform moves, above the run's own floor -------------------

MOTION_THRESHOLDS_MM = (1.0, 3.0)
"""Deviations (mm) whose time above is counted (``time_above_<x>mm_s``)."""


def deviation_stats(deviation: np.ndarray, duration: float,
                    thresholds_mm: tuple[float, ...] = MOTION_THRESHOLDS_MM) -> dict[str, float]:
    """RMS, max and time above thresholds of a deviation profile.

    Args:
        deviation: deviations from the floor (m), one per tick of a segment; NaN (no sample
            on that tick) is left out.
        duration: how long the segment lasts (s).
        thresholds_mm: the thresholds (mm) of ``time_above_<x>mm_s``.

    Returns:
        ``rms_mm`` (RMS of the signed deviation), ``max_mm`` (largest |deviation|),
        ``time_above_<x>mm_s`` (``duration`` × the fraction of the finite samples with
        |deviation| > x mm); NaN (time above: NaN) without a finite sample.
    """
    d = np.asarray(deviation, dtype=float)
    d = d[np.isfinite(d)] * 1e3
    nan = float("nan")
    out = {"rms_mm": float(np.sqrt(np.mean(d ** 2))) if d.size else nan,
           "max_mm": float(np.max(np.abs(d))) if d.size else nan}
    for x in thresholds_mm:
        out[f"time_above_{x:g}mm_s"] = (float(duration * np.mean(np.abs(d) > x)) if d.size
                                        else nan)
    return out


def _rotations(log: RunLog) -> np.ndarray:
    """True ʷR_p of every tick, (k, 3, 3); NaN rows where the pose is not finite."""
    from scipy.spatial.transform import Rotation

    q = np.column_stack([log[f"true_q{k}"] for k in "wxyz"])
    out = np.full((q.shape[0], 3, 3), np.nan)
    ok = np.all(np.isfinite(q), axis=1)
    if ok.any():
        out[ok] = Rotation.from_quat(q[ok][:, [1, 2, 3, 0]]).as_matrix()
    return out


def tilt_vectors(rotations: np.ndarray, positions: np.ndarray, surface: Surface) -> np.ndarray:
    """θu (rad) in F_p of the rotation taking z_p onto minus the true surface normal under the
    platform (ray from its origin along z_p), (k, 3) with a zero z component; NaN where the
    ray meets nothing. Its norm is the log's ``tilt``."""
    out = np.full((positions.shape[0], 3), np.nan)
    ok = np.all(np.isfinite(positions), axis=1) & np.all(np.isfinite(rotations), axis=(1, 2))
    if not ok.any():
        return out
    z_p = rotations[ok][:, :, 2]
    d = surface.ray_cast(positions[ok], z_p)
    hit = np.isfinite(d)
    n = np.full_like(z_p, np.nan)
    if hit.any():
        n[hit] = surface.normal(positions[ok][hit] + d[hit, None] * z_p[hit])
    m_p = np.einsum("kji,kj->ki", rotations[ok], -n)            # −n in F_p
    axis = np.column_stack([-m_p[:, 1], m_p[:, 0], np.zeros(len(m_p))])  # e_z × m_p
    s = np.linalg.norm(axis, axis=1)
    angle = np.arctan2(s, m_p[:, 2])
    with np.errstate(invalid="ignore", divide="ignore"):
        tu = np.where(s[:, None] > 0, axis * (angle / np.where(s > 0, s, 1.0))[:, None], 0.0)
    tu[~hit] = np.nan
    out[ok] = tu
    return out


def reading_plane_tilts(readings: np.ndarray, sensor_positions: np.ndarray,
                        sensor_axis: Sequence[float] = (0.0, 0.0, 1.0),
                        beam: Beam = "normal") -> np.ndarray:
    """Angle (rad) between the beam axis and the normal of the plane each row of readings
    gives (:func:`~cdprfollow.control.tasks.estimate_plane`), (T,); NaN where a row has fewer
    than three finite readings or no plane fits them. Zero for a row of equal readings.

    Args:
        readings: distances (m), (T, n).
        sensor_positions: O_pS_i in F_p (m), (n, 3).
        sensor_axis: the beams' direction in F_p.
        beam: ``"normal"`` (ultrasonic) or ``"ray"`` (laser).
    """
    axis = np.asarray(sensor_axis, dtype=float)
    axis = axis / np.linalg.norm(axis)
    out = np.full(readings.shape[0], np.nan)
    if sensor_positions.shape[0] < 3 or sensor_positions.shape[0] != readings.shape[1]:
        return out
    for k in np.flatnonzero(np.sum(np.isfinite(readings), axis=1) >= 3):
        try:
            normal, _ = estimate_plane(sensor_positions, readings[k], axis, beam=beam)
        except ModelError:
            continue
        out[k] = math.acos(min(1.0, max(-1.0, float(normal @ axis))))
    return out


def motion_segments(log: RunLog, surface: Surface, settings: MetricSettings
                    ) -> dict[str, np.ndarray]:
    """The motion segments the surface defines along the path, as masks over the log's ticks.

    On the path (phase ``path``), by the true pose (sensors projected vertically):

    * ``crease_<k>`` (k = 1, 2 … in the order of ``settings.creases``): from the first tick a
      sensor is within ``crease_reach`` of the k-th crease line to ``crease_tail`` seconds
      after the last such tick;
    * ``curved``: outside the creases' segments, where the surface under the platform's
      origin has a principal curvature above ``curvature_threshold`` in magnitude;
    * ``approach``: the flat ticks before the first crease or curved tick;
    * ``flat``: the other flat ticks (present only if any);

    and after it, ``end``: the first ``end_window`` seconds of phase ``arrived`` (the stop
    above the target). Segments without a tick are left out.
    """
    t = log["t"]
    phase = log["phase"]
    path = phase == PHASES["path"]
    out: dict[str, np.ndarray] = {}
    creases = np.zeros(t.shape, dtype=bool)
    if settings.creases:
        rot = _rotations(log)
        pos = np.column_stack([log["true_x"], log["true_y"], log["true_z"]])
        sensors = np.asarray(settings.sensor_positions or ((0.0, 0.0, 0.0),), dtype=float)
        ys = pos[:, 1, None] + np.einsum("kj,nj->kn", rot[:, 1, :], sensors)
        for k, c in enumerate(settings.creases, start=1):
            near = path & np.any(np.abs(ys - c) <= settings.crease_reach, axis=1)
            mask = np.zeros(t.shape, dtype=bool)
            if near.any():
                t0 = t[int(np.argmax(near))]
                t1 = t[int(np.nonzero(near)[0][-1])] + settings.crease_tail
                mask = path & (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
            out[f"crease_{k}"] = mask
            creases |= mask
    xy0 = np.column_stack([log["true_x"], log["true_y"], np.zeros(t.size)])
    kappa = np.zeros(t.size)
    finite = np.all(np.isfinite(xy0), axis=1)
    if finite.any():
        kappa[finite] = np.max(np.abs(np.nan_to_num(surface.curvature(xy0[finite]))), axis=1)
    curved = path & ~creases & (kappa > settings.curvature_threshold)
    flat = path & ~creases & ~curved
    other = creases | curved
    first = t[int(np.argmax(other))] if other.any() else np.inf
    approach = flat & (t < first)
    segments = {"approach": approach, **out, "curved": curved, "flat": flat & ~approach}
    arrived = phase == PHASES["arrived"]
    if arrived.any():
        t_end = t[int(np.argmax(arrived))]
        segments["end"] = arrived & (t <= t_end + settings.end_window - 1e-9)
    return {k: v for k, v in segments.items() if v.any()}


def motion_metrics(log: RunLog, offsets: np.ndarray, surface: Surface,
                   settings: MetricSettings, floor_pose: np.ndarray | None, *,
                   sensor_positions: np.ndarray | None = None,
                   sensor_axis: Sequence[float] = (0.0, 0.0, 1.0),
                   beam: Beam = "normal") -> dict[str, Any]:
    """The error while the platform moves, relative to the run's own floor (``motion`` in
    ``metrics.json``; docs/experiment.md lists every key).

    Deviations from the floor, per beam i and for the mean of the beams:

    * ``true``: the true beams on the true surface (``strue_i``) against their floor, the
      distance a beam sees at rest with its reading at s*: s* − o_i (o_i the beam's drawn
      calibration offset); i.e. strue_i + o_i − s*, and its mean over the beams (the mean of
      the beams' floor is s* − mean(o), what ``distance_floor_mm`` measures at the end);
    * ``measured``: what the controller held, e1_i = s_i − s* (the offset is in the reading,
      so the floor is 0), and their mean; noise included.

    Each has, over the ticks of the path: ``rms_mm``, ``max_mm``, ``time_above_1mm_s``,
    ``time_above_3mm_s`` (:func:`deviation_stats`), and ``segments``: the same per segment of
    :func:`motion_segments`; ``max_beam_mm`` is the largest ``max_mm`` of the beams (the
    leading beam's, at a crease). ``path_duration_s`` and ``segments`` give the durations (s).

    ``tilt``: the platform's tilt against its floor, the angle (deg) between the beam axis
    and the normal of the plane that the noiseless readings ``strue_i + o_i`` give
    (:func:`~cdprfollow.control.tasks.estimate_plane` with the sensors' beam model) — zero
    wherever the platform holds every reading at s*, which is where its sensors put it at
    rest, on a plane or a curve alike: ``rms_deg`` / ``max_deg`` over the path,
    ``off_creases`` and ``at_creases`` (inside the creases' segments; only with a crease)
    separately; and ``floor_deg``, the true tilt (:func:`tilt_vectors`, against the normal
    under the platform's origin) of the platform at rest at the final position
    (``floor_pose``), for information: it is what the offsets cost in orientation. Only true
    (the controller has no noiseless reading).

    Args:
        log: the run's log.
        offsets: the sensors' calibration offsets o_i (m), (n,).
        surface: the true surface.
        settings: the metric settings (creases, sensor positions for the segments).
        floor_pose: the at-rest pose at the end (4 × 4), or None.
        sensor_positions: O_pS_i (m), (n, 3), for the tilt's plane; None:
            ``settings.sensor_positions``.
        sensor_axis: the beams' direction in F_p.
        beam: the sensors' beam model, ``"normal"`` (ultrasonic) or ``"ray"`` (laser).
    """
    t = log["t"]
    if t.size < 2:
        return {}
    dt = float(np.median(np.diff(t)))
    segments = motion_segments(log, surface, settings)
    path = log["phase"] == PHASES["path"]
    s_star = settings.desired_distance
    strue = log["strue"]
    true_dev = strue + np.asarray(offsets, dtype=float)[None, :] - s_star
    e1 = log["e1"]
    series = {
        "true": {"mean": np.mean(true_dev, axis=1),
                 **{f"beam_{i + 1}": true_dev[:, i] for i in range(true_dev.shape[1])}},
        "measured": {"mean": np.mean(e1, axis=1),
                     **{f"beam_{i + 1}": e1[:, i] for i in range(e1.shape[1])}},
    }
    out: dict[str, Any] = {"path_duration_s": float(path.sum() * dt),
                           "segments": {k: float(v.sum() * dt) for k, v in segments.items()}}
    for kind, group in series.items():
        out[kind] = {}
        for name, dev in group.items():
            stats: dict[str, Any] = deviation_stats(dev[path], float(path.sum() * dt))
            stats["segments"] = {}
            for seg, mask in segments.items():
                seg_stats = deviation_stats(dev[mask], float(mask.sum() * dt), ())
                stats["segments"][seg] = seg_stats
            out[kind][name] = stats
        beams = [v["max_mm"] for k, v in out[kind].items() if k.startswith("beam_")]
        out[kind]["max_beam_mm"] = _nanmax(np.asarray(beams, dtype=float))
    floor_tu = (tilt_vectors(floor_pose[None, :3, :3], floor_pose[None, :3, 3], surface)[0]
                if floor_pose is not None else np.full(3, np.nan))
    positions = np.asarray(settings.sensor_positions if sensor_positions is None
                           else sensor_positions, dtype=float)
    readings = strue + np.asarray(offsets, dtype=float)[None, :]
    readings[~path] = np.nan                       # only the path's ticks are summarised
    tilt_dev = reading_plane_tilts(readings, positions, sensor_axis, beam)
    at = np.zeros(t.shape, dtype=bool)
    for seg, mask in segments.items():
        if seg.startswith("crease_"):
            at |= mask

    def tilt_stats(sel: np.ndarray) -> dict[str, float]:
        d = np.degrees(tilt_dev[sel])
        d = d[np.isfinite(d)]
        nan = float("nan")
        return {"rms_deg": float(np.sqrt(np.mean(d ** 2))) if d.size else nan,
                "max_deg": float(np.max(d)) if d.size else nan}

    tilt: dict[str, Any] = {"floor_deg": float(np.degrees(np.linalg.norm(floor_tu))),
                            **tilt_stats(path), "off_creases": tilt_stats(path & ~at)}
    if settings.creases:
        tilt["at_creases"] = tilt_stats(path & at)
    out["tilt"] = tilt
    return out


# --------------------------------------------------------------------------------------------
# Coverage of an inspection path (docs/scenario.md, Inspection paths)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CoverageSettings:
    """Parameters of :func:`coverage_metrics`.

    Attributes:
        desired_distance: s* (m).
        footprint_radius: radius (m) of the disc of surface a tick follows, centred under the
            platform origin (:func:`footprint_radius`: the disc inside the sensors' polygon).
        path_start_time: ticks before it are not counted (s).
        rectangle: the area to cover ``(x_min, y_min, x_max, y_max)`` (m), a raster's; empty:
            the covered area only, no fraction.
        tolerance: a tick follows the surface when |mean true distance − s*| ≤
            ``distance_floor + tolerance`` (m): 1 mm beyond what the calibration offsets alone
            impose, the band of the crease metrics.
        cell: grid step of the coverage map (m).
    """

    desired_distance: float = 0.2
    footprint_radius: float = 0.035
    path_start_time: float = 8.0
    rectangle: tuple[float, ...] = ()
    tolerance: float = 1e-3
    cell: float = 0.005


def footprint_radius(sensor_positions: np.ndarray) -> float:
    """Radius (m) of the largest disc centred at the sensors' centroid inside the convex hull
    of their (x, y) in F_p: the surface the beams enclose (35 mm for ACROBOT's 70 mm
    triangle)."""
    from scipy.spatial import ConvexHull

    xy = np.asarray(sensor_positions, dtype=float)[:, :2]
    hull = ConvexHull(xy)
    centre = xy.mean(axis=0)
    return float(np.min(-(hull.equations[:, :2] @ centre + hull.equations[:, 2])))


def coverage_grid(log: RunLog, settings: CoverageSettings, distance_floor_mm: float | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The coverage map: ``(x, y, covered, track)``.

    ``x`` (nx,), ``y`` (ny,) are the cell centres (m) over the rectangle (else over the true
    track ± the footprint), ``covered[j, i]`` whether cell (x_i, y_j) lies within the
    footprint of a tick that followed the surface (true distances, :class:`CoverageSettings`),
    ``track`` (k, 2) the true (x, y) of those ticks.
    """
    s = settings
    t = log["t"]
    phase = log["phase"]
    following = np.isin(phase, (PHASES["path"], PHASES["arrived"])) & (t >= s.path_start_time)
    err = log["dist_err"]
    floor = (abs(float(distance_floor_mm)) * 1e-3
             if distance_floor_mm is not None and np.isfinite(distance_floor_mm) else 0.0)
    with np.errstate(invalid="ignore"):
        good = following & np.isfinite(err) & (np.abs(err) <= floor + s.tolerance)
    xy_all = np.column_stack([log["true_x"], log["true_y"]])
    track = xy_all[good]
    r = s.footprint_radius
    if len(s.rectangle) == 4:
        x0, y0, x1, y1 = s.rectangle
    else:
        pts = xy_all[following] if following.any() else xy_all[:1]
        x0, y0 = pts.min(axis=0) - r
        x1, y1 = pts.max(axis=0) + r
    x = np.arange(x0 + 0.5 * s.cell, x1, s.cell)
    y = np.arange(y0 + 0.5 * s.cell, y1, s.cell)
    covered = np.zeros((y.size, x.size), dtype=bool)
    for chunk in np.array_split(track, max(1, len(track) // 200)):
        if chunk.size == 0:
            continue
        dx = x[None, None, :] - chunk[:, 0, None, None]
        dy = y[None, :, None] - chunk[:, 1, None, None]
        covered |= ((dx * dx + dy * dy) <= r * r).any(axis=0)
    return x, y, covered, track


def coverage_metrics(log: RunLog, settings: CoverageSettings,
                     distance_floor_mm: float | None = None) -> dict[str, Any]:
    """``coverage_area_m2`` (area of surface, seen from above, that the platform followed
    within the tolerance, from the true distances), ``coverage_fraction`` (of the raster's
    rectangle; NaN without one), ``coverage_tolerance_mm``, ``coverage_footprint_mm``."""
    x, y, covered, _ = coverage_grid(log, settings, distance_floor_mm)
    area = float(covered.sum()) * settings.cell ** 2
    floor = (abs(float(distance_floor_mm))
             if distance_floor_mm is not None and np.isfinite(distance_floor_mm) else 0.0)
    return {"coverage_area_m2": area,
            "coverage_fraction": (float(covered.mean()) if len(settings.rectangle) == 4
                                  and covered.size else float("nan")),
            "coverage_tolerance_mm": floor + settings.tolerance * 1e3,
            "coverage_footprint_mm": settings.footprint_radius * 1e3}
