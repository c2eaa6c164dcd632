"""Ray-casting cost of one control tick's distance beams on each surface kind, against the
analytic cylinder measured in the same run (target: a 50 k-triangle mesh costs at most 2× the
cylinder, i.e. ratio ≥ 0.5).

One tick's beams are those of the default ultrasonic array at the default initial pose: 3
sensors × (the cone's rays + the ray towards the perpendicular foot), cast in one call of
``Surface.ray_cast`` as :class:`~cdprfollow.sim.sensors.distance.DistanceSensorArray` does.
The surfaces are timed in turn, repeat after repeat (the medians share the machine's load).
The foot itself (``closest_points``) is timed apart, as information.
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path
from typing import Callable

import numpy as np

from cdprfollow.sim.surfaces import CylinderPatch, Surface
from cdprfollow.study.build import build_experiment, build_surface, initial_pose
from cdprfollow.study.scenario import load_scenario

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "surfaces"
MAX_RATIO_COST = 2.0  # a 50 k-triangle mesh: at most 2× the cylinder's cost
REPEATS = 15
CALLS = 50


def _tick_rays() -> tuple[np.ndarray, np.ndarray]:
    """Origins and unit directions (F_w) of one tick's beams of the default scenario."""
    s = load_scenario("acrobot")
    sensors = build_experiment(s).world.sensors
    pose = initial_pose(s)
    r, p = pose[:3, :3], pose[:3, 3]
    origins = sensors.positions @ r.T + p
    dirs = sensors.ray_directions @ r.T
    n, m = origins.shape[0], dirs.shape[0]
    all_dirs = np.concatenate([np.broadcast_to(dirs, (n, m, 3)),
                               np.broadcast_to(dirs[0], (n, 1, 3))], axis=1)
    return np.repeat(origins, m + 1, axis=0), all_dirs.reshape(-1, 3).copy()


def cylinder_mesh(n_triangles: int = 50_000) -> Surface:
    """The example cylinder (axis along x_w through (0, 0.75, −0.8) m, radius 0.9 m) as a
    mesh of about ``n_triangles`` triangles over x ∈ [−0.2, 1.4] m, ±64° of arc."""
    from cdprfollow.sim.surfaces import MeshSurface

    n_arc = 250
    n_x = max(1, n_triangles // (2 * n_arc))
    th = np.radians(np.linspace(-64.0, 64.0, n_arc + 1))
    xs, tt = np.meshgrid(np.linspace(-0.2, 1.4, n_x + 1), th, indexing="ij")
    v = np.column_stack([xs.ravel(), 0.75 + 0.9 * np.sin(tt).ravel(),
                         -0.8 + 0.9 * np.cos(tt).ravel()])
    idx = np.arange(v.shape[0]).reshape(xs.shape)
    a, b, c, d = (idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(),
                  idx[:-1, 1:].ravel())
    faces = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return MeshSurface(v, faces)


def _surfaces() -> dict[str, Surface]:
    out: dict[str, Surface] = {
        "cylinder": CylinderPatch((0.0, 0.75, -0.8), (1.0, 0.0, 0.0), 0.9),
        "plane (tilted)": build_surface(load_scenario(str(EXAMPLES / "tilted_plane.toml"))),
        "fuselage (floor + panel)": build_surface(load_scenario("acrobot")),
        "height_map (29×29 CSV)": build_surface(
            load_scenario(str(EXAMPLES / "bump_height_map.toml"))),
    }
    try:
        out["mesh, 1 k triangles (cylinder.stl)"] = build_surface(
            load_scenario(str(EXAMPLES / "cylinder_mesh.toml")))
        out["mesh, 50 k triangles"] = cylinder_mesh(50_000)
    except Exception:  # pragma: no cover - the `mesh` extra is not installed
        pass
    return out


def _median_us(fns: dict[str, Callable[[], object]]) -> dict[str, float]:
    samples: dict[str, list[float]] = {k: [] for k in fns}
    for f in fns.values():
        f()  # warm up
    for _ in range(REPEATS):
        for k, f in fns.items():
            start = time.perf_counter()
            for _ in range(CALLS):
                f()
            samples[k].append((time.perf_counter() - start) / CALLS * 1e6)
    return {k: statistics.median(v) for k, v in samples.items()}


def run() -> list[dict]:
    """One row per surface kind: the median cost of one tick's beams (µs), with the cylinder
    as reference; then the mesh's closest-point query (one per sensor and tick)."""
    o, d = _tick_rays()
    surfaces = _surfaces()
    fns: dict[str, Callable[[], object]] = {
        k: (lambda s=s: s.ray_cast(o, d)) for k, s in surfaces.items()}
    feet = o[:: o.shape[0] // 3][:3]
    for k in [k for k in surfaces if k.startswith("mesh")]:
        fns[f"{k}: closest_points (3 sensors)"] = lambda s=surfaces[k]: s.closest_points(feet)
    fns["cylinder: closest_points (3 sensors)"] = lambda: surfaces["cylinder"].closest_points(feet)
    us = _median_us(fns)
    ref = us["cylinder"]
    ref_cp = us["cylinder: closest_points (3 sensors)"]
    rows = []
    for k, t in us.items():
        is_cp = k.endswith("(3 sensors)")
        r = (ref_cp if is_cp else ref) / t
        big = k == "mesh, 50 k triangles"
        rows.append({
            "name": (f"{k} vs the cylinder's" if is_cp
                     else f"ray_cast of one tick's {o.shape[0]} beams: {k}"),
            "median_us": t, "ref_median_us": ref_cp if is_cp else ref, "ratio": r,
            "target": f"≤ {MAX_RATIO_COST:g}× the cylinder" if big else "",
            "pass": (r >= 1.0 / MAX_RATIO_COST) if big else None,
        })
    return rows
