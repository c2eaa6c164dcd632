"""The surface a run measured: its map from the log, and how good it is against the truth.

:func:`map_from_log` feeds a :class:`~cdprfollow.control.surface_map.SurfaceMap` (belief side)
with what the controller received at each tick, as ``log.csv`` holds it (the inputs the replay
feeds back: distances, their stamps, the winch lengths, the camera's platform pose) and the
sensors the controller used (``sensors_used``). Building it from the log rather than inside the
loop keeps the controller's tick and the log unchanged, and rebuilds the map of any recorded
run; the map sees exactly what the controller saw.

:func:`map_metrics` judges it against the true surface (``surface_map`` in ``metrics.json``):

* ``shape_rms_mm``, ``shape_max_mm`` — point-to-surface distances after the rigid
  registration of :func:`register` (the map's shape, whatever its placement);
* ``placement_rms_mm``, ``placement_max_mm``, ``placement_offset_mm`` — distance of each
  point to where its reading belongs with the true pose (:func:`true_points`), and their mean
  vector: the absolute placement, which inherits the camera's error;
* ``strip_width_mm``, ``strip_length_mm`` — the covered strip's extent across and along the
  path (horizontal principal axes of the points);
* ``points``, ``registration_rotation_deg`` (the registration's rotation; its translation is
  left out: along a surface invariant in one direction it is not determined),
  ``sigma_local_median_mm``, ``sigma_median_mm``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from cdprfollow.control.surface_map import MapPoints, SurfaceMap, SurfaceMapConfig, \
    interpolate_poses
from cdprfollow.errors import CdprFollowError
from cdprfollow.model import spatial
from cdprfollow.study.ply import write_ply

if TYPE_CHECKING:
    from pathlib import Path

    from cdprfollow.model.cdpr import Cdpr
    from cdprfollow.sim.sensors.distance import DistanceSensorArray
    from cdprfollow.sim.surfaces import Surface
    from cdprfollow.study.build import Experiment
    from cdprfollow.study.log import RunLog

Array = NDArray[np.float64]

PLY_NAME = "surface_points.ply"
"""The map's file in a run's directory."""


def _poses(log: RunLog, prefix: str) -> Array:
    """(k, 4, 4) poses of the log's ``<prefix>_x … <prefix>_qz`` columns (NaN rows kept)."""
    p = np.column_stack([log[f"{prefix}_{k}"] for k in "xyz"])
    q = np.column_stack([log[f"{prefix}_q{k}"] for k in "wxyz"])
    out = np.full((p.shape[0], 4, 4), np.nan)
    ok = np.all(np.isfinite(q), axis=1) & np.all(np.isfinite(p), axis=1)
    out[:, 3, :] = [0.0, 0.0, 0.0, 1.0]
    if ok.any():
        out[ok, :3, :3] = Rotation.from_quat(q[ok][:, [1, 2, 3, 0]]).as_matrix()
        out[ok, :3, 3] = p[ok]
    return out


def map_config(exp: Experiment) -> SurfaceMapConfig:
    """The map's uncertainties from the scenario: the sensors' combined σ_d and cone."""
    sc = exp.scenario.sensors
    sd = math.sqrt(sc.calibration_std ** 2 + sc.noise_std ** 2 + sc.quantum ** 2 / 12.0)
    cone = math.radians(sc.cone_half_angle_deg) if sc.kind == "ultrasonic" else 0.0
    return SurfaceMapConfig(distance_std=sd, cone_half_angle=cone)


def map_from_log(log: RunLog, robot: Cdpr, sensor_positions: Array,
                 config: SurfaceMapConfig | None = None) -> MapPoints:
    """The map of a run from what its controller received (see the module docstring).

    Args:
        log: the run's log.
        robot: the controller's nominal robot.
        sensor_positions: the controller's nominal sensor layout, (n, 3) in F_p.
        config: the map's uncertainties.
    """
    smap = SurfaceMap(robot, sensor_positions, config=config)
    n = sensor_positions.shape[0]
    t = log["t"]
    dist, stamps, winch = log["s"], log["stamp_s"], log["meas_winch"]
    used = log["sensors_used"]
    cams = _poses(log, "cam")
    cam_stamps = log["stamp_mp"]
    bits = 1 << np.arange(n)
    for k in range(t.size):
        if not np.isfinite(used[k]):
            continue
        mask = (int(used[k]) & bits) != 0
        cam = cams[k] if np.isfinite(cams[k]).all() else None
        stamp = float(cam_stamps[k]) if np.isfinite(cam_stamps[k]) else None
        smap.observe(float(t[k]), dist[k], stamps[k], mask, winch[k], cam, stamp)
    return smap.points()


