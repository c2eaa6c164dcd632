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
(spline evaluations dominate).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import RectBivariateSpline

from cdprfollow.errors import ModelError

Array = NDArray[np.float64]

__all__ = [
    "Surface",
    "Plane",
    "CylinderPatch",
    "Composite",
    "HeightMap",
    "fuselage_scene",
]

#: Tolerance on ``‖d‖² − 1`` for ray directions that claim to be unit vectors.
_UNIT_TOL = 1e-9
#: Root tolerance of the generic (height-map) ray cast, m along the ray.
_ROOT_TOL = 1e-9


# --------------------------------------------------------------------------------------------
# input checks shared by every surface
# --------------------------------------------------------------------------------------------


def _as_vector3(value: ArrayLike, name: str, owner: str) -> Array:
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ModelError(f"{owner}: {name} must be a 3-vector of numbers, got {value!r}") from exc
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ModelError(f"{owner}: {name} must be a finite 3-vector, got {value!r}")
    return v


def _as_points(points: ArrayLike, name: str = "points") -> Array:
    p = np.asarray(points, dtype=float)
    if p.ndim == 0 or p.shape[-1] != 3:
        raise ModelError(
            f"{name} must have shape (..., 3) (x, y, z in metres), got shape {p.shape}"
        )
    return p


def _as_xy(x: ArrayLike, y: ArrayLike) -> tuple[Array, Array]:
    try:
        xa, ya = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    except ValueError as exc:
        raise ModelError(
            f"x and y must broadcast together, got shapes {np.shape(x)} and {np.shape(y)}"
        ) from exc
    return xa, ya


def _prepare_rays(origins: ArrayLike, directions: ArrayLike) -> tuple[Array, Array, tuple]:
    """Broadcast ray origins and directions to (n, 3) and check the directions are unit."""
    o = np.asarray(origins, dtype=float)
    d = np.asarray(directions, dtype=float)
    if o.ndim == 0 or o.shape[-1] != 3:
        raise ModelError(f"ray_cast: origins must have shape (..., 3), got shape {o.shape}")
    if d.ndim == 0 or d.shape[-1] != 3:
        raise ModelError(f"ray_cast: directions must have shape (..., 3), got shape {d.shape}")
    if o.shape != d.shape:
        try:
            o, d = np.broadcast_arrays(o, d)
        except ValueError as exc:
            raise ModelError(
                f"ray_cast: origins {o.shape} and directions {d.shape} do not broadcast"
            ) from exc
    shape = o.shape[:-1]
    o = o.reshape(-1, 3)
    d = d.reshape(-1, 3)
    if o.shape[0] == 0:
        return o, d, shape
    # Cheap checks first (this sits on the simulator's hot path): Σ(‖d‖² − 1)² ≤ tol² implies
    # every |‖d‖² − 1| ≤ tol, and a sum of squares of the origins is finite iff they all are.
    dev = np.vecdot(d, d) - 1.0
    if not dev @ dev <= _UNIT_TOL**2:
        bad = int(np.argmax(np.abs(np.nan_to_num(dev, nan=np.inf))))
        raise ModelError(
            "ray_cast: directions must be unit vectors (the result is a distance along them); "
            f"direction {bad} has norm {np.sqrt(dev[bad] + 1.0):.12g}"
        )
    flat = o.ravel()
    if not np.isfinite(flat @ flat):
        raise ModelError("ray_cast: origins must be finite")
    return o, d, shape


def _check_max_range(max_range: float) -> float:
    mr = float(max_range)
    if not mr > 0.0:  # also rejects nan
        raise ModelError(f"ray_cast: max_range must be > 0 (m) or inf, got {max_range!r}")
    return mr


