"""A surface known by heights on a grid, interpolated by a bicubic spline."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import RectBivariateSpline

from cdprfollow.errors import ModelError
from cdprfollow.sim.surfaces.base import Array, Surface

#: Root tolerance of the generic (height-map) ray cast, m along the ray.
_ROOT_TOL = 1e-9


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

    def _inside(self, x: Array, y: Array) -> NDArray[np.bool_]:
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
# height-map files
# --------------------------------------------------------------------------------------------

#: Height-map files :func:`load_height_map` reads (by suffix).
HEIGHT_MAP_SUFFIXES = (".csv", ".npz", ".npy")


def _read_grid(path: Path) -> tuple[Array, Array, Array]:
    """x (nx,), y (ny,) and z (nx, ny) from a height-map file, unchecked."""
    suffix = path.suffix.lower()
    if suffix == ".csv":
        lines = [ln for ln in path.read_text(encoding="utf-8").splitlines() if ln.strip()]
        if len(lines) < 2:
            raise ValueError("expected a header row (the x axis) and rows of heights")
        # first row: (corner, x_0 … x_nx-1); first column: y_j; cell (j, i): z at (x_i, y_j)
        x = [float(v) for v in lines[0].split(",")[1:]]
        body = [[float(v) for v in ln.split(",")] for ln in lines[1:]]
        if any(len(r) != len(x) + 1 for r in body):
            raise ValueError(f"every row must hold a y value and {len(x)} heights")
        rows = np.array(body, dtype=float)
        return np.array(x), rows[:, 0], rows[:, 1:].T
    if suffix == ".npz":
        with np.load(path, allow_pickle=False) as data:
            missing = [k for k in ("x", "y", "z") if k not in data.files]
            if missing:
                raise ValueError(f"no array named {', '.join(missing)} (needs x, y, z)")
            return np.asarray(data["x"]), np.asarray(data["y"]), np.asarray(data["z"])
    rec = np.load(path, allow_pickle=False)
    names = rec.dtype.names or ()
    if not {"x", "y", "z"} <= set(names):
        raise ValueError("expected a structured array with fields x, y, z")
    return np.asarray(rec["x"]), np.asarray(rec["y"]), np.asarray(rec["z"])


def load_height_map(path: str | Path, scale: float = 1.0,
                    offset: ArrayLike = (0.0, 0.0, 0.0)) -> HeightMap:
    """Read a height map from a file: a CSV grid, an ``.npz`` or a structured ``.npy``.

    Formats (lengths in the file's units, times ``scale`` for metres):

    * ``.csv``: comma-separated; the first row is ``corner, x_0, …, x_{nx−1}`` (the corner
      cell is ignored), each next row ``y_j, z(x_0, y_j), …, z(x_{nx−1}, y_j)``;
    * ``.npz``: arrays ``x`` (nx,), ``y`` (ny,) and ``z`` (nx, ny), ``z[i, j]`` at
      ``(x[i], y[j])``;
    * ``.npy``: one record of a structured array with fields ``x``, ``y``, ``z`` as in the
      ``.npz`` (``np.save(path, np.array((x, y, z), dtype=[("x", float, nx), ("y", float, ny),
      ("z", float, (nx, ny))]))``).

    An axis may increase or decrease (it is flipped); it must be strictly monotone.

    Args:
        path: the file.
        scale: factor from the file's units to metres (x, y and z).
        offset: translation (m) added after scaling, F_w.

    Raises:
        ModelError: a missing or unreadable file, NaN or infinite values, a non-monotone axis.
    """
    p = Path(path)
    shown = repr(str(p))
    if not p.is_file():
        raise ModelError(f"height-map file {shown} does not exist")
    if p.suffix.lower() not in HEIGHT_MAP_SUFFIXES:
        raise ModelError(f"height-map file {shown}: expected a .csv, .npz or .npy file")
    try:
        x, y, z = (np.asarray(a, dtype=float) for a in _read_grid(p))
    except (OSError, ValueError, TypeError, KeyError, IndexError) as exc:
        raise ModelError(f"height-map file {shown} is not readable as a height map "
                         f"({' '.join(str(exc).split())[:80]})") from None
    if x.ndim != 1 or y.ndim != 1 or z.shape != (x.size, y.size):
        raise ModelError(f"height-map file {shown}: z must be a (len(x), len(y)) grid, got x "
                         f"{x.shape}, y {y.shape}, z {z.shape}")
    for name, a in (("x", x), ("y", y), ("z", z)):
        if not np.all(np.isfinite(a)):
            raise ModelError(f"height-map file {shown}: {name} holds NaN or infinite values")
    for name, a in (("x", x), ("y", y)):
        steps = np.diff(a)
        if not (np.all(steps > 0.0) or np.all(steps < 0.0)):
            raise ModelError(f"height-map file {shown}: the {name} axis is not strictly "
                             f"monotone")
    if x.size > 1 and x[1] < x[0]:
        x, z = x[::-1], z[::-1, :]
    if y.size > 1 and y[1] < y[0]:
        y, z = y[::-1], z[:, ::-1]
    k = float(scale)
    o = np.asarray(offset, dtype=float)
    return HeightMap(x * k + o[0], y * k + o[1], z * k + o[2])