def experiment_map(exp: Experiment, log: RunLog) -> MapPoints:
    """:func:`map_from_log` with the experiment's controller model and layout."""
    c = exp.controller
    return map_from_log(log, c.robot, c.sensor_positions, map_config(exp))


def _signed_distance(surface: Surface, q: Array) -> Array:
    """Signed distance (m, + above) of points to a height field, first order:
    (z − h) / √(1 + |∇h|²); NaN where the surface is not defined."""
    h = surface.height(q[:, 0], q[:, 1])
    g = surface.gradient(q[:, 0], q[:, 1])
    with np.errstate(invalid="ignore"):
        d = (q[:, 2] - h) / np.sqrt(1.0 + np.sum(g ** 2, axis=-1))
    return np.where(np.isfinite(d), d, np.nan)


def point_to_surface(surface: Surface, q: Array) -> Array:
    """Distance (m) of each point to its closest point on the surface (NaN: none)."""
    cp = surface.closest_points(q)
    return np.linalg.norm(q - cp, axis=1)


def _robust_cost(surface: Surface, q: Array, scale: float) -> float:
    """The soft-L1 cost Σ 2 s² (√(1 + (d/s)²) − 1) (m²) of the points' exact distances to the
    surface (:func:`point_to_surface`); a point without a closest point counts as 1 m away,
    so that moving points off the surface's domain never pays."""
    d = point_to_surface(surface, q)
    d = np.where(np.isfinite(d), d, 1.0)
    return float(np.sum(2.0 * scale * scale * (np.sqrt(1.0 + (d / scale) ** 2) - 1.0)))


def register(points: Array, surface: Surface, scale: float = 2e-3, iterations: int = 50
             ) -> tuple[Array, Array]:
    """The rigid transform that best lays the points onto the surface.

    Iteratively reweighted Levenberg–Marquardt on the first-order point-to-surface distances
    (z − h)/√(1 + |∇h|²), with the weights of a soft-L1 loss of scale ``scale`` (m): each step
    solves for a small rotation about the points' centroid and a translation, whose Jacobian
    rows are ((q − c) × n, n) with n the surface's unit normal (the rotation columns scaled by
    the points' spread, so that every column is in metres); from the identity, until a step
    is below 1e-10 m.

    A surface with a symmetry does not determine every rigid motion (a plane: its two slides
    and the turn about its normal; a cylinder: the turn about its axis; the default scene: the
    slide along its crease). In those directions the linearised problem is flat to first
    order only, and a Gauss–Newton step along them may be huge: the damping μ (raised ×4
    when a step does not lower the soft-L1 cost of the *exact* point-to-surface distances,
    lowered ÷3 when it does) keeps steps where the model holds. A point off the surface's
    domain (off a cylinder's strip) counts as 1 m away, so leaving the domain never pays.

    Returns:
        (T, moved points): T (4×4) maps the map's points onto the surface.
    """
    q = np.array(points, dtype=float)
    total = np.eye(4)
    cost = _robust_cost(surface, q, scale)
    mu = -1.0
    for _ in range(iterations):
        c = np.mean(q, axis=0)
        r = _signed_distance(surface, q)
        ok = np.isfinite(r)
        if ok.sum() < 6:
            break
        g = surface.gradient(q[ok, 0], q[ok, 1])
        n = np.column_stack([-g, np.ones(g.shape[0])])
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        spread = max(float(np.sqrt(np.mean(np.sum((q[ok] - c) ** 2, axis=1)))), 1e-9)
        w = np.sqrt(1.0 / np.sqrt(1.0 + (r[ok] / scale) ** 2))
        u, sv, vt = np.linalg.svd(w[:, None] * np.hstack([np.cross(q[ok] - c, n) / spread, n]),
                                  full_matrices=False)
        b = u.T @ (-w * r[ok])
        if mu < 0.0:
            mu = 1e-6 * float(sv[0]) ** 2
        for _attempt in range(40):
            delta = vt.T @ (sv * b / (sv * sv + mu))
            delta[:3] /= spread
            rot = spatial.so3_exp(delta[:3])
            step = spatial.make_pose(rot, c + delta[3:] - rot @ c)
            trial = q @ rot.T + step[:3, 3]
            trial_cost = _robust_cost(surface, trial, scale)
            if trial_cost <= cost:
                mu /= 3.0
                break
            mu *= 4.0
        else:
            break  # no step lowers the cost: at the minimum to round-off
        q, cost = trial, trial_cost
        total = step @ total
        if np.linalg.norm(delta[3:]) + np.linalg.norm(delta[:3]) * 0.1 < 1e-10:
            break
    return total, q


