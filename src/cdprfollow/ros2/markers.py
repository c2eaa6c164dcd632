"""What RViz or Foxglove shows of the simulated robot: ``visualization_msgs/MarkerArray``.

The geometry (frame edges, cable colours, the surface mesh) is computed by ROS-free functions;
:func:`marker_array` alone builds the messages (namespaces ``frame``, ``cables``,
``platform``, ``surface``, ``rays``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

PLATFORM_SIZE = (0.18, 0.18, 0.15)
"""The platform box (m), origin at the centre of its bottom face, z_p down."""


def tension_colors(tensions: np.ndarray, low: float, high: float) -> np.ndarray:
    """RGBA per cable: blue at ``low`` N through green to red at ``high`` N; grey for NaN."""
    t = np.asarray(tensions, dtype=float)
    x = np.clip((t - low) / max(high - low, 1e-9), 0.0, 1.0)
    rgba = np.column_stack([np.clip(2 * x - 1, 0, 1), 1 - np.abs(2 * x - 1),
                            np.clip(1 - 2 * x, 0, 1), np.ones_like(x)])
    rgba[~np.isfinite(t)] = (0.5, 0.5, 0.5, 1.0)
    return rgba


def frame_edges(exit_points: np.ndarray) -> np.ndarray:
    """The 12 edges of the box spanned by the exit points, (24, 3) line-list points (m): the
    robot's frame, floor to pulleys."""
    lo = np.min(exit_points, axis=0)
    hi = np.max(exit_points, axis=0)
    lo = np.array([lo[0], lo[1], 0.0])
    corners = np.array([[x, y, z] for z in (lo[2], hi[2]) for y in (lo[1], hi[1])
                        for x in (lo[0], hi[0])])
    edges = [(0, 1), (2, 3), (4, 5), (6, 7), (0, 2), (1, 3), (4, 6), (5, 7),
             (0, 4), (1, 5), (2, 6), (3, 7)]
    return np.array([corners[i] for e in edges for i in e])


def surface_triangles(surface: Any, bounds: tuple[float, float, float, float],
                      n: int = 24) -> np.ndarray:
    """A triangle list (k·3, 3) of the surface's height over an n × n grid of ``bounds``
    (x0, x1, y0, y1, m)."""
    x0, x1, y0, y1 = bounds
    xs, ys = np.meshgrid(np.linspace(x0, x1, n), np.linspace(y0, y1, n))
    zs = np.asarray(surface.height(xs.ravel(), ys.ravel()), dtype=float).reshape(xs.shape)
    p = np.stack([xs, ys, np.where(np.isfinite(zs), zs, 0.0)], axis=-1)
    tri = []
    for i in range(n - 1):
        for j in range(n - 1):
            a, b, c, d = p[i, j], p[i, j + 1], p[i + 1, j], p[i + 1, j + 1]
            tri += [a, b, d, a, d, c]
    return np.array(tri)


def marker_array(scene: dict[str, Any], surface_mesh: np.ndarray | None, frame_id: str,
                 stamp: Any, tension_range: tuple[float, float]) -> Any:
    """The MarkerArray of one scene (:meth:`cdprfollow.ros2.sim_core.SimCore.scene`).

    Args:
        scene: the truth to draw.
        surface_mesh: the surface's triangle list (sent when not None).
        frame_id: F_w's frame id.
        stamp: a ``builtin_interfaces/Time``.
        tension_range: (low, high) N of the cable colours.
    """
    from geometry_msgs.msg import Point
    from std_msgs.msg import ColorRGBA
    from visualization_msgs.msg import Marker, MarkerArray

    from cdprfollow.ros2.conversions import pose_to_numbers

    def marker(ns: str, kind: int, scale: tuple[float, float, float],
               color: tuple[float, float, float, float]) -> Marker:
        m = Marker()
        m.header.frame_id = frame_id
        m.header.stamp = stamp
        m.ns = ns
        m.id = 0
        m.type = kind
        m.action = Marker.ADD
        m.pose.orientation.w = 1.0
        m.scale.x, m.scale.y, m.scale.z = scale
        m.color = ColorRGBA(r=color[0], g=color[1], b=color[2], a=color[3])
        return m

    def points(a: np.ndarray) -> list[Point]:
        return [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in a]

    out = MarkerArray()
    frame = marker("frame", Marker.LINE_LIST, (0.01, 0.0, 0.0), (0.6, 0.6, 0.6, 1.0))
    frame.points = points(frame_edges(scene["exit_points"]))
    out.markers.append(frame)

    cables = marker("cables", Marker.LINE_LIST, (0.004, 0.0, 0.0), (1.0, 1.0, 1.0, 1.0))
    ends = np.empty((2 * len(scene["anchors"]), 3))
    ends[0::2], ends[1::2] = scene["exit_points"], scene["anchors"]
    cables.points = points(ends)
    colors = tension_colors(scene["tensions"], *tension_range)
    cables.colors = [ColorRGBA(r=float(c[0]), g=float(c[1]), b=float(c[2]), a=float(c[3]))
                     for c in np.repeat(colors, 2, axis=0)]
    out.markers.append(cables)

    pose = scene["pose"]
    box = marker("platform", Marker.CUBE, PLATFORM_SIZE, (0.2, 0.4, 0.9, 0.8))
    centre = pose[:3, 3] + pose[:3, :3] @ np.array([0.0, 0.0, -PLATFORM_SIZE[2] / 2])
    (x, y, z), (qx, qy, qz, qw) = pose_to_numbers(pose)
    box.pose.position.x, box.pose.position.y, box.pose.position.z = (float(v) for v in centre)
    box.pose.orientation.x, box.pose.orientation.y = qx, qy
    box.pose.orientation.z, box.pose.orientation.w = qz, qw
    out.markers.append(box)

    rays = marker("rays", Marker.LINE_LIST, (0.003, 0.0, 0.0), (1.0, 0.8, 0.0, 1.0))
    seg = []
    for o, e in zip(scene["beam_origins"], scene["beam_ends"]):
        if np.isfinite(e).all():
            seg += [o, e]
    rays.points = points(np.array(seg)) if seg else []
    out.markers.append(rays)

    if surface_mesh is not None:
        surf = marker("surface", Marker.TRIANGLE_LIST, (1.0, 1.0, 1.0), (0.7, 0.7, 0.65, 0.9))
        surf.points = points(surface_mesh)
        out.markers.append(surf)
    return out
