"""A surface known by a triangle mesh (a CAD model or a scan of the part), ray cast by Embree.

Needs the ``mesh`` extra (``pip install 'cdpr-follow[mesh]'``: trimesh to read STL / OBJ / PLY
files, embreex for Intel's Embree ray engine). Without embreex, trimesh's own numpy ray engine
is used (it needs the ``rtree`` package and is one to two orders of magnitude slower).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cdprfollow.errors import ModelError
from cdprfollow.sim.surfaces.base import Array, Surface

#: Mesh files :func:`load_mesh` reads (by suffix).
MESH_SUFFIXES = (".stl", ".obj", ".ply")


def _import_trimesh() -> Any:
    try:
        import trimesh
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise ModelError("a mesh surface needs trimesh; install it with "
                         "pip install 'cdpr-follow[mesh]'") from exc
    return trimesh


class _EmbreeEngine:
    """First hits of rays on triangles with Embree (float32 internally, centred coordinates)."""

    name = "embree"

    def __init__(self, triangles: Array, centre: Array) -> None:
        from embreex import mesh_construction, rtcore_scene

        self._centre = centre
        self._scene = rtcore_scene.EmbreeScene()
        mesh_construction.TriangleMesh(self._scene, (triangles - centre).astype(np.float32))

    def first_hits(self, o: Array, d: Array) -> NDArray[np.intp]:
        """Index of the first triangle each ray meets, −1 for none."""
        k = self._scene.run((o - self._centre).astype(np.float32), d.astype(np.float32))
        return np.asarray(k, dtype=np.intp)


class _TrimeshEngine:
    """First hits with trimesh's numpy ray engine (the fallback when embreex is missing)."""

    name = "trimesh"

    def __init__(self, mesh: Any) -> None:
        from trimesh.ray.ray_triangle import RayMeshIntersector

        self._ray = RayMeshIntersector(mesh)

    def first_hits(self, o: Array, d: Array) -> NDArray[np.intp]:
        return np.asarray(self._ray.intersects_first(o, d), dtype=np.intp)


def load_mesh(path: str | Path, scale: float = 1.0,
              offset: ArrayLike = (0.0, 0.0, 0.0)) -> MeshSurface:
    """Read an STL / OBJ / PLY file into a :class:`MeshSurface`.

    Args:
        path: the mesh file.
        scale: factor from the file's units to metres (0.001 for a CAD model in mm).
        offset: translation (m) added after scaling, F_w.

    Raises:
        ModelError: a missing or unreadable file, not a triangle mesh, or no triangles.
    """
    p = Path(path)
    if not p.is_file():
        raise ModelError(f"mesh file {str(p)!r} does not exist")
    if p.suffix.lower() not in MESH_SUFFIXES:
        raise ModelError(f"mesh file {str(p)!r}: expected an .stl, .obj or .ply file")
    trimesh = _import_trimesh()
    try:
        loaded = trimesh.load(str(p), force="mesh", process=True)
    except Exception as exc:  # trimesh raises many kinds on a corrupt file
        raise ModelError(f"mesh file {str(p)!r} is not a readable mesh "
                         f"({type(exc).__name__}: {' '.join(str(exc).split())[:80]})") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise ModelError(f"mesh file {str(p)!r} holds no triangles")
    vertices = np.asarray(loaded.vertices, dtype=float) * float(scale) + np.asarray(offset,
                                                                                    dtype=float)
    return MeshSurface(vertices, np.asarray(loaded.faces))