def true_points(log: RunLog, sensors: DistanceSensorArray, smap: MapPoints) -> Array:
    """Where each map point belongs with the true pose: its reading laid along its sensor's
    true beam from the true pose at the reading's stamp, (k, 3) (NaN: no true pose). The map
    point minus this is the error of the pose that placed it (encoder motion and anchoring),
    the reading's own error left out (it belongs to the shape)."""
    t = log["t"]
    true = _poses(log, "true")
    ok = np.all(np.isfinite(true.reshape(len(t), -1)), axis=1)
    out = np.full((len(smap), 3), np.nan)
    if not ok.any() or not len(smap):
        return out
    poses = interpolate_poses(t[ok], true[ok], smap.time)
    local = sensors.positions[smap.sensor] + smap.distance[:, None] * sensors.axis[None, :]
    return np.einsum("kij,kj->ki", poses[:, :3, :3], local) + poses[:, :3, 3]


def map_metrics(smap: MapPoints, surface: Surface, truth: Array | None = None
                ) -> dict[str, Any]:
    """How good the map is against the true surface (see the module docstring).

    Args:
        smap: the map.
        surface: the true surface.
        truth: the true point of each map point (:func:`true_points`), for the placement
            error; None: left out.
    """
    nan = float("nan")
    out: dict[str, Any] = {"points": len(smap)}
    if len(smap) < 10:
        out.update(shape_rms_mm=nan, shape_max_mm=nan, placement_rms_mm=nan,
                   placement_max_mm=nan, strip_width_mm=nan, strip_length_mm=nan)
        return out
    T, moved = register(smap.points, surface)
    d = point_to_surface(surface, moved)
    d = d[np.isfinite(d)]
    out["shape_rms_mm"] = float(np.sqrt(np.mean(d ** 2)) * 1e3) if d.size else nan
    out["shape_max_mm"] = float(np.max(d) * 1e3) if d.size else nan
    out["registration_rotation_deg"] = float(np.degrees(np.linalg.norm(
        spatial.so3_log(T[:3, :3]))))
    if truth is not None:
        err = smap.points - truth
        good = np.all(np.isfinite(err), axis=1)
        e = np.linalg.norm(err[good], axis=1)
        out["placement_rms_mm"] = float(np.sqrt(np.mean(e ** 2)) * 1e3) if e.size else nan
        out["placement_max_mm"] = float(np.max(e) * 1e3) if e.size else nan
        out["placement_offset_mm"] = ([float(v) for v in np.mean(err[good], axis=0) * 1e3]
                                      if e.size else [nan, nan, nan])
    xy = smap.points[:, :2] - np.mean(smap.points[:, :2], axis=0)
    _, _, vt = np.linalg.svd(xy, full_matrices=False)
    along, across = xy @ vt[0], xy @ vt[1]
    out["strip_length_mm"] = float(np.ptp(along) * 1e3)
    out["strip_width_mm"] = float(np.ptp(across) * 1e3)
    out["sigma_local_median_mm"] = float(np.median(smap.sigma_local) * 1e3)
    out["sigma_median_mm"] = float(np.median(smap.sigma) * 1e3)
    return out


def experiment_map_metrics(exp: Experiment, log: RunLog) -> tuple[MapPoints, dict[str, Any]]:
    """The map of a finished run and its metrics against the run's truth."""
    smap = experiment_map(exp, log)
    w = exp.world
    truth = true_points(log, w.sensors, smap) if len(smap) else None
    return smap, map_metrics(smap, w.surface, truth)


def write_map(path: Path, smap: MapPoints) -> None:
    """Write the map as an ASCII PLY: x y z (m, F_w), ``sigma`` and ``sigma_local`` (m, 1 σ),
    ``sensor`` (1-based), ``t`` (s, when the reading was measured)."""
    write_ply(path, smap.points,
              {"sigma": smap.sigma, "sigma_local": smap.sigma_local,
               "sensor": smap.sensor + 1, "t": smap.time},
              comments=("cdpr-follow surface map: points in F_w (m)",
                        "sigma: absolute 1-sigma (m); sigma_local: shape 1-sigma (m)"))


def run_map(exp: Experiment, log: RunLog) -> tuple[MapPoints | None, dict[str, Any]]:
    """:func:`experiment_map_metrics` for a run's outputs: never raises on a finished run's log
    (a map that cannot be built is None, and its metrics say why under ``unavailable``)."""
    try:
        with np.errstate(all="ignore"):
            return experiment_map_metrics(exp, log)
    except (CdprFollowError, ValueError, np.linalg.LinAlgError) as exc:
        return None, {"points": 0, "unavailable": f"the map could not be built ({exc})"}
