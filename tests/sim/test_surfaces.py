"""Surfaces: analytic against generic ray casts, normals, curvature signs, the crease scene."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from cdprfollow.errors import ModelError
from cdprfollow.sim.surfaces import (
    Composite,
    CylinderPatch,
    HeightMap,
    Plane,
    Surface,
    fuselage_scene,
)

EPS = np.finfo(float).eps
ROOT_TOL = 1e-9  # the height map's root tolerance along the ray (m), as documented

# ------------------------------------------------------------------------------------ fixtures

TILTED = Plane(point=(0.2, -0.1, 0.05), normal=(0.15, -0.25, 1.0))
HUMP = CylinderPatch(axis_point=(0.0, 0.4, -0.6), axis_direction=(1.0, 1.0, 0.0), radius=0.8)
TROUGH = CylinderPatch(axis_point=(0.0, 0.4, 1.0), axis_direction=(0.0, 1.0, 0.0), radius=0.8,
                       convex=False)
SCENE = fuselage_scene()


def poly(x, y):
    """A bicubic polynomial (degree ≤ 3 in x and in y): cubic splines reproduce it exactly."""
    return (0.05 + 0.10 * x - 0.05 * y + 0.20 * x**2 - 0.10 * x * y + 0.15 * y**2
            + 0.30 * x**3 - 0.20 * y**3 + 0.10 * x**2 * y)


def poly_grad(x, y):
    hx = 0.10 + 0.40 * x - 0.10 * y + 0.90 * x**2 + 0.20 * x * y
    hy = -0.05 - 0.10 * x + 0.30 * y - 0.60 * y**2 + 0.10 * x**2
    return np.stack([hx, hy], axis=-1)


def poly_hess(x, y):
    hxx = 0.40 + 1.80 * x + 0.20 * y
    hxy = -0.10 + 0.20 * x
    hyy = 0.30 - 1.20 * y
    return np.stack([np.stack([hxx, hxy], -1), np.stack([hxy, hyy], -1)], -2)


GRID_X = np.linspace(-0.5, 0.5, 21)
GRID_Y = np.linspace(-0.4, 0.6, 26)
POLY_MAP = HeightMap(GRID_X, GRID_Y, poly(GRID_X[:, None], GRID_Y[None, :]))
# Bounds of |h'''| for the polynomial over the grid (finite-difference truncation below).
POLY_M3 = 1.8 + 1.2

ANALYTIC = {"tilted plane": TILTED, "hump": HUMP, "trough": TROUGH, "fuselage scene": SCENE}
ALL = {**ANALYTIC, "height map": POLY_MAP}


def unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def downward_rays(rng: np.random.Generator, n: int, xy_lo, xy_hi, z: float, spread: float):
    o = np.column_stack([rng.uniform(xy_lo[0], xy_hi[0], n), rng.uniform(xy_lo[1], xy_hi[1], n),
                         np.full(n, z)])
    d = np.column_stack([rng.normal(0.0, spread, (n, 2)), -np.ones(n)])
    return o, unit(d)


def surface_region(name: str):
    """(x range, y range) where the surface is defined with moderate slopes."""
    if name == "hump":
        return (-0.3, 0.3), (0.0, 0.6)  # within 0.45 m of the axis: slope ≤ 0.8
    if name == "trough":
        return (-0.45, 0.45), (-0.5, 0.5)
    if name == "height map":
        return (-0.45, 0.45), (-0.35, 0.55)
    return (-0.5, 0.5), (0.2, 1.0)


# ------------------------------------------------------------------------------- validation


@pytest.mark.parametrize("normal", [(1.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, np.nan)])
def test_plane_rejects_bad_normals(normal) -> None:
    with pytest.raises(ModelError, match="normal"):
        Plane((0.0, 0.0, 0.0), normal)


def test_plane_orients_normal_up_and_normalises() -> None:
    p = Plane((0.0, 0.0, 1.0), (0.0, 0.0, -2.0))
    assert p.normal_vector == (0.0, 0.0, 1.0)
    assert p == Plane((0.0, 0.0, 1.0), (0.0, 0.0, 1.0))


@pytest.mark.parametrize("kwargs, word", [
    ({"axis_direction": (0.0, 0.0, 1.0)}, "horizontal"),
    ({"axis_direction": (0.0, 0.0, 0.0)}, "axis_direction"),
    ({"radius": 0.0}, "radius"),
    ({"radius": -1.0}, "radius"),
    ({"radius": "big"}, "radius"),
    ({"convex": 1}, "convex"),
    ({"axis_point": (0.0, 1.0)}, "axis_point"),
])
def test_cylinder_rejects_bad_arguments(kwargs, word) -> None:
    args = {"axis_point": (0.0, 0.0, 0.0), "axis_direction": (1.0, 0.0, 0.0), "radius": 1.0}
    args.update(kwargs)
    with pytest.raises(ModelError, match=word):
        CylinderPatch(**args)


def test_composite_and_height_map_reject_bad_arguments() -> None:
    with pytest.raises(ModelError, match="at least one"):
        Composite([])
    with pytest.raises(ModelError, match=r"surfaces\[1\]"):
        Composite([TILTED, "floor"])
    x = np.linspace(0.0, 1.0, 5)
    with pytest.raises(ModelError, match="shape"):
        HeightMap(x, x, np.zeros((5, 4)))
    with pytest.raises(ModelError, match="increasing"):
        HeightMap(x[::-1], x, np.zeros((5, 5)))
    with pytest.raises(ModelError, match="at least 4"):
        HeightMap(x[:3], x, np.zeros((3, 5)))
    with pytest.raises(ModelError, match="finite"):
        HeightMap(x, x, np.full((5, 5), np.nan))


@pytest.mark.parametrize("kwargs, word", [({"radius": 0.0}, "radius"),
                                          ({"crease_slope_deg": 90.0}, "crease_slope_deg"),
                                          ({"crease_slope_deg": 0.0}, "crease_slope_deg"),
                                          ({"crease_y": np.inf}, "crease_y")])
def test_fuselage_scene_rejects_bad_arguments(kwargs, word) -> None:
    with pytest.raises(ModelError, match=word):
        fuselage_scene(**kwargs)


def test_ray_cast_rejects_bad_rays() -> None:
    with pytest.raises(ModelError, match="unit"):
        TILTED.ray_cast([0.0, 0.0, 1.0], [0.0, 0.0, -2.0])
    with pytest.raises(ModelError, match="origins must be finite"):
        TILTED.ray_cast([np.nan, 0.0, 1.0], [0.0, 0.0, -1.0])
    with pytest.raises(ModelError, match=r"\(\.\.\., 3\)"):
        TILTED.ray_cast([0.0, 1.0], [0.0, 0.0, -1.0])
    with pytest.raises(ModelError, match="max_range"):
        TILTED.ray_cast([0.0, 0.0, 1.0], [0.0, 0.0, -1.0], max_range=0.0)


def test_shapes_broadcast() -> None:
    d = unit(np.array([[0.0, 0.0, -1.0], [0.1, 0.0, -1.0], [0.0, 0.1, -1.0]]))
    t = SCENE.ray_cast([0.5, 0.3, 0.3], d)
    assert t.shape == (3,)
    assert SCENE.ray_cast(np.zeros((2, 4, 3)) + [0.5, 0.3, 0.3], [0.0, 0.0, -1.0]).shape == (2, 4)
    assert np.shape(SCENE.height(0.5, 0.3)) == ()
    assert SCENE.gradient(np.zeros((2, 5)), 0.7).shape == (2, 5, 2)
    assert SCENE.curvature(np.zeros((4, 3))).shape == (4, 2)
    assert SCENE.closest_points(np.zeros(3) + 0.3).shape == (3,)


# ---------------------------------------------------------------------------- ray casts


@pytest.mark.parametrize("name", list(ALL))
def test_hits_lie_on_the_surface_and_are_the_first(name: str) -> None:
    """z = h(x, y) at the hit, and every earlier point of the ray is above the surface."""
    surf = ALL[name]
    rng = np.random.default_rng(11)
    xr, yr = surface_region(name)
    o, d = downward_rays(rng, 400, (xr[0], yr[0]), (xr[1], yr[1]), 0.9, 0.15)
    t = surf.ray_cast(o, d)
    hit = np.isfinite(t)
    assert hit.mean() > 0.8  # a few rays leave the height map's grid
    p = o[hit] + t[hit, None] * d[hit]
    slope = np.linalg.norm(surf.gradient(p[:, 0], p[:, 1]), axis=-1)
    if name == "height map":
        # |t − t*| ≤ ROOT_TOL/2 and |dg/dt| ≤ 1 + ‖∇h‖ give |z − h| ≤ (1 + ‖∇h‖) ROOT_TOL / 2.
        tol = (1.0 + slope) * ROOT_TOL / 2 + 64 * EPS
    else:
        # Round-off of metre-sized quantities, amplified by the slope through x, y.
        tol = 64 * EPS * (1.0 + slope)
    gap = p[:, 2] - surf.height(p[:, 0], p[:, 1])
    assert np.all(np.abs(gap) <= tol), np.abs(gap / tol).max()
    # Nothing before the hit: sample 50 earlier points per ray.
    frac = np.linspace(0.0, 1.0, 51)[:-1]
    before = o[hit, None, :] + (t[hit, None] * frac)[..., None] * d[hit, None, :]
    above = before[..., 2] - surf.height(before[..., 0], before[..., 1])
    assert np.all(above >= -tol[:, None])


def test_plane_ray_cast_is_the_closed_form() -> None:
    rng = np.random.default_rng(3)
    o, d = downward_rays(rng, 50, (-1.0, -1.0), (1.0, 1.0), 1.0, 0.3)
    n = np.array(TILTED.normal_vector)
    expected = ((np.array(TILTED.point) - o) @ n) / (d @ n)
    np.testing.assert_allclose(TILTED.ray_cast(o, d), expected, rtol=1e-13)


def test_cylinder_ray_cast_closed_cases() -> None:
    r, c = 1.0, np.array([0.0, 0.5, -0.5])
    hump = CylinderPatch(c, (1.0, 0.0, 0.0), r)
    trough = CylinderPatch(c + [0, 0, 1.0], (1.0, 0.0, 0.0), r, convex=False)
    down = np.array([0.0, 0.0, -1.0])
    for dy in (0.0, 0.3, -0.7):
        top = c[2] + math.sqrt(r * r - dy * dy)
        assert hump.ray_cast([0.2, 0.5 + dy, 1.0], down) == pytest.approx(1.0 - top, abs=1e-15)
        bottom = 0.5 - math.sqrt(r * r - dy * dy)
        assert trough.ray_cast([0.2, 0.5 + dy, 1.0], down) == pytest.approx(1.0 - bottom,
                                                                              abs=1e-15)
    # Outside the strip, parallel to the axis, upwards, beyond max_range: no hit.
    assert hump.ray_cast([0.0, 0.5 + 1.01, 1.0], down) == np.inf
    assert hump.ray_cast([-3.0, 0.5, 0.2], [1.0, 0.0, 0.0]) == np.inf
    assert hump.ray_cast([0.0, 0.5, 1.0], [0.0, 0.0, 1.0]) == np.inf
    assert hump.ray_cast([0.0, 0.5, 1.0], down, max_range=0.49) == np.inf
    assert hump.ray_cast([0.0, 0.5, 1.0], down, max_range=0.51) == pytest.approx(0.5)
    # A horizontal ray through the hump enters its side: the first crossing.
    assert hump.ray_cast([0.0, -1.0, 0.0], [0.0, 1.0, 0.0]) == pytest.approx(
        1.5 - math.sqrt(r * r - 0.25), abs=1e-15)


def test_rays_that_miss_give_inf() -> None:
    up = [0.0, 0.0, 1.0]
    for surf in ALL.values():
        assert surf.ray_cast([0.0, 0.3, 0.9], up) == np.inf
    # Horizontal over a plane, outside a height map's grid, short range.
    assert Plane().ray_cast([0.0, 0.0, 1.0], [1.0, 0.0, 0.0]) == np.inf
    assert POLY_MAP.ray_cast([2.0, 0.0, 1.0], [0.0, 0.0, -1.0]) == np.inf
    assert POLY_MAP.ray_cast([0.0, 0.0, 1.0], [0.0, 0.0, -1.0], max_range=0.5) == np.inf
    assert SCENE.ray_cast([0.0, 0.3, 0.3], [0.0, 0.0, -1.0], max_range=0.29) == np.inf


def test_height_map_of_a_plane_matches_the_analytic_plane() -> None:
    """Cubic splines reproduce planes: analytic and generic casts agree to the root tolerance."""
    hm = HeightMap(GRID_X, GRID_Y, TILTED.height(GRID_X[:, None], GRID_Y[None, :]))
    rng = np.random.default_rng(5)
    o, d = downward_rays(rng, 300, (-0.4, -0.3), (0.4, 0.5), 0.6, 0.2)
    t_exact = TILTED.ray_cast(o, d)
    hit = o + t_exact[:, None] * d
    in_grid = (np.abs(hit[:, 0]) <= 0.5) & (hit[:, 1] >= -0.4) & (hit[:, 1] <= 0.6)
    assert in_grid.mean() > 0.9
    o, d, t_exact = o[in_grid], d[in_grid], t_exact[in_grid]
    t_map = hm.ray_cast(o, d)
    n = np.array(TILTED.normal_vector)
    # A height error e moves the root by e n_z / |d·n|; the root itself is within ROOT_TOL/2.
    interp = 1e-14 * n[2] / np.abs(d @ n)
    assert np.all(np.abs(t_map - t_exact) <= ROOT_TOL / 2 + interp)
    np.testing.assert_allclose(hm.normal(o), np.broadcast_to(n, o.shape), atol=1e-12)


def test_height_map_of_a_cylinder_matches_the_analytic_cylinder() -> None:
    """Generic against analytic on a sampled cylinder, through the first-order root shift.

    With e = h_map − h at the analytic hit, the map's root is t* + e / g'(t*) (g = z − h along
    the ray, g' = d_z − ∇h·d_xy) up to O(e² κ / g'³): below 1 % of e for |e| ≤ 1e-6 m here.
    """
    cyl = CylinderPatch((0.0, 0.0, -0.8), (1.0, 0.0, 0.0), 1.0)
    y = np.linspace(-0.6, 0.6, 61)
    x = np.linspace(-0.3, 0.3, 7)
    hm = HeightMap(x, y, np.broadcast_to(cyl.height(0.0, y), (x.size, y.size)))
    rng = np.random.default_rng(6)
    o, d = downward_rays(rng, 200, (-0.2, -0.45), (0.2, 0.45), 0.5, 0.1)
    t_exact = cyl.ray_cast(o, d)
    p = o + t_exact[:, None] * d
    e = hm.height(p[:, 0], p[:, 1]) - p[:, 2]
    assert np.abs(e).max() < 1e-6
    g1 = d[:, 2] - np.einsum("ij,ij->i", cyl.gradient(p[:, 0], p[:, 1]), d[:, :2])
    predicted = t_exact + e / g1
    assert np.all(np.abs(hm.ray_cast(o, d) - predicted) <= ROOT_TOL / 2 + 0.01 * np.abs(e / g1))


def exact_first_root(o: np.ndarray, d: np.ndarray, t_max: float) -> float:
    """First root of z − poly(x, y) along a ray, bracketed on a fine grid, then brentq."""
    ts = np.linspace(0.0, t_max, 20001)
    p = o + ts[:, None] * d
    g = p[:, 2] - poly(p[:, 0], p[:, 1])
    k = np.flatnonzero(np.sign(g[:-1]) * np.sign(g[1:]) <= 0)
    if k.size == 0:
        return np.inf
    f = lambda t: (o[2] + t * d[2]) - poly(o[0] + t * d[0], o[1] + t * d[1])  # noqa: E731
    return brentq(f, ts[k[0]], ts[k[0] + 1], xtol=1e-15, rtol=4 * EPS)


@settings(max_examples=60, deadline=None)
@given(x0=st.floats(-0.45, 0.45), y0=st.floats(-0.35, 0.55), z0=st.floats(0.05, 0.5),
       azimuth=st.floats(0.0, 2 * np.pi), dip=st.floats(0.02, 1.5))
def test_height_map_ray_cast_matches_the_exact_root(x0, y0, z0, azimuth, dip) -> None:
    """Grazing (marched) as well as steep (bracketed at once) rays over the exact polynomial."""
    o = np.array([x0, y0, poly(x0, y0) + z0])
    d = np.array([math.cos(dip) * math.cos(azimuth), math.cos(dip) * math.sin(azimuth),
                  -math.sin(dip)])
    # Where the ray leaves the grid rectangle (beyond it the map is undefined).
    with np.errstate(divide="ignore", over="ignore"):
        exits = [((GRID_X[-1] if d[0] > 0 else GRID_X[0]) - o[0]) / d[0],
                 ((GRID_Y[-1] if d[1] > 0 else GRID_Y[0]) - o[1]) / d[1]]
    t_max = min(t for t in exits if t > 0) if any(t > 0 for t in exits) else 2.0
    t_max = min(t_max, 2.0)
    expected = exact_first_root(o, d, t_max)
    got = float(POLY_MAP.ray_cast(o, d))
    if np.isinf(expected):
        assert np.isinf(got)
    else:
        assert got == pytest.approx(expected, abs=ROOT_TOL / 2 + 1e-12)


def test_height_map_reproduces_a_bicubic_polynomial() -> None:
    rng = np.random.default_rng(7)
    x = rng.uniform(-0.5, 0.5, 200)
    y = rng.uniform(-0.4, 0.6, 200)
    np.testing.assert_allclose(POLY_MAP.height(x, y), poly(x, y), atol=1e-13)
    np.testing.assert_allclose(POLY_MAP.gradient(x, y), poly_grad(x, y), atol=1e-11)
    np.testing.assert_allclose(POLY_MAP.hessian(x, y), poly_hess(x, y), atol=1e-9)
    assert np.all(POLY_MAP.height(np.array([0.6, 0.0]), np.array([0.0, -0.5])) == -np.inf)


# ------------------------------------------------------------------------------- normals


def fd_tangent_residual(surf: Surface, x: np.ndarray, y: np.ndarray, h: float):
    n = surf.normal(np.column_stack([x, y, np.zeros_like(x)]))
    tx = np.column_stack([np.full_like(x, 2 * h), np.zeros_like(x),
                          surf.height(x + h, y) - surf.height(x - h, y)])
    ty = np.column_stack([np.zeros_like(x), np.full_like(x, 2 * h),
                          surf.height(x, y + h) - surf.height(x, y - h)])
    return n, np.einsum("ij,ij->i", n, unit(tx)), np.einsum("ij,ij->i", n, unit(ty))


@pytest.mark.parametrize("name", list(ALL))
def test_normals_are_unit_outward_and_perpendicular_to_tangents(name: str) -> None:
    surf = ALL[name]
    rng = np.random.default_rng(13)
    xr, yr = surface_region(name)
    x, y = rng.uniform(*xr, 300), rng.uniform(*yr, 300)
    if name == "fuselage scene":  # central differences must not straddle the crease
        keep = np.abs(y - 0.55) > 1e-4
        x, y = x[keep], y[keep]
    h = 1e-6
    n, rx, ry = fd_tangent_residual(surf, x, y, h)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=4 * EPS)
    assert np.all(n[:, 2] > 0.0)
    # Central-difference truncation h² |h'''| / 6 plus round-off 2 eps |h| / (2h) per unit
    # length of the tangent. For the cylinders |h'''| = 3 r² |d| / (r² − d²)^{5/2} ≤ 10 /m²
    # over these regions (|d| ≤ 0.5 m at r = 0.8 m), bounded by 30; POLY_M3 for the map; 0
    # for planes; |h| ≤ 1 m.
    m3 = POLY_M3 if name == "height map" else 30.0
    tol = h * h * m3 / 6 + 4 * EPS / (2 * h)
    assert np.abs(rx).max() <= tol and np.abs(ry).max() <= tol


def test_normal_matches_the_gradient_formula() -> None:
    rng = np.random.default_rng(2)
    for name, surf in ALL.items():
        xr, yr = surface_region(name)
        x, y = rng.uniform(*xr, 50), rng.uniform(*yr, 50)
        g = surf.gradient(x, y)
        expected = unit(np.column_stack([-g, np.ones_like(x)]))
        np.testing.assert_allclose(surf.normal(np.column_stack([x, y, 0 * x])), expected,
                                   atol=1e-13)


# ------------------------------------------------------------------------------ curvature


def test_cylinder_curvature_is_one_over_r_convex_positive() -> None:
    rng = np.random.default_rng(4)
    along, across = rng.uniform(-1, 1, 100), rng.uniform(-0.79, 0.79, 100)
    a, e = np.array([1.0, 1.0]) / math.sqrt(2), np.array([-1.0, 1.0]) / math.sqrt(2)
    xy = np.array([0.0, 0.4]) + along[:, None] * a + across[:, None] * e
    pts = np.column_stack([xy, np.zeros(100)])
    # Any point of the strip: (1/R, 0) on the hump, (0, −1/R) in the trough (κ1 ≥ κ2).
    np.testing.assert_allclose(HUMP.curvature(pts), np.tile([1 / 0.8, 0.0], (100, 1)),
                               rtol=1e-12, atol=1e-12)
    pts_t = np.column_stack([rng.uniform(-0.7, 0.7, 100), rng.uniform(-1, 1, 100),
                             np.zeros(100)])
    np.testing.assert_allclose(TROUGH.curvature(pts_t), np.tile([0.0, -1 / 0.8], (100, 1)),
                               rtol=1e-12, atol=1e-12)


def test_plane_and_paraboloid_curvatures() -> None:
    np.testing.assert_array_equal(TILTED.curvature(np.zeros((3, 3))), np.zeros((3, 2)))
    # h = −x²/(2a) − y²/(2b) at its apex: κ = (1/a, 1/b) sorted, both > 0 (a dome).
    a, b = 0.5, 2.0
    xs = np.linspace(-0.5, 0.5, 11)
    dome = HeightMap(xs, xs, -xs[:, None] ** 2 / (2 * a) - xs[None, :] ** 2 / (2 * b))
    np.testing.assert_allclose(dome.curvature([0.0, 0.0, 0.0]), [1 / a, 1 / b], atol=1e-10)
    np.testing.assert_allclose(dome.curvature([0.0, 0.0, 0.0]) * -1,
                               HeightMap(xs, xs, -dome.z).curvature([0.0, 0.0, 0.0])[::-1],
                               atol=1e-10)


def test_height_map_curvature_of_a_sampled_cylinder() -> None:
    """Spline second derivatives err by ≤ (3/8) Δ² max|f''''| (Hall & Meyer), far from the ends.

    The curvature −h''/(1 + h'²)^{3/2} then errs by at most that (the slope error term is
    smaller still: (1/24) Δ³ |f''''| times |∂κ/∂h'| ≤ 3 |h''| |h'|).
    """
    r = 1.0
    y = np.linspace(-0.6, 0.6, 121)
    dy = y[1] - y[0]
    x = np.linspace(-0.3, 0.3, 7)
    z = np.sqrt(r * r - y**2)
    hm = HeightMap(x, y, np.broadcast_to(z, (x.size, y.size)))
    yy = np.linspace(-0.5, 0.5, 101)
    f4 = 3 * r**2 * (r**2 + 4 * 0.5**2) / (r**2 - 0.5**2) ** 3.5  # max |f''''| on |y| ≤ 0.5
    f2, f1 = r**2 / (r**2 - 0.5**2) ** 1.5, 0.5 / math.sqrt(r**2 - 0.5**2)
    tol = 3 / 8 * dy**2 * f4 + 1 / 24 * dy**3 * f4 * 3 * f2 * f1
    k = hm.curvature(np.column_stack([np.zeros_like(yy), yy, np.zeros_like(yy)]))
    assert np.abs(k[:, 0] - 1 / r).max() <= tol
    assert np.abs(k[:, 1]).max() <= 1e-9


# ------------------------------------------------------------------------- closest points


@pytest.mark.parametrize("name", list(ALL))
def test_closest_points_are_perpendicular_feet(name: str) -> None:
    surf = ALL[name]
    rng = np.random.default_rng(17)
    xr, yr = surface_region(name)
    x, y = rng.uniform(*xr, 100), rng.uniform(*yr, 100)
    if name == "fuselage scene":  # the creases have no perpendicular foot
        keep = np.abs(y - 0.55) > 0.06
        x, y = x[keep], y[keep]
    base = np.column_stack([x, y, surf.height(x, y)])
    q = base + rng.uniform(0.05, 0.25, (x.size, 1)) * surf.normal(base)
    foot = surf.closest_points(q)
    np.testing.assert_allclose(foot[:, 2], surf.height(foot[:, 0], foot[:, 1]), atol=1e-12)
    offset = q - foot
    cross = np.cross(unit(offset), surf.normal(foot))
    assert np.abs(cross).max() <= 1e-9
    # Global: no densely sampled surface point is nearer (to the sampling's resolution).
    gx, gy = np.meshgrid(np.linspace(*xr, 121), np.linspace(*yr, 121))
    grid = np.column_stack([gx.ravel(), gy.ravel(), surf.height(gx.ravel(), gy.ravel())])
    grid = grid[np.isfinite(grid[:, 2])]
    dmin = np.min(np.linalg.norm(q[:, None, :] - grid[None, :, :], axis=2), axis=1)
    assert np.all(np.linalg.norm(offset, axis=1) <= dmin + 1e-12)


def test_cylinder_closest_point_on_the_axis_and_beside_the_patch() -> None:
    c = np.array([0.0, 0.0, 0.0])
    hump = CylinderPatch(c, (1.0, 0.0, 0.0), 1.0)
    np.testing.assert_allclose(hump.closest_points([0.3, 0.0, 0.0]), [0.3, 0.0, 1.0])
    # Below the axis plane the nearest point of the upper half is its rim.
    np.testing.assert_allclose(hump.closest_points([0.3, 0.5, -2.0]), [0.3, 1.0, 0.0])
    np.testing.assert_allclose(hump.closest_points([0.3, 3.0, 0.5]),
                               [0.3, 3.0 / math.hypot(3.0, 0.5), 0.5 / math.hypot(3.0, 0.5)])


# ------------------------------------------------------------------- composite and the scene


def test_fuselage_scene_crease_position_and_slope() -> None:
    slope = 25.0
    scene = fuselage_scene(crease_y=0.55, radius=1.0, crease_slope_deg=slope)
    floor, panel = scene.surfaces
    x = np.linspace(-0.2, 1.2, 8)
    # Both members meet at height 0 on the line y = crease_y ...
    np.testing.assert_allclose(panel.height(x, 0.55), 0.0, atol=1e-15)
    np.testing.assert_allclose(floor.height(x, 0.55), 0.0, atol=0)
    # ... the panel rises at the chosen slope there, and is under the floor before it.
    np.testing.assert_allclose(panel.gradient(x, 0.55)[:, 1], math.tan(math.radians(slope)),
                               rtol=1e-14)
    np.testing.assert_allclose(panel.gradient(x, 0.55)[:, 0], 0.0, atol=0)
    assert np.all(panel.height(x, 0.55 - 1e-6) < 0.0)
    assert np.all(panel.height(x, 0.55 + 1e-6) > 0.0)
    # The angle between the two normals at the crease is the slope.
    n_floor = floor.normal([0.3, 0.55 - 1e-9, 0.0])
    n_panel = panel.normal([0.3, 0.55 + 1e-9, 0.0])
    assert math.degrees(math.acos(n_floor @ n_panel)) == pytest.approx(slope, abs=1e-6)
    np.testing.assert_allclose(panel.axis_point[1:], [0.55 + math.sin(math.radians(slope)),
                                                      -math.cos(math.radians(slope))])


def test_composite_picks_the_member_on_top_on_each_side_of_the_crease() -> None:
    floor, panel = SCENE.surfaces
    y = np.array([0.2, 0.5, 0.549, 0.551, 0.7, 1.0])
    x = np.full_like(y, 0.4)
    pts = np.column_stack([x, y, np.zeros_like(y)])
    on_panel = y > 0.55
    np.testing.assert_array_equal(SCENE.top_member(x, y), on_panel.astype(int))
    np.testing.assert_allclose(SCENE.height(x, y),
                               np.where(on_panel, panel.height(x, y), 0.0), atol=0)
    np.testing.assert_allclose(SCENE.normal(pts)[~on_panel], np.tile([0, 0, 1.0], (3, 1)))
    np.testing.assert_allclose(SCENE.normal(pts)[on_panel], panel.normal(pts[on_panel]))
    np.testing.assert_allclose(SCENE.curvature(pts)[~on_panel], 0.0, atol=0)
    np.testing.assert_allclose(SCENE.curvature(pts)[on_panel], [[1.0, 0.0]] * 3, atol=1e-12)
    # Vertical rays from 0.3 m hit the floor before the crease, the panel after it.
    t = SCENE.ray_cast(pts + [0, 0, 0.3], [0.0, 0.0, -1.0])
    np.testing.assert_allclose(t, 0.3 - np.where(on_panel, panel.height(x, y), 0.0),
                               atol=1e-15)
    # A ray slanting over the crease from the floor side meets the rising panel first.
    o = np.array([0.4, 0.45, 0.1])
    d = unit(np.array([0.0, 1.0, -0.2]))
    t_panel = float(panel.ray_cast(o, d))
    assert float(SCENE.ray_cast(o, d)) == t_panel < float(floor.ray_cast(o, d))


def test_composite_closest_points_near_the_crease() -> None:
    floor, panel = SCENE.surfaces
    # Above the floor, far enough from the crease: the floor foot straight below.
    np.testing.assert_allclose(SCENE.closest_points([0.3, 0.3, 0.2]), [0.3, 0.3, 0.0])
    # Above the panel: the panel's radial foot (the floor's foot lies under the panel).
    q = np.array([0.3, 0.8, 0.25])
    np.testing.assert_allclose(SCENE.closest_points(q), panel.closest_points(q))
    # Above the floor next to the crease the rising panel is nearer than the floor below.
    q = np.array([0.3, 0.53, 0.2])
    foot = SCENE.closest_points(q)
    assert foot[1] > 0.55
    assert np.linalg.norm(q - foot) < 0.2
    np.testing.assert_allclose(foot, panel.closest_points(q))


def test_composite_closest_point_is_the_nearest_member_foot_in_a_valley() -> None:
    """Above a V valley the nearest point is a perpendicular foot on one face, never the crease."""
    valley = Composite([Plane((0, 0, 0), (0.0, 0.5, 1.0)), Plane((0, 0, 0), (0.0, -0.5, 1.0))])
    rng = np.random.default_rng(23)
    q = np.column_stack([rng.uniform(-1, 1, 200), rng.uniform(-0.5, 0.5, 200),
                         rng.uniform(0.05, 0.5, 200)])
    q[:, 2] += valley.height(q[:, 0], q[:, 1])
    foot = valley.closest_points(q)
    np.testing.assert_allclose(foot[:, 2], valley.height(foot[:, 0], foot[:, 1]), atol=1e-15)
    # The distance to the V is the smaller of the distances to the two planes.
    n1, n2 = unit(np.array([0.0, 0.5, 1.0])), unit(np.array([0.0, -0.5, 1.0]))
    np.testing.assert_allclose(np.linalg.norm(q - foot, axis=1),
                               np.minimum(q @ n1, q @ n2), rtol=1e-13)


def test_composite_lifts_the_nearest_foot_when_none_is_on_the_envelope() -> None:
    valley = Composite([Plane((0, 0, 0), (0.0, 0.5, 1.0)), Plane((0, 0, 0), (0.0, -0.5, 1.0))])
    q = np.array([0.0, 0.0, -0.3])  # under the crease, inside the material
    foot = valley.closest_points(q)
    left_foot = valley.surfaces[0].closest_points(q)
    np.testing.assert_allclose(foot[:2], left_foot[:2], atol=1e-15)
    assert foot[2] == pytest.approx(float(valley.height(foot[0], foot[1])), abs=1e-15)


def test_height_map_closest_point_on_a_wavy_map_is_a_stationary_point() -> None:
    """Far above bumps of 5 cm radius of curvature (where plain Newton can overshoot) the
    safeguarded iteration still ends at a foot of the perpendicular, never farther than the
    vertical projection it started from."""
    x = np.linspace(-0.3, 0.3, 61)
    wave = 0.02 * np.sin(2 * np.pi * x / 0.2)  # |h''| ≤ 0.02 (2π/0.2)² ≈ 20 /m
    hm = HeightMap(x, x, wave[:, None] + wave[None, :])
    rng = np.random.default_rng(29)
    q = np.column_stack([rng.uniform(-0.2, 0.2, 60), rng.uniform(-0.2, 0.2, 60),
                         rng.uniform(0.1, 0.3, 60)])
    foot = hm.closest_points(q)
    vertical = q[:, 2] - hm.height(q[:, 0], q[:, 1])
    assert np.all(np.linalg.norm(q - foot, axis=1) <= vertical + 1e-15)
    cross = np.cross(unit(q - foot), hm.normal(foot))
    assert np.abs(cross).max() <= 1e-9