@dataclass(frozen=True, eq=False, repr=False)
class MeshSurface(Surface):
    """The upper side of a triangle mesh, seen as a height field ``z = h(x, y)``.

    * **height**: where a vertical ray cast down from above the mesh first meets it; ``-inf``
      where it meets nothing (outside the mesh's footprint).
    * **gradient, normal**: of the triangle on top at (x, y) (its face normal, turned up);
      **Hessian, curvature**: 0 (flat facets; the curvature of the part shows as the turn of
      the normal from one facet to the next).
    * **ray_cast**: the first triangle met (Embree, or trimesh's ray engine without embreex);
      the distance is recomputed in float64 on that triangle's plane.
    * **closest_points**: exact nearest point over the triangles whose centroid can hold it
      (a k-d tree of the vertices bounds the distance, one of the centroids selects the
      candidates).

    Attributes:
        vertices: vertex positions in F_w (m), shape ``(n, 3)``.
        faces: vertex indices of each triangle, shape ``(m, 3)``.
        engine: name of the ray engine (``"embree"`` or ``"trimesh"``).
    """

    vertices: Array
    faces: NDArray[np.intp]
    engine: str = field(init=False)
    _tri: Array = field(init=False, repr=False)
    _n: Array = field(init=False, repr=False)
    _ray: Any = field(init=False, repr=False)
    _offset: Array = field(init=False, repr=False)
    _top: float = field(init=False, repr=False)
    _vtree: Any = field(init=False, repr=False)
    _ctree: Any = field(init=False, repr=False)
    _reach: float = field(init=False, repr=False)

    def __init__(self, vertices: ArrayLike, faces: ArrayLike) -> None:
        v = np.array(vertices, dtype=float)
        f = np.array(faces, dtype=np.intp)
        if v.ndim != 2 or v.shape[1] != 3 or not np.all(np.isfinite(v)):
            raise ModelError(f"MeshSurface: vertices must be finite, shape (n, 3), got {v.shape}")
        if f.ndim != 2 or f.shape[1] != 3 or f.shape[0] == 0:
            raise ModelError(f"MeshSurface: faces must have shape (m, 3), m ≥ 1, got {f.shape}")
        if f.min() < 0 or f.max() >= v.shape[0]:
            raise ModelError("MeshSurface: faces index vertices that do not exist")
        tri = v[f]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        norm = np.linalg.norm(n, axis=1)
        keep = norm > 0.0
        if not keep.any():
            raise ModelError("MeshSurface: every triangle is degenerate (zero area)")
        f, tri, n = f[keep], tri[keep], n[keep] / norm[keep, None]
        n = np.where(n[:, 2:3] < 0.0, -n, n)  # outward = up, as every surface here
        centre = 0.5 * (v.min(axis=0) + v.max(axis=0))
        try:
            ray: Any = _EmbreeEngine(tri, centre)
        except ImportError:  # pragma: no cover - depends on the installation
            trimesh = _import_trimesh()
            ray = _TrimeshEngine(trimesh.Trimesh(v, f, process=False))
        from scipy.spatial import cKDTree

        centroids = tri.mean(axis=1)
        reach = float(np.linalg.norm(tri - centroids[:, None], axis=2).max())
        for arr in (v, f, tri, n):
            arr.setflags(write=False)
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "faces", f)
        object.__setattr__(self, "engine", ray.name)
        object.__setattr__(self, "_tri", tri)
        object.__setattr__(self, "_n", n)
        object.__setattr__(self, "_ray", ray)
        offset = np.vecdot(n, tri[:, 0])
        offset.setflags(write=False)
        object.__setattr__(self, "_offset", offset)
        object.__setattr__(self, "_top", float(v[:, 2].max()) + 1.0)
        object.__setattr__(self, "_vtree", cKDTree(v))
        object.__setattr__(self, "_ctree", cKDTree(centroids))
        object.__setattr__(self, "_reach", reach)

    def __repr__(self) -> str:
        lo, hi = self.vertices.min(axis=0), self.vertices.max(axis=0)
        return (f"MeshSurface({self.faces.shape[0]} triangles, x ∈ [{lo[0]:g}, {hi[0]:g}] m, "
                f"y ∈ [{lo[1]:g}, {hi[1]:g}] m, z ∈ [{lo[2]:g}, {hi[2]:g}] m, {self.engine})")

    # ---- kernels -------------------------------------------------------------------------

    def _hits(self, o: Array, d: Array) -> tuple[Array, NDArray[np.intp]]:
        """Distance along each ray (inf: no hit) and the index of the triangle met (−1)."""
        if o.shape[0] == 0:
            return np.full(0, np.inf), np.empty(0, dtype=np.intp)
        k = self._ray.first_hits(o, d)
        hit = k >= 0
        kk = np.where(hit, k, 0)
        n = self._n[kk]
        den = np.vecdot(n, d)
        # the distance on the hit triangle's plane, in float64: (n·v0 − n·o) / (n·d)
        t = np.divide(self._offset[kk] - np.vecdot(n, o), den, out=np.full(o.shape[0], np.inf),
                      where=hit & (den != 0.0))
        np.maximum(t, 0.0, out=t)
        return t, k

    def _top_faces(self, x: Array, y: Array) -> tuple[Array, NDArray[np.intp]]:
        xr, yr = x.ravel(), y.ravel()
        o = np.stack([xr, yr, np.full(xr.shape, self._top)], axis=-1)
        d = np.broadcast_to(np.array([0.0, 0.0, -1.0]), o.shape)
        t, k = self._hits(o, d)
        return (self._top - t).reshape(x.shape), k.reshape(x.shape)

    def _height(self, x: Array, y: Array) -> Array:
        return self._top_faces(x, y)[0]

    def _normal(self, x: Array, y: Array) -> Array:
        _, k = self._top_faces(x, y)
        out = np.full(x.shape + (3,), np.nan)
        out[k >= 0] = self._n[k[k >= 0]]
        return out

    def _gradient(self, x: Array, y: Array) -> Array:
        n = self._normal(x, y)
        with np.errstate(divide="ignore", invalid="ignore"):
            return -n[..., :2] / n[..., 2:3]

    def _hessian(self, x: Array, y: Array) -> Array:
        out = np.zeros(x.shape + (2, 2))
        out[~np.isfinite(self._height(x, y))] = np.nan
        return out

    def _ray_cast(self, o: Array, d: Array, max_range: float) -> Array:
        t = self._hits(o, d)[0]
        if max_range < np.inf:
            t[t > max_range] = np.inf
        return t

    def _closest_points(self, q: Array) -> Array:
        from trimesh.triangles import closest_point

        out = np.full_like(q, np.nan)
        # Upper bounds on each distance: the nearest vertex, and the surface point straight
        # below (or above); the foot lies on a triangle whose centroid is within bound + reach.
        # (A ray along minus the normal of the facet below meets the surface close to the foot
        # on a smooth part: a tight bound, so few candidates.)
        dv, _ = self._vtree.query(q)
        z, k = self._top_faces(q[:, 0], q[:, 1])
        below = np.where(np.isfinite(z), np.abs(q[:, 2] - z), np.inf)
        n = np.where((k >= 0)[:, None], self._n[np.where(k >= 0, k, 0)], [0.0, 0.0, 1.0])
        sign = np.where(q[:, 2] >= z, -1.0, 1.0)[:, None]
        along = self._hits(q, sign * n)[0]
        bound = np.fmin(np.fmin(dv, below), along)
        which, cands = [], []
        for i, (p, b) in enumerate(zip(q, bound)):
            cand = np.asarray(self._ctree.query_ball_point(p, float(b) * (1.0 + 1e-9)
                                                           + self._reach), dtype=np.intp)
            # the distance to a triangle is at least the distance to its plane
            plane = np.abs(np.vecdot(self._n[cand], p - self._tri[cand, 0]))
            cand = cand[plane <= b * (1.0 + 1e-9) + 1e-12]
            which.append(np.full(cand.size, i))
            cands.append(cand)
        rows, tris = np.concatenate(which), np.concatenate(cands)
        if rows.size == 0:
            return out
        feet = closest_point(self._tri[tris], q[rows])
        dist = np.vecdot(feet - q[rows], feet - q[rows])
        order = np.lexsort((dist, rows))  # by query, nearest first
        first = order[np.r_[True, rows[order][1:] != rows[order][:-1]]]
        out[rows[first]] = feet[first]
        return out
