"""The upper envelope of surfaces (a floor meeting a panel in a crease), and the built-in
fuselage scene (paper §III-A)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cdprfollow.errors import ModelError
from cdprfollow.sim.surfaces.analytic import CylinderPatch, Plane
from cdprfollow.sim.surfaces.base import Array, MujocoGeom, Surface, _as_xy


# --------------------------------------------------------------------------------------------
# composite
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Composite(Surface):
    """Upper envelope ``h = max_k h_k`` of height fields (e.g. a floor meeting a panel).

    Where two members cross, the envelope has a crease. Member queries:

    * **height** is the maximum; **gradient, Hessian, normal, curvature** come from the member
      on top at each (x, y) (the first one listed on an exact tie, i.e. on the crease itself).
    * **ray_cast** is the minimum over members of each member's first hit. This is exact for an
      upper envelope when the ray starts above it: above the envelope means above every member
      (``z > max_k h_k``), so until the ray first meets the envelope it is above every member
      and meets none of them; at that distance it meets the member that is on top there. Hence
      the first hit on the envelope is the earliest of the members' first hits. (It would not
      hold for a ray starting below the envelope, inside the material.)
    * **closest_points** is the nearest, over members, of the members' closest points that lie
      on the envelope (not under another member, within 1e-9 m). For a point in the free space
      this is exact whenever each member returns its global nearest point: the free space is
      the intersection of the members' free spaces, so the distance to the material (their
      union) is the smallest of the distances to each member, and the nearer foot cannot be
      under another member (the segment to it would cross that member first, nearer still).
      An upper envelope only has concave creases (a maximum kinks upwards), so there is no
      ridge to miss. The on-envelope filter guards against members whose answer is only a local
      one (the height map's Newton iterations); near creases this is good enough, not exact.
      When no member's foot is on the envelope (a query under it, inside the material), the
      nearest foot is moved vertically onto the envelope.

    Attributes:
        surfaces: the members (at least one), as a tuple.
    """

    surfaces: tuple[Surface, ...]

    def __init__(self, surfaces: Sequence[Surface]):
        try:
            members = tuple(surfaces)
        except TypeError as exc:
            raise ModelError(
                f"Composite: surfaces must be a sequence of Surface objects, got {surfaces!r}"
            ) from exc
        if not members:
            raise ModelError("Composite: surfaces must hold at least one Surface, got none")
        for i, s in enumerate(members):
            if not isinstance(s, Surface):
                raise ModelError(
                    f"Composite: surfaces[{i}] must be a Surface, got {type(s).__name__}"
                )
        object.__setattr__(self, "surfaces", members)

    def mujoco_geoms(self, bounds: tuple[float, float, float, float]) -> list[MujocoGeom]:
        """Each member's geoms, in order: MuJoCo's collisions and rays meet the upper one."""
        return [g for s in self.surfaces for g in s.mujoco_geoms(bounds)]

    def _heights(self, x: Array, y: Array) -> Array:
        return np.stack([s._height(x, y) for s in self.surfaces])

    def _height(self, x: Array, y: Array) -> Array:
        return np.max(self._heights(x, y), axis=0)

    def top_member(self, x: ArrayLike, y: ArrayLike) -> NDArray[np.intp]:
        """Index (into :attr:`surfaces`) of the member on top at each (x, y) (m)."""
        xa, ya = _as_xy(x, y)
        return np.argmax(self._heights(xa, ya), axis=0)

    def _pick(self, x: Array, y: Array, values: list[Array]) -> Array:
        top = np.argmax(self._heights(x, y), axis=0)
        stacked = np.stack(values)
        idx = top.reshape((1,) + top.shape + (1,) * (stacked.ndim - 1 - top.ndim))
        return np.take_along_axis(stacked, idx, axis=0)[0]

    def _gradient(self, x: Array, y: Array) -> Array:
        return self._pick(x, y, [s._gradient(x, y) for s in self.surfaces])

    def _hessian(self, x: Array, y: Array) -> Array:
        return self._pick(x, y, [s._hessian(x, y) for s in self.surfaces])

    def _normal(self, x: Array, y: Array) -> Array:
        return self._pick(x, y, [s._normal(x, y) for s in self.surfaces])

    def _curvature(self, x: Array, y: Array) -> Array:
        return self._pick(x, y, [s._curvature(x, y) for s in self.surfaces])

    def _ray_cast(self, o: Array, d: Array, max_range: float) -> Array:
        t = self.surfaces[0]._ray_cast(o, d, max_range)
        for s in self.surfaces[1:]:
            t = np.minimum(t, s._ray_cast(o, d, max_range))
        return t

    def _closest_points(self, q: Array) -> Array:
        members = self.surfaces
        if len(members) == 1:
            return members[0]._closest_points(q)
        feet = np.stack([s._closest_points(q) for s in members])  # (k, n, 3)
        diff = feet - q
        dist = np.sqrt(np.vecdot(diff, diff))  # nan for missing feet
        fx, fy, fz = feet[..., 0], feet[..., 1], feet[..., 2]
        env = members[0]._height(fx, fy)
        for s in members[1:]:
            env = np.maximum(env, s._height(fx, fy))
        # On the envelope: no member above the foot (nan comparisons are False).
        on_top = fz >= env - 1e-9
        k = np.argmin(np.where(on_top, dist, np.inf), axis=0)
        cols = np.arange(q.shape[0])
        out = feet[k, cols]
        lost = ~on_top[k, cols]
        if np.any(lost):
            # No member's foot on the envelope (a query inside the material, or a member whose
            # answer is only local): lift the nearest foot vertically onto the envelope.
            k_any = np.argmin(np.where(np.isnan(dist), np.inf, dist), axis=0)
            lifted = feet[k_any[lost], cols[lost]]
            lifted[:, 2] = self._height(lifted[:, 0], lifted[:, 1])
            out[lost] = lifted
            out[~np.isfinite(out).all(axis=1)] = np.nan
        return out


# --------------------------------------------------------------------------------------------
# the built-in scene
# --------------------------------------------------------------------------------------------


def fuselage_scene(
    crease_y: float = 0.55, radius: float = 1.0, crease_slope_deg: float = 25.0
) -> Composite:
    """Floor plus a convex fuselage panel: the scene of the built-in experiment (paper §III-A).

    The paper gives no dimensions; this is a plausible, documented choice. The floor is the
    plane ``z = 0``. The panel is the upper half of a cylinder of radius ``radius`` whose axis
    runs along ``x_w``; it meets the floor in a straight crease along ``y = crease_y`` and rises
    for ``y > crease_y``, making the angle ``crease_slope_deg`` with the floor there (the "steep
    change of curvature between two surfaces"). From these, the axis lies at
    ``y = crease_y + R sin(slope)``, ``z = −R cos(slope)`` (below the floor), the panel's top is
    ``R (1 − cos(slope))`` above the floor at the axis' y, and the panel sinks back under the
    floor at ``y = crease_y + 2 R sin(slope)`` (1.40 m with the defaults, outside the 1.2 m
    ACROBOT cell).

    Args:
        crease_y: y of the crease line in F_w (m).
        radius: panel radius of curvature (m), > 0; 1 m is the "small curvature" of the paper.
        crease_slope_deg: angle between panel and floor at the crease (degrees), in (0, 90).

    Returns:
        ``Composite((floor, panel))``: member 0 is the floor, member 1 the panel.
    """
    try:
        cy, r, slope_deg = float(crease_y), float(radius), float(crease_slope_deg)
    except (TypeError, ValueError) as exc:
        raise ModelError(
            "fuselage_scene: crease_y (m), radius (m) and crease_slope_deg (deg) must be numbers, "
            f"got {crease_y!r}, {radius!r}, {crease_slope_deg!r}"
        ) from exc
    if not np.isfinite(cy):
        raise ModelError(f"fuselage_scene: crease_y must be finite (m), got {crease_y!r}")
    if not (np.isfinite(r) and r > 0.0):
        raise ModelError(f"fuselage_scene: radius must be finite and > 0 (m), got {radius!r}")
    if not 0.0 < slope_deg < 90.0:
        raise ModelError(
            f"fuselage_scene: crease_slope_deg must be in (0, 90) degrees, got {crease_slope_deg!r}"
        )
    slope = np.deg2rad(slope_deg)
    floor = Plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0))
    panel = CylinderPatch(
        axis_point=(0.0, cy + r * np.sin(slope), -r * np.cos(slope)),
        axis_direction=(1.0, 0.0, 0.0),
        radius=r,
        convex=True,
    )
    return Composite((floor, panel))
