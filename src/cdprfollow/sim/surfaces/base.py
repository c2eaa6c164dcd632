"""The interface every surface implements, and the array checks and formulas they share.

:class:`Surface` validates, broadcasts and reshapes; its subclasses (:mod:`.analytic`,
:mod:`.composite`, :mod:`.height_map`) implement already-validated kernels. The conventions
(units, outward normal, curvature sign, ray casts) are those of the package
(:mod:`cdprfollow.sim.surfaces`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cdprfollow.errors import ModelError

Array = NDArray[np.float64]

#: Tolerance on ``‖d‖² − 1`` for ray directions that claim to be unit vectors.
_UNIT_TOL = 1e-9
#: Samples per side of the height field that stands for a surface in MuJoCo by default.
_HFIELD_SAMPLES = 201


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


def _as_direction3(value: ArrayLike, name: str, owner: str) -> Array:
    """A finite, non-zero 3-vector, normalised to unit length."""
    v = _as_vector3(value, name, owner)
    norm = float(np.linalg.norm(v))
    if norm == 0.0:
        raise ModelError(f"{owner}: {name} must be a non-zero vector, got (0, 0, 0)")
    return v / norm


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


def _centre_and_half(bounds: tuple[float, float, float, float]) -> tuple[float, ...]:
    """Centre ``(cx, cy)`` and half-extents ``(hx, hy)`` (m) of ``(x0, x1, y0, y1)``."""
    x0, x1, y0, y1 = bounds
    return 0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.5 * (x1 - x0), 0.5 * (y1 - y0)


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
# MuJoCo geometry
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class MujocoGeom:
    """One MuJoCo geom that draws (part of) a surface, for the MJCF of the MuJoCo plant.

    Attributes:
        type: MJCF geom type: ``"plane"``, ``"cylinder"`` or ``"hfield"``.
        pos: position of the geom frame in F_w (m), shape ``(3,)``.
        size: the MJCF ``size`` attribute, as written (m): half-extents of a plane and its
            grid spacing, radius and half-length of a cylinder, or the height field's
            ``"x_half y_half z_span base"``.
        material: MJCF material name (``"floor"`` or ``"panel"``).
        rotation: orientation of the geom frame in F_w (columns: its axes), shape ``(3, 3)``;
            None for the world's axes.
        elevation: height field only: heights scaled to [0, 1], shape ``(nrow, ncol)``, the
            first row at the largest y (MuJoCo's order).
    """

    type: str
    pos: Array
    size: str
    material: str
    rotation: Array | None = None
    elevation: Array | None = None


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

    def mujoco_geoms(self, bounds: tuple[float, float, float, float]) -> list[MujocoGeom]:
        """MuJoCo geoms that draw the surface over ``bounds`` = (x_min, x_max, y_min, y_max) (m).

        By default a height field of 201 × 201 samples of :meth:`height` over ``bounds``
        (undefined samples at the lowest defined height; none at all when the surface is
        undefined everywhere there). Surfaces with a MuJoCo primitive override this.
        """
        x0, x1, y0, y1 = bounds
        cx, cy, hx, hy = _centre_and_half(bounds)
        nx = ny = _HFIELD_SAMPLES
        xx, yy = np.meshgrid(np.linspace(x0, x1, nx), np.linspace(y0, y1, ny))
        z = self.height(xx.ravel(), yy.ravel()).reshape(ny, nx)
        finite = np.isfinite(z)
        if not finite.any():
            return []
        zmin = float(z[finite].min())
        z = np.where(finite, z, zmin)
        span = max(float(z.max()) - zmin, 1e-6)
        return [MujocoGeom("hfield", np.array([cx, cy, zmin]),
                           f"{hx:.6g} {hy:.6g} {span:.17g} 0.01", "panel",
                           elevation=((z - zmin) / span)[::-1])]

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
