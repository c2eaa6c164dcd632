"""The surfaces the platform follows: height fields ``z = h(x, y)`` in the world frame F_w.

These are the *unknown* environment of the paper (§III-A: a floor, then "an unknown piece of
fuselage with a small curvature"): the simulator and the sensor models query them, the
controller never does.

Every surface is a height field over (part of) the horizontal plane of F_w, with the material
below it. Where a surface is not defined (outside a cylinder's strip, outside a height map's
grid) its height is ``-inf``, so that it never wins in a :class:`Composite` (the upper envelope).

Conventions shared by all surfaces:

* lengths in metres, curvatures in 1/m, F_w with z up (docs/design.md §1);
* :meth:`Surface.normal` is the unit *outward* normal (up, away from the material),
  ``(-h_x, -h_y, 1) / ‖·‖`` — the paper's ``n_T`` points the other way (along the beam,
  eq. 1–2), callers flip it when they need it;
* :meth:`Surface.curvature` gives the principal curvatures ``(κ1, κ2)`` with ``κ1 ≥ κ2`` and the
  sign convention "convex-up positive": a hump (a dome, a cylinder seen from outside, the
  fuselage panel lying on the floor) has positive curvature, a trough negative, a plane zero.
  In terms of the shape operator ``I⁻¹ II`` computed with the upward normal, ``κ_i`` are minus
  its eigenvalues: positive where the surface bends away from its outward normal;
* :meth:`Surface.ray_cast` takes unit ray directions and returns the distance (m) along each
  ray to its first meeting with the surface, ``inf`` when there is none within ``max_range``.
  Rays are expected to start above the surface (in the free space, as a sensor does).

Speed (120 rays, numpy 2.4, best of many repeats on a shared machine): ``ray_cast`` costs
about 15 µs on a :class:`Plane`, 30 µs on a :class:`CylinderPatch` and 40 µs on the two-member
:class:`Composite` of :func:`fuselage_scene` — the cost is set by the number of numpy calls,
nearly independent of the number of rays up to a few hundred; a :class:`HeightMap` costs 2–3 ms
(spline evaluations dominate). A :class:`MeshSurface` (a triangle mesh, Embree's ray casts) is
read from STL / OBJ / PLY files by :func:`load_mesh`, a height map from CSV / NPZ / NPY files by
:func:`load_height_map`.
"""

from cdprfollow.sim.surfaces.analytic import CylinderPatch, Plane
from cdprfollow.sim.surfaces.base import MujocoGeom, Surface
from cdprfollow.sim.surfaces.composite import Composite, fuselage_scene
from cdprfollow.sim.surfaces.height_map import HeightMap, load_height_map
from cdprfollow.sim.surfaces.mesh import MeshSurface, load_mesh

__all__ = [
    "Surface",
    "MujocoGeom",
    "Plane",
    "CylinderPatch",
    "Composite",
    "HeightMap",
    "MeshSurface",
    "load_height_map",
    "load_mesh",
    "fuselage_scene",
]
