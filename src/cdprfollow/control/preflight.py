"""Pre-flight check of a planned path: tensions within limits at every waypoint.

The path is planned from the camera's estimates (the platform's position and the target tag),
so the flown line can be off by the camera's error. Before the platform moves, every waypoint
of the straight line is checked, together with the poses displaced by ± ``position_margin``
along each axis of F_w, for a balancing tension distribution within
``[tension_min + tension_margin, tension_max − tension_margin]`` (the linear program of
:meth:`cdprfollow.model.cdpr.Cdpr.tension_feasibility`, here solved for every pose at once by
vertex enumeration, :func:`cdprfollow.model.cdpr.vertex_tension_margins`). The run-time tension
monitor of the controller covers what this cannot see (the true surface, the true robot).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cdprfollow.model import spatial
from cdprfollow.model.cdpr import Cdpr, TensionFeasibility, vertex_tension_margins
from cdprfollow.errors import InfeasibleError, ModelError


@dataclass(frozen=True)
class PreflightResult:
    """Outcome of :func:`check_line`.

    Attributes:
        feasible: every checked pose has the required margin.
        worst_margin: smallest tension margin found over the checked poses (N).
        checked: number of poses checked.
        message: one line: what was checked, or the first infeasible waypoint and its cables.
    """

    feasible: bool
    worst_margin: float
    checked: int
    message: str


def line_waypoints(start: np.ndarray, goal: np.ndarray, spacing: float) -> np.ndarray:
    """Points (m) every ≤ ``spacing`` along the segment, both ends included, shape (k, 3)."""
    start, goal = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    length = float(np.linalg.norm(goal - start))
    k = max(1, math.ceil(length / spacing))
    return start + np.linspace(0.0, 1.0, k + 1)[:, None] * (goal - start)


def _first_infeasible(robot: Cdpr, poses: list[np.ndarray], tension_margin: float
                      ) -> tuple[float, tuple[int, TensionFeasibility] | None]:
    """The worst tension margin (N) over ``poses`` up to the first infeasible one, and that
    pose's index and :meth:`~cdprfollow.model.cdpr.Cdpr.tension_feasibility` result (None:
    all feasible). Every pose at once by vertex enumeration; the LP only where that cannot decide
    or finds the margin short."""
    fast = vertex_tension_margins(np.array([robot.jacobian(T) for T in poses]),
                                  np.array([robot.gravity_wrench(T) for T in poses]),
                                  robot.tension_min, robot.tension_max)
    margins = fast[0] if fast is not None else np.full(len(poses), np.nan)
    worst = math.inf
    for index, pose in enumerate(poses):
        if math.isfinite(margins[index]) and margins[index] >= tension_margin - 1e-9:
            worst = min(worst, float(margins[index]))
            continue
        res = robot.tension_feasibility(pose, margin=tension_margin)
        worst = min(worst, res.margin)
        if not res.feasible:
            return worst, (index, res)
    return worst, None


def _shortfall(margin: float, required: float) -> str:
    """What an infeasible pose lacks, in words."""
    return ("no balancing tensions (singular pose)" if not math.isfinite(margin)
            else f"best margin {margin:.2f} N < {required:g} N")


def check_line(robot: Cdpr, start: np.ndarray, goal: np.ndarray, rotation: np.ndarray, *,
               tension_margin: float, position_margin: float = 0.1,
               spacing: float = 0.1) -> PreflightResult:
    """Check that the straight line from ``start`` to ``goal`` stays wrench-feasible.

    Args:
        robot: the nominal robot model.
        start: first waypoint position in F_w (m).
        goal: last waypoint position in F_w (m), s* above the target tag.
        rotation: platform orientation ʷR_p along the line.
        tension_margin: required margin to the tension limits (N).
        position_margin: each waypoint is also checked displaced by ± this along x_w, y_w
            and z_w (m): the camera's position error.
        spacing: largest distance between checked waypoints (m).

    Returns:
        :class:`PreflightResult`; infeasible at the first waypoint (from the start) where a
        checked pose lacks the margin, naming the cables at the binding limit.
    """
    if not (math.isfinite(spacing) and spacing > 0.0):
        raise ModelError(f"check_line: spacing must be a finite value > 0 (m), got {spacing!r}")
    if not (math.isfinite(position_margin) and position_margin >= 0.0):
        raise ModelError(f"check_line: position_margin must be finite and ≥ 0 (m), "
                         f"got {position_margin!r}")
    offsets = [np.zeros(3)]
    if position_margin > 0.0:
        offsets += [sign * position_margin * axis for axis in np.eye(3) for sign in (1.0, -1.0)]
    points = line_waypoints(start, goal, spacing)
    poses = [spatial.make_pose(rotation, p + d) for p in points for d in offsets]
    worst, failed = _first_infeasible(robot, poses, tension_margin)
    checked = len(poses) if failed is None else failed[0] + 1
    if failed is not None:
        index, res = failed
        k, j = divmod(index, len(offsets))
        d = offsets[j]
        p = points[k]
        cables = _binding_cables(robot, res.tensions, res.margin)
        where = "" if not d.any() else (f" displaced by ({d[0] * 1e3:+.0f}, "
                                         f"{d[1] * 1e3:+.0f}, {d[2] * 1e3:+.0f}) mm")
        margin = _shortfall(res.margin, tension_margin)
        return PreflightResult(
            False, worst, checked,
            f"waypoint {k + 1} of {len(points)} at ({p[0]:.3f}, {p[1]:.3f}, "
            f"{p[2]:.3f}) m{where}: {margin}; binding cables {cables}")
    return PreflightResult(True, worst, checked,
                           f"{len(points)} waypoints × {len(offsets)} poses feasible, worst "
                           f"margin {worst:.2f} N (required {tension_margin:g} N, position "
                           f"margin ±{position_margin * 1e3:.0f} mm)")


def require_line(robot: Cdpr, start: np.ndarray, goal: np.ndarray, rotation: np.ndarray,
                 **kwargs: float) -> PreflightResult:
    """:func:`check_line`, raising :class:`InfeasibleError` with its message when infeasible."""
    res = check_line(robot, start, goal, rotation, **kwargs)
    if not res.feasible:
        raise InfeasibleError(f"pre-flight: {res.message}")
    return res


def _binding_cables(robot: Cdpr, tensions: np.ndarray, margin: float) -> str:
    """1-based indices of the cables at the LP's binding limit, as ``"2, 7 (low)"``."""
    t = np.asarray(tensions, dtype=float)
    if not math.isfinite(margin):
        low = np.flatnonzero(t < robot.tension_min + 1e-6)
        high = np.flatnonzero(t > robot.tension_max - 1e-6)
    else:
        low = np.flatnonzero(t <= robot.tension_min + margin + 1e-6)
        high = np.flatnonzero(t >= robot.tension_max - margin - 1e-6)
    parts = []
    if low.size:
        parts.append(", ".join(str(i + 1) for i in low) + " (low)")
    if high.size:
        parts.append(", ".join(str(i + 1) for i in high) + " (high)")
    return "; ".join(parts) if parts else "none identified"