def _normal_from_gradient(grad: Array) -> Array:
    n = np.concatenate([-grad, np.ones(grad.shape[:-1] + (1,))], axis=-1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def _curvature_from_derivatives(grad: Array, hess: Array) -> Array:
    """Principal curvatures of a height field from its first and second derivatives.

    First fundamental form ``I = [[E, F], [F, G]] = I₂ + ∇h ∇hᵀ``, second fundamental form with
    the upward normal ``II = Hess(h) / w``, ``w = sqrt(1 + ‖∇h‖²)``. The shape operator
    ``I⁻¹ II`` has mean curvature ``H`` and Gaussian curvature ``K``; its eigenvalues are
    ``H ± sqrt(H² − K)``. They are *negative* on a hump (``h'' < 0``), so the convex-up-positive
    convention of this module takes ``κ = −H ± sqrt(H² − K)``, sorted ``κ1 ≥ κ2``.
    """
    hx, hy = grad[..., 0], grad[..., 1]
    hxx, hxy, hyy = hess[..., 0, 0], hess[..., 0, 1], hess[..., 1, 1]
    e = 1.0 + hx * hx
    f = hx * hy
    g = 1.0 + hy * hy
    w = np.sqrt(1.0 + hx * hx + hy * hy)
    det_i = e * g - f * f  # = w²
    mean = (e * hyy - 2.0 * f * hxy + g * hxx) / (2.0 * det_i * w)
    gauss = (hxx * hyy - hxy * hxy) / (det_i * det_i)
    root = np.sqrt(np.maximum(mean * mean - gauss, 0.0))
    return np.stack([-mean + root, -mean - root], axis=-1)


# --------------------------------------------------------------------------------------------
# the interface
# --------------------------------------------------------------------------------------------


class Surface(ABC):
    """A height field ``z = h(x, y)`` in F_w, material below.

    Subclasses implement the private, already-validated kernels ``_height``, ``_gradient``,
    ``_hessian``, ``_ray_cast`` and ``_closest_points``; the public methods validate, broadcast
    and reshape. Normal and curvature follow from the derivatives unless a subclass has a
    better closed form.
    """

    # ---- public API ----------------------------------------------------------------------

    def height(self, x: ArrayLike, y: ArrayLike) -> Array:
        """Height ``h(x, y)`` (m), vectorised over broadcastable ``x``, ``y`` (m).

        ``-inf`` where the surface is not defined.
        """
        xa, ya = _as_xy(x, y)
        return self._height(xa, ya)

    def gradient(self, x: ArrayLike, y: ArrayLike) -> Array:
        """Slopes ``(∂h/∂x, ∂h/∂y)`` (dimensionless), shape ``(..., 2)``; nan where undefined."""
        xa, ya = _as_xy(x, y)
        return self._gradient(xa, ya)

    def hessian(self, x: ArrayLike, y: ArrayLike) -> Array:
        """Second derivatives ``[[h_xx, h_xy], [h_xy, h_yy]]`` (1/m), shape ``(..., 2, 2)``."""
        xa, ya = _as_xy(x, y)
        return self._hessian(xa, ya)

    def normal(self, points: ArrayLike) -> Array:
        """Unit outward normal ``(-h_x, -h_y, 1)/‖·‖`` at the surface point above/below each point.

        Args:
            points: shape ``(..., 3)`` (m); only x and y are used.

        Returns:
            Unit normals, shape ``(..., 3)``, pointing up (away from the material).
        """
        p = _as_points(points)
        return self._normal(p[..., 0], p[..., 1])

    def curvature(self, points: ArrayLike) -> Array:
        """Principal curvatures ``(κ1, κ2)`` (1/m), ``κ1 ≥ κ2``, convex-up positive.

        A hump (the convex fuselage panel, a cylinder of radius R seen from above) gives
        ``κ1 = 1/R > 0``; a trough gives negative values; a plane ``(0, 0)``.

        Args:
            points: shape ``(..., 3)`` (m); only x and y are used.

        Returns:
            Shape ``(..., 2)``.
        """
        p = _as_points(points)
        return self._curvature(p[..., 0], p[..., 1])

    def ray_cast(
        self, origins: ArrayLike, directions: ArrayLike, max_range: float = np.inf
    ) -> Array:
        """Distance along each unit ray to its first meeting with the surface.

        Args:
            origins: ray origins, shape ``(..., 3)`` (m), in the free space above the surface.
            directions: unit directions, shape ``(..., 3)``, broadcast against ``origins``.
            max_range: longest distance searched (m), ``> 0``.

        Returns:
            Distances ``t ≥ 0`` (m), shape ``(...)``; ``inf`` where the ray meets nothing within
            ``max_range``.

        Raises:
            ModelError: on bad shapes, non-unit directions or a non-positive ``max_range``.
        """
        o, d, shape = _prepare_rays(origins, directions)
        t = self._ray_cast(o, d, _check_max_range(max_range))
        return t.reshape(shape)

    def closest_points(self, points: ArrayLike) -> Array:
        """Nearest surface point to each point (the foot of the perpendicular), F_w (m).

        Args:
            points: shape ``(..., 3)`` (m).

        Returns:
            Shape ``(..., 3)``; nan rows where the surface has no point to offer.
        """
        p = _as_points(points)
        shape = p.shape
        return self._closest_points(p.reshape(-1, 3)).reshape(shape)

    # ---- kernels -------------------------------------------------------------------------

    @abstractmethod
    def _height(self, x: Array, y: Array) -> Array: ...

    @abstractmethod
    def _gradient(self, x: Array, y: Array) -> Array: ...

    @abstractmethod
    def _hessian(self, x: Array, y: Array) -> Array: ...

    @abstractmethod
    def _ray_cast(self, o: Array, d: Array, max_range: float) -> Array: ...

    @abstractmethod
    def _closest_points(self, q: Array) -> Array: ...

    def _normal(self, x: Array, y: Array) -> Array:
        return _normal_from_gradient(self._gradient(x, y))

    def _curvature(self, x: Array, y: Array) -> Array:
        return _curvature_from_derivatives(self._gradient(x, y), self._hessian(x, y))

    def _bounds_xy(self) -> tuple[float, float, float, float]:
        """Domain ``(x_min, x_max, y_min, y_max)`` of the height field (m)."""
        return (-np.inf, np.inf, -np.inf, np.inf)

    def _closest_points_newton(self, q: Array, iterations: int = 40) -> Array:
        """Foot of the perpendicular by Newton / Gauss–Newton steps on (x, y).

        Minimises ``f(x, y) = ½‖(x, y, h(x, y)) − q‖²`` starting from the vertical projection.
        The Newton Hessian ``I + ∇h∇hᵀ + (h − q_z) Hess h`` is used where it is positive
        definite, the Gauss–Newton one ``I + ∇h∇hᵀ`` elsewhere; a step that would increase f
        is halved (up to 8 times). Finds the local minimum nearest the vertical projection (the
        global one for points closer to the surface than its radii of curvature), within the
        domain of :meth:`_bounds_xy`.
        """
        x0, x1, y0, y1 = self._bounds_xy()
        qx, qy, qz = q[:, 0], q[:, 1], q[:, 2]
        x = np.clip(qx, x0, x1)
        y = np.clip(qy, y0, y1)

        def cost(xc: Array, yc: Array) -> Array:
            return (xc - qx) ** 2 + (yc - qy) ** 2 + (self._height(xc, yc) - qz) ** 2

        f = cost(x, y)
        for _ in range(iterations):
            h = self._height(x, y)
            g = self._gradient(x, y)
            hs = self._hessian(x, y)
            r = h - qz
            hx, hy = g[:, 0], g[:, 1]
            gx = x - qx + r * hx
            gy = y - qy + r * hy
            a = 1.0 + hx * hx + r * hs[:, 0, 0]
            b = hx * hy + r * hs[:, 0, 1]
            c = 1.0 + hy * hy + r * hs[:, 1, 1]
            det = a * c - b * b
            newton_ok = (det > 0.0) & (a > 0.0)
            a = np.where(newton_ok, a, 1.0 + hx * hx)
            b = np.where(newton_ok, b, hx * hy)
            c = np.where(newton_ok, c, 1.0 + hy * hy)
            det = a * c - b * b
            sx = (c * gx - b * gy) / det
            sy = (a * gy - b * gx) / det
            x_new = np.clip(x - sx, x0, x1)
            y_new = np.clip(y - sy, y0, y1)
            # Backtrack only on increases above round-off (near the foot f changes by ~step²).
            f_tol = f * (1.0 + 1e-12) + 1e-30
            f_new = cost(x_new, y_new)
            for _ in range(8):
                worse = f_new > f_tol
                if not np.any(worse):
                    break
                x_new = np.where(worse, 0.5 * (x + x_new), x_new)
                y_new = np.where(worse, 0.5 * (y + y_new), y_new)
                f_new = np.where(worse, cost(x_new, y_new), f_new)
            keep = ~(f_new <= f_tol)  # still worse (or nan): stay
            x_new = np.where(keep, x, x_new)
            y_new = np.where(keep, y, y_new)
            f = np.where(keep, f, f_new)
            step = np.abs(np.concatenate([x_new - x, y_new - y]))
            x, y = x_new, y_new
            if not np.any(step[np.isfinite(step)] > 1e-13):
                break
        out = np.stack([x, y, self._height(x, y)], axis=-1)
        out[~np.isfinite(out).all(axis=1)] = np.nan
        return out


# --------------------------------------------------------------------------------------------
# plane
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Plane(Surface):
    """Infinite plane through ``point`` with normal ``normal`` (F_w, m).

    Attributes:
        point: a point of the plane (m).
        normal_vector: the unit outward normal, stored normalised and oriented up
            (``n_z > 0``); the constructor's ``normal`` may be any non-zero, non-horizontal
            vector. (The method :meth:`normal` evaluates it at points, like every surface.)
    """

    point: tuple[float, float, float] = (0.0, 0.0, 0.0)
    normal_vector: tuple[float, float, float] = (0.0, 0.0, 1.0)
    _p: Array = field(init=False, repr=False, compare=False)
    _n: Array = field(init=False, repr=False, compare=False)
    _offset: float = field(init=False, repr=False, compare=False)

    def __init__(self, point: ArrayLike = (0.0, 0.0, 0.0), normal: ArrayLike = (0.0, 0.0, 1.0)):
        p = _as_vector3(point, "point", "Plane")
        n = _as_vector3(normal, "normal", "Plane")
        norm = float(np.linalg.norm(n))
        if norm == 0.0:
            raise ModelError("Plane: normal must be a non-zero vector, got (0, 0, 0)")
        n = n / norm
        if abs(n[2]) < 1e-9:
            raise ModelError(
                f"Plane: normal must not be horizontal (a vertical plane is not a height field "
                f"z = h(x, y)), got {tuple(float(v) for v in normal)}"
            )
        if n[2] < 0.0:
            n = -n
        object.__setattr__(self, "point", tuple(float(v) for v in p))
        object.__setattr__(self, "normal_vector", tuple(float(v) for v in n))
        p.setflags(write=False)
        n.setflags(write=False)
        object.__setattr__(self, "_p", p)
        object.__setattr__(self, "_n", n)
        object.__setattr__(self, "_offset", float(n @ p))

    def _height(self, x: Array, y: Array) -> Array:
        p, n = self._p, self._n
        return p[2] - (n[0] * (x - p[0]) + n[1] * (y - p[1])) / n[2]

    def _gradient(self, x: Array, y: Array) -> Array:
        n = self._n
        out = np.empty(x.shape + (2,))
        out[..., 0] = -n[0] / n[2]
        out[..., 1] = -n[1] / n[2]
        return out

    def _hessian(self, x: Array, y: Array) -> Array:
        return np.zeros(x.shape + (2, 2))

    def _normal(self, x: Array, y: Array) -> Array:
        return np.broadcast_to(self._n, x.shape + (3,)).copy()

    def _ray_cast(self, o: Array, d: Array, max_range: float) -> Array:
        n = self._n
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (self._offset - o @ n) / (d @ n)
        t = np.where(t >= 0.0, t, np.inf)
        if max_range < np.inf:
            t[t > max_range] = np.inf
        return t

    def _closest_points(self, q: Array) -> Array:
        n = self._n
        return q - np.outer(q @ n - self._offset, n)


# --------------------------------------------------------------------------------------------
# cylinder patch
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CylinderPatch(Surface):
    """Upper (convex) or lower (concave) half of a horizontal circular cylinder.

    A height field over the strip of horizontal points whose distance ``d`` from the axis is
    ``|d| < radius``::

        h = z_axis + sqrt(r² − d²)   (convex=True: a hump, e.g. a fuselage lying on the floor)
        h = z_axis − sqrt(r² − d²)   (convex=False: a trough)

    and ``-inf`` outside the strip. Ray cast and closest point are analytic.

    Attributes:
        axis_point: a point of the axis, F_w (m).
        axis_direction: horizontal unit axis direction (stored normalised).
        radius: cylinder radius (m), > 0.
        convex: upper half (hump) when True, lower half (trough) when False.
    """

    axis_point: tuple[float, float, float]
    axis_direction: tuple[float, float, float]
    radius: float
    convex: bool = True
    _c: Array = field(init=False, repr=False, compare=False)
    _a: Array = field(init=False, repr=False, compare=False)
    _m: Array = field(init=False, repr=False, compare=False)
    _cm: Array = field(init=False, repr=False, compare=False)
    _sign: float = field(init=False, repr=False, compare=False)

    def __init__(
        self,
        axis_point: ArrayLike,
        axis_direction: ArrayLike,
        radius: float,
        convex: bool = True,
    ):
        c = _as_vector3(axis_point, "axis_point", "CylinderPatch")
        a = _as_vector3(axis_direction, "axis_direction", "CylinderPatch")
        norm = float(np.linalg.norm(a))
        if norm == 0.0:
            raise ModelError("CylinderPatch: axis_direction must be non-zero, got (0, 0, 0)")
        a = a / norm
        if abs(a[2]) > 1e-9:
            raise ModelError(
                "CylinderPatch: axis_direction must be horizontal (z component 0) for the patch "
                f"to be a height field, got {tuple(float(v) for v in axis_direction)}"
            )
        a[2] = 0.0
        a /= np.linalg.norm(a)
        try:
            r = float(radius)
        except (TypeError, ValueError) as exc:
            raise ModelError(f"CylinderPatch: radius must be a number (m), got {radius!r}") from exc
        if not (np.isfinite(r) and r > 0.0):
            raise ModelError(f"CylinderPatch: radius must be finite and > 0 (m), got {radius!r}")
        if not isinstance(convex, (bool, np.bool_)):
            raise ModelError(f"CylinderPatch: convex must be True or False, got {convex!r}")
        # Columns: the horizontal unit vector across the axis, and z_w.
        m = np.array([[-a[1], 0.0], [a[0], 0.0], [0.0, 1.0]])
        for arr in (c, a, m):
            arr.setflags(write=False)
        object.__setattr__(self, "axis_point", tuple(float(v) for v in c))
        object.__setattr__(self, "axis_direction", tuple(float(v) for v in a))
        object.__setattr__(self, "radius", r)
        object.__setattr__(self, "convex", bool(convex))
        object.__setattr__(self, "_c", c)
        object.__setattr__(self, "_a", a)
        object.__setattr__(self, "_m", m)
        cm = c @ m
        cm.setflags(write=False)
        object.__setattr__(self, "_cm", cm)
        object.__setattr__(self, "_sign", 1.0 if convex else -1.0)


    def _across(self, x: Array, y: Array) -> Array:
        """Signed horizontal distance from the axis (m)."""
        m = self._m
        return m[0, 0] * x + m[1, 0] * y - self._cm[0]

    def _height(self, x: Array, y: Array) -> Array:
        r = self.radius
        dist = self._across(x, y)
        rr = (r - dist) * (r + dist)  # > 0 exactly inside the open strip |dist| < r
        root = np.sqrt(np.maximum(rr, 0.0))
        return np.where(rr > 0.0, self._c[2] + self._sign * root, -np.inf)

    def _slope_across(self, dist: Array) -> tuple[Array, Array]:
        r = self.radius
        with np.errstate(invalid="ignore", divide="ignore"):
            root = np.sqrt((r - dist) * (r + dist))
            h_d = -self._sign * dist / root
            h_dd = -self._sign * r * r / root**3
        outside = ~(np.abs(dist) < r)
        h_d = np.where(outside, np.nan, h_d)
        h_dd = np.where(outside, np.nan, h_dd)
        return h_d, h_dd

    def _gradient(self, x: Array, y: Array) -> Array:
        h_d, _ = self._slope_across(self._across(x, y))
        e = self._m[:2, 0]
        return h_d[..., None] * e

    def _hessian(self, x: Array, y: Array) -> Array:
        _, h_dd = self._slope_across(self._across(x, y))
        e = self._m[:2, 0]
        return h_dd[..., None, None] * np.outer(e, e)

    def _normal(self, x: Array, y: Array) -> Array:
        # Radial unit vector of the surface point, flipped for the trough so it points up.
        r = self.radius
        dist = self._across(x, y)
        with np.errstate(invalid="ignore"):
            up = np.sqrt((r - dist) * (r + dist)) / r
        across = self._sign * dist / r
        e = self._m[:, 0]
        n = across[..., None] * e + up[..., None] * np.array([0.0, 0.0, 1.0])
        n[~(np.abs(dist) < r)] = np.nan
        return n

    def _ray_cast(self, o: Array, d: Array, max_range: float) -> Array:
        # In the plane across the axis, with (u, z) coordinates relative to the axis:
        # |P + t Q|² = r², P = (pu, pz) the origin, Q = (qu, qz) the direction.
        e = self._m[:, 0]
        pu = o @ e - self._cm[0]
        pz = o[:, 2] - self._c[2]
        qu = d @ e
        qz = d[:, 2]
        a = qu * qu + qz * qz
        b = pu * qu + pz * qz  # half the linear coefficient
        c = pu * pu + pz * pz - self.radius**2
        with np.errstate(invalid="ignore", divide="ignore"):
            # Numerically stable pair of roots; nan when the ray misses the full cylinder.
            k = -(b + np.copysign(np.sqrt(b * b - a * c), b))
            t1 = k / a
            t2 = c / k
            # A root counts when it is ahead and on the patch's half (z above / below the axis).
            if self.convex:
                ok1 = (t1 >= 0.0) & (t1 * qz >= -pz)
                ok2 = (t2 >= 0.0) & (t2 * qz >= -pz)
            else:
                ok1 = (t1 >= 0.0) & (t1 * qz <= -pz)
                ok2 = (t2 >= 0.0) & (t2 * qz <= -pz)
        t = np.minimum(np.where(ok1, t1, np.inf), np.where(ok2, t2, np.inf))
        if max_range < np.inf:
            t[t > max_range] = np.inf
        return t

    def _closest_points(self, q: Array) -> Array:
        # Nearest point of the half-cylinder surface (rims included; the vertical walls of the
        # undefined region below the rims are not part of it).
        # Nearest point on the half circle in the plane across the axis, in (u, z) coordinates
        # relative to the axis: the radial point if it lies on the patch's half, else the
        # nearer rim (at axis height). The coordinate along the axis is unchanged.
        r, s = self.radius, self._sign
        e = self._m[:, 0]
        pu = q @ e - self._cm[0]
        pz = q[:, 2] - self._c[2]
        rho = np.hypot(pu, pz)
        on_half = s * pz > 0.0
        with np.errstate(invalid="ignore", divide="ignore"):
            scale = r / rho
            fu = np.where(on_half, pu * scale, np.where(pu >= 0.0, r, -r))
            fz = np.where(on_half, pz * scale, 0.0)
        # On the axis itself every point of the half is at distance r: take its middle.
        on_axis = rho == 0.0
        fu = np.where(on_axis, 0.0, fu)
        fz = np.where(on_axis, s * r, fz)
        out = q + np.outer(fu - pu, e)
        out[:, 2] += fz - pz
        return out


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
# height map
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False, repr=False)
class HeightMap(Surface):
    """Smooth surface interpolating heights on a rectangular grid (bicubic spline).

    ``z[i, j]`` is the height at ``(x[i], y[j])``; a cubic ``RectBivariateSpline`` (s = 0)
    interpolates it. Height, gradient, Hessian and curvature come from the spline; outside the
    grid the height is ``-inf``.

    Ray cast: the search interval of each ray is clipped to the grid's rectangle and to the
    spline's height bounds (the B-spline coefficients bound the spline). Rays along which
    ``z − h`` is provably monotone (``|d_z| > max|h_x| |d_x| + max|h_y| |d_y|``, slopes bounded
    by the derivative coefficients) are bracketed directly; the others are marched in steps of
    at most half a grid cell horizontally (capped at 4096 steps) and the first sign change is
    kept. Each bracket is refined by Illinois false position with a bisection every fourth
    step, to 1e-9 m. Two crossings closer than the step (a grazing ray over a bump narrower
    than a cell) can be missed. Cost: 2–3 ms for 120 downward rays, against tens of µs for the
    analytic surfaces.

    Closest point: Newton / Gauss–Newton on (x, y) from the vertical projection (see
    :meth:`Surface._closest_points_newton`), clipped to the grid.

    Attributes:
        x: strictly increasing grid abscissae (m), at least 4.
        y: strictly increasing grid ordinates (m), at least 4.
        z: heights (m), shape ``(len(x), len(y))``.
    """

    x: Array
    y: Array
    z: Array
    _spline: RectBivariateSpline = field(init=False, repr=False)
    _zlim: tuple[float, float] = field(init=False, repr=False)
    _slope_lim: tuple[float, float] = field(init=False, repr=False)
    _step: float = field(init=False, repr=False)

    def __init__(self, x: ArrayLike, y: ArrayLike, z: ArrayLike):
        xs = np.array(x, dtype=float)
        ys = np.array(y, dtype=float)
        zs = np.array(z, dtype=float)
        for name, v in (("x", xs), ("y", ys)):
            if v.ndim != 1 or v.size < 4:
                raise ModelError(
                    f"HeightMap: {name} must be a 1-D grid of at least 4 values (cubic spline), "
                    f"got shape {v.shape}"
                )
            if not np.all(np.isfinite(v)) or not np.all(np.diff(v) > 0.0):
                raise ModelError(f"HeightMap: {name} must be finite and strictly increasing")
        if zs.shape != (xs.size, ys.size):
            raise ModelError(
                f"HeightMap: z must have shape (len(x), len(y)) = ({xs.size}, {ys.size}), "
                f"got {zs.shape}"
            )
        if not np.all(np.isfinite(zs)):
            raise ModelError("HeightMap: z must be finite")
        spline = RectBivariateSpline(xs, ys, zs, kx=3, ky=3, s=0.0)
        tx, ty, coef = spline.tck
        coef = np.asarray(coef).reshape(tx.size - 4, ty.size - 4)
        # Derivative B-spline coefficients bound the slopes (partition of unity).
        dcx = 3.0 * np.diff(coef, axis=0) / (tx[4:-1] - tx[1:-4])[:, None]
        dcy = 3.0 * np.diff(coef, axis=1) / (ty[4:-1] - ty[1:-4])[None, :]
        for v in (xs, ys, zs):
            v.setflags(write=False)
        object.__setattr__(self, "x", xs)
        object.__setattr__(self, "y", ys)
        object.__setattr__(self, "z", zs)
        object.__setattr__(self, "_spline", spline)
        object.__setattr__(self, "_zlim", (float(coef.min()), float(coef.max())))
        object.__setattr__(
            self, "_slope_lim", (float(np.abs(dcx).max()), float(np.abs(dcy).max()))
        )
        object.__setattr__(
            self, "_step", 0.5 * float(min(np.diff(xs).min(), np.diff(ys).min()))
        )

    def __repr__(self) -> str:
        return (
            f"HeightMap({self.x.size}×{self.y.size} grid, x ∈ [{self.x[0]:g}, {self.x[-1]:g}] m, "
            f"y ∈ [{self.y[0]:g}, {self.y[-1]:g}] m, z ∈ [{self.z.min():g}, {self.z.max():g}] m)"
        )

    def _bounds_xy(self) -> tuple[float, float, float, float]:
        return (float(self.x[0]), float(self.x[-1]), float(self.y[0]), float(self.y[-1]))

    def _inside(self, x: Array, y: Array) -> Array:
        return (x >= self.x[0]) & (x <= self.x[-1]) & (y >= self.y[0]) & (y <= self.y[-1])

    def _ev(self, x: Array, y: Array, dx: int = 0, dy: int = 0) -> Array:
        xr, yr = x.ravel(), y.ravel()
        out = self._spline.ev(xr, yr, dx=dx, dy=dy)
        return np.asarray(out, dtype=float).reshape(x.shape)

    def _height(self, x: Array, y: Array) -> Array:
        inside = self._inside(x, y)
        return np.where(inside, self._ev(x, y), -np.inf)

    def _gradient(self, x: Array, y: Array) -> Array:
        g = np.stack([self._ev(x, y, 1, 0), self._ev(x, y, 0, 1)], axis=-1)
        g[~self._inside(x, y)] = np.nan
        return g

    def _hessian(self, x: Array, y: Array) -> Array:
        hxx = self._ev(x, y, 2, 0)
        hxy = self._ev(x, y, 1, 1)
        hyy = self._ev(x, y, 0, 2)
        h = np.stack([np.stack([hxx, hxy], -1), np.stack([hxy, hyy], -1)], -2)
        h[~self._inside(x, y)] = np.nan
        return h

    def _gap(self, o: Array, d: Array, t: Array) -> Array:
        """``g(t) = z(t) − h(x(t), y(t))`` along each ray (positive above the surface)."""
        p = o[..., :] + t[..., None] * d
        return p[..., 2] - self._ev(p[..., 0], p[..., 1])

    def _ray_cast(self, o: Array, d: Array, max_range: float) -> Array:
        n = o.shape[0]
        out = np.full(n, np.inf)
        if n == 0:
            return out
        # Search interval: the slab of the grid rectangle and of the spline's height bounds.
        lo_b = np.array([self.x[0], self.y[0], self._zlim[0] - 1e-9])
        hi_b = np.array([self.x[-1], self.y[-1], self._zlim[1] + 1e-9])
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            ta = (lo_b - o) / d
            tb = (hi_b - o) / d
        par = d == 0.0
        inside_par = (o >= lo_b) & (o <= hi_b)
        t_in = np.where(par, np.where(inside_par, -np.inf, np.inf), np.fmin(ta, tb))
        t_out = np.where(par, np.where(inside_par, np.inf, -np.inf), np.fmax(ta, tb))
        t_lo = np.maximum(t_in.max(axis=1), 0.0)
        t_hi = np.minimum(t_out.min(axis=1), max_range)
        live = t_lo <= t_hi
        if not np.any(live):
            return out
        idx = np.flatnonzero(live)
        o_l, d_l, a, b = o[idx], d[idx], t_lo[idx], t_hi[idx]
        gx, gy = self._slope_lim
        monotone = np.abs(d_l[:, 2]) > gx * np.abs(d_l[:, 0]) + gy * np.abs(d_l[:, 1])
        length_h = (b - a) * np.hypot(d_l[:, 0], d_l[:, 1])
        steps = np.where(monotone, 1, np.ceil(length_h / self._step).astype(int) + 1)
        n_steps = int(min(max(int(steps.max()), 1), 4096))
        frac = np.linspace(0.0, 1.0, n_steps + 1)
        ts = a[:, None] + (b - a)[:, None] * frac[None, :]
        # Monotone rays only need the two ends; give them a degenerate march.
        if n_steps > 1 and np.any(monotone):
            ts[monotone, 1:] = b[monotone, None]
        g = self._gap(o_l[:, None, :], d_l[:, None, :], ts)
        sg = np.sign(g)
        change = sg[:, :-1] * sg[:, 1:] <= 0.0
        has = change.any(axis=1)
        if not np.any(has):
            return out
        k = np.argmax(change, axis=1)
        rows = np.arange(ts.shape[0])
        ta_, tb_ = ts[rows, k], ts[rows, k + 1]
        ga_, gb_ = g[rows, k], g[rows, k + 1]
        sel = np.flatnonzero(has)
        root = self._refine(o_l[sel], d_l[sel], ta_[sel], tb_[sel], ga_[sel], gb_[sel])
        out[idx[sel]] = np.where(root <= max_range, root, np.inf)
        return out

    def _refine(
        self, o: Array, d: Array, a: Array, b: Array, ga: Array, gb: Array
    ) -> Array:
        """Illinois false position on brackets ``[a, b]`` with ``ga·gb ≤ 0``, to 1e-9 m."""
        a, b, ga, gb = a.copy(), b.copy(), ga.copy(), gb.copy()
        # An exact zero at the near end is the first crossing.
        done = ga == 0.0
        b = np.where(done, a, b)
        exact_b = (gb == 0.0) & ~done
        a = np.where(exact_b, b, a)
        done |= exact_b
        for it in range(200):
            active = ~done & (np.abs(b - a) > _ROOT_TOL)
            if not np.any(active):
                break
            i = np.flatnonzero(active)
            ai, bi, gai, gbi = a[i], b[i], ga[i], gb[i]
            denom = gbi - gai
            bisect = (it % 4 == 3) | (denom == 0.0)
            with np.errstate(divide="ignore", invalid="ignore"):
                c = np.where(bisect, 0.5 * (ai + bi), bi - gbi * (bi - ai) / denom)
            # Keep c strictly inside the bracket.
            lo, hi = np.minimum(ai, bi), np.maximum(ai, bi)
            bad = ~((c > lo) & (c < hi))
            c = np.where(bad, 0.5 * (ai + bi), c)
            gc = self._gap(o[i], d[i], c)
            zero = gc == 0.0
            flip = np.sign(gc) != np.sign(gbi)
            # Root between b and c: a <- b. Else root between a and c: halve g(a) (Illinois).
            new_a = np.where(flip, bi, ai)
            new_ga = np.where(flip, gbi, np.where(bisect | bad, gai, 0.5 * gai))
            a[i] = np.where(zero, c, new_a)
            ga[i] = new_ga
            b[i] = c
            gb[i] = gc
            done[i] |= zero
        return 0.5 * (a + b)

    def _closest_points(self, q: Array) -> Array:
        return self._closest_points_newton(q)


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
