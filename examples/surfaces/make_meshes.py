"""Write the example surfaces of this folder: two meshes (STL) and a height map (CSV).

* ``tilted_plane.stl``: a 1.6 m × 1.6 m patch of the plane of ``tilted_plane.toml`` (through
  (0.6, 0.5, 0.05) m, normal (0.08, −0.12, 1)), 8 × 8 squares of 2 triangles: a plane is meshed
  exactly (no chordal error).
* ``cylinder.stl``: the convex half-cylinder of ``cylinder.toml`` (axis along x_w through
  (0, 0.75, −0.8) m, radius 0.9 m), x from −0.2 to 1.4 m, the arc ±64° around the top in
  1° facets: chordal error (sagitta) R (1 − cos 0.5°) = 34 µm.
* ``bump.csv``: a floor z = 0 with a 40 mm Gaussian bump at (0.6, 0.6) m, on a 5 cm grid over
  [−0.1, 1.3] m × [−0.1, 1.3] m, in the CSV grid format of ``cdpr-follow`` (first row: the x
  axis after a corner cell; first column: the y axis).

Run ``python examples/surfaces/make_meshes.py`` (needs ``pip install 'cdpr-follow[mesh]'``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

HERE = Path(__file__).resolve().parent

PLANE_POINT = np.array([0.6, 0.5, 0.05])
PLANE_NORMAL = np.array([0.08, -0.12, 1.0])
AXIS_POINT = np.array([0.0, 0.75, -0.8])
RADIUS = 0.9
FACET_DEG = 1.0
HALF_ARC_DEG = 64.0


def grid_mesh(xs: np.ndarray, ys: np.ndarray, zs: np.ndarray) -> trimesh.Trimesh:
    """Two triangles per grid cell of the points (xs[i, j], ys[i, j], zs[i, j])."""
    ni, nj = xs.shape
    vertices = np.column_stack([xs.ravel(), ys.ravel(), zs.ravel()])
    idx = np.arange(ni * nj).reshape(ni, nj)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    faces = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return trimesh.Trimesh(vertices, faces, process=False)


def plane_mesh() -> trimesh.Trimesh:
    xs, ys = np.meshgrid(np.linspace(-0.2, 1.4, 9), np.linspace(-0.2, 1.4, 9), indexing="ij")
    n = PLANE_NORMAL
    zs = PLANE_POINT[2] - (n[0] * (xs - PLANE_POINT[0]) + n[1] * (ys - PLANE_POINT[1])) / n[2]
    return grid_mesh(xs, ys, zs)


def cylinder_mesh() -> trimesh.Trimesh:
    theta = np.radians(np.arange(-HALF_ARC_DEG, HALF_ARC_DEG + 0.5 * FACET_DEG, FACET_DEG))
    xs, th = np.meshgrid(np.linspace(-0.2, 1.4, 5), theta, indexing="ij")
    ys = AXIS_POINT[1] + RADIUS * np.sin(th)
    zs = AXIS_POINT[2] + RADIUS * np.cos(th)
    return grid_mesh(xs, ys, zs)


def bump_csv(path: Path) -> None:
    x = np.round(np.arange(-0.1, 1.3001, 0.05), 6)
    y = np.round(np.arange(-0.1, 1.3001, 0.05), 6)
    xx, yy = np.meshgrid(x, y)  # rows: y, columns: x
    z = 0.04 * np.exp(-((xx - 0.6) ** 2 + (yy - 0.6) ** 2) / (2 * 0.15 ** 2))
    lines = ["y\\x," + ",".join(f"{v:g}" for v in x)]
    lines += [f"{yj:g}," + ",".join(f"{v:.6f}" for v in row) for yj, row in zip(y, z)]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def main() -> None:
    plane_mesh().export(HERE / "tilted_plane.stl")
    cylinder_mesh().export(HERE / "cylinder.stl")
    bump_csv(HERE / "bump.csv")
    print(f"wrote tilted_plane.stl, cylinder.stl and bump.csv in {HERE}")


if __name__ == "__main__":
    main()