def check_path(robot: Cdpr, vertices: np.ndarray, rotation: np.ndarray, *,
               tension_margin: float, position_margin: float = 0.1,
               spacing: float = 0.1) -> PreflightResult:
    """:func:`check_line` on each segment of a path through ``vertices`` (m), shape (k ≥ 2, 3).

    Returns:
        :class:`PreflightResult` over every segment (worst margin, poses checked); infeasible
        at the first segment that is, its message prefixed with ``segment i of n``.
    """
    pts = np.asarray(vertices, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 2:
        raise ModelError(f"check_path: vertices must be ≥ 2 points (m) of shape (k, 3), got "
                         f"shape {pts.shape}")
    n = pts.shape[0] - 1
    if n == 1:
        return check_line(robot, pts[0], pts[1], rotation, tension_margin=tension_margin,
                          position_margin=position_margin, spacing=spacing)
    worst, checked = math.inf, 0
    for i in range(n):
        res = check_line(robot, pts[i], pts[i + 1], rotation, tension_margin=tension_margin,
                         position_margin=position_margin, spacing=spacing)
        worst, checked = min(worst, res.worst_margin), checked + res.checked
        if not res.feasible:
            return PreflightResult(False, worst, checked,
                                   f"segment {i + 1} of {n}: {res.message}")
    return PreflightResult(True, worst, checked,
                           f"{n} segments, {checked} poses feasible, worst margin {worst:.2f} N "
                           f"(required {tension_margin:g} N, position margin "
                           f"±{position_margin * 1e3:.0f} mm)")

def check_orientations(robot: Cdpr, start: np.ndarray, goal: np.ndarray,
                       rotations: list[np.ndarray] | tuple[np.ndarray, ...], *,
                       tension_margin: float, rotation_margin: float = math.radians(5.0),
                       spacing: float = 0.1) -> PreflightResult:
    """Check the line at every orientation the platform may take on it.

    The platform follows the surface, parallel to it, so along the line it takes the
    orientations of the surface under it — not only the goal's, which :func:`check_line`
    checks. Before the run, what is known of them are the tags' (the start's and the target's
    ʷR_p* of :func:`~cdprfollow.control.trajectory.target_pose_from_tag`); a crease between
    them is crossed with one or the other, a curved panel in between. Every waypoint is
    checked at each given rotation and at each tilted by ± ``rotation_margin`` about its x_p
    and y_p (the camera's rotation error and the surface between the tags; 5° by default).

    Args:
        robot: the nominal robot model.
        start: first waypoint position in F_w (m).
        goal: last waypoint position in F_w (m).
        rotations: the platform orientations ʷR_p to check (e.g. at the start and the goal).
        tension_margin: required margin to the tension limits (N).
        rotation_margin: tilt (rad) each rotation is also checked at, about x_p and y_p.
        spacing: largest distance between checked waypoints (m).

    Returns:
        :class:`PreflightResult`; infeasible at the first waypoint where a checked
        orientation lacks the margin, naming the tilt and the binding cables.
    """
    if not (math.isfinite(rotation_margin) and rotation_margin >= 0.0):
        raise ModelError(f"check_orientations: rotation_margin must be finite and ≥ 0 (rad), "
                         f"got {rotation_margin!r}")
    if not (math.isfinite(spacing) and spacing > 0.0):
        raise ModelError(f"check_orientations: spacing must be a finite value > 0 (m), got "
                         f"{spacing!r}")
    tilts: list[tuple[str, np.ndarray]] = [("", np.eye(3))]
    if rotation_margin > 0.0:
        tilts += [(f" tilted {sign * math.degrees(rotation_margin):+.0f}° about {name}_p",
                   spatial.rotation_about(axis, sign * rotation_margin))
                  for name, axis in (("x", [1.0, 0.0, 0.0]), ("y", [0.0, 1.0, 0.0]))
                  for sign in (1.0, -1.0)]
    orientations = [(f"orientation {j + 1}{label}", np.asarray(r, dtype=float) @ tilt)
                    for j, r in enumerate(rotations) for label, tilt in tilts]
    points = line_waypoints(start, goal, spacing)
    poses = [spatial.make_pose(r, p) for p in points for _, r in orientations]
    worst, failed = _first_infeasible(robot, poses, tension_margin)
    if failed is not None:
        index, res = failed
        k, j = divmod(index, len(orientations))
        p = points[k]
        margin = _shortfall(res.margin, tension_margin)
        return PreflightResult(
            False, worst, len(poses),
            f"waypoint {k + 1} of {len(points)} at ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m "
            f"at {orientations[j][0]}: {margin}; binding cables "
            f"{_binding_cables(robot, res.tensions, res.margin)}")
    return PreflightResult(True, worst, len(poses),
                           f"{len(points)} waypoints × {len(orientations)} orientations "
                           f"feasible, worst margin {worst:.2f} N (required "
                           f"{tension_margin:g} N, tilt margin "
                           f"±{math.degrees(rotation_margin):.0f}°)")


def combine(line: PreflightResult, orientations: PreflightResult) -> PreflightResult:
    """One result of :func:`check_line` and :func:`check_orientations`: feasible when both
    are; the message of the first that is not, else both."""
    worst = min(line.worst_margin, orientations.worst_margin)
    checked = line.checked + orientations.checked
    if not line.feasible:
        return PreflightResult(False, worst, checked, line.message)
    if not orientations.feasible:
        return PreflightResult(False, worst, checked, orientations.message)
    return PreflightResult(True, worst, checked, f"{line.message}; {orientations.message}")
