"""Study 3 (docs/studies.md): the paper's experiment on a robot k times larger.

Usage:

    .venv/bin/python docs/studies/larger_robot.py K SEEDS OUT
    # e.g. .venv/bin/python docs/studies/larger_robot.py 2 3 runs/studies/larger_k2

The package has a single robot preset (``robot.preset = "acrobot"``), so this script
registers the larger robot itself (``acrobot_kK``, :func:`cdprfollow.model.robots.register`):
the ACROBOT exit points scaled by K about the centre of the cell floor (x, y) and in height
(z), the same 0.18 × 0.18 × 0.15 m platform, mass and EA.
Everything else is scaled with scenario overrides: the scene (crease, panel radius, tags,
initial pose, camera pose) by K about the same centre, the tags' printed size by K (so that
the camera, K times farther, still decodes them), the path duration for the K-times longer
path. The platform, the sensors, s* and the camera's intrinsics and error model are those of
the paper. It then runs ``compare`` (gpm, ivw, pbvs, gpm-full) on it, in this process's
workers (the registered preset is inherited by the forked pool).
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np

from cdprfollow.model import robots
from cdprfollow.study.compare import run_compare

CENTRE = np.array([0.6, 0.57, 0.0])


def scaled(k: float) -> robots.RobotPreset:
    """The preset ``acrobot_kK``: ACROBOT with its exit points scaled by k about CENTRE."""

    def build(mass: float = 2.5, stiffness: float = 20000.0):
        r = robots.acrobot(mass=mass, stiffness=stiffness)
        exits = CENTRE + k * (np.asarray(r.exit_points) - CENTRE)
        return dataclasses.replace(r, exit_points=exits)

    return robots.RobotPreset(name=f"acrobot_k{k:g}", build=build,
                              source=f"ACROBOT with its exit points scaled by {k:g} "
                                     "(docs/studies.md, study 3)")


def overrides(k: float) -> list[str]:
    def xy(x, y):
        p = CENTRE[:2] + k * (np.array([x, y]) - CENTRE[:2])
        return f"[{p[0]:.4f},{p[1]:.4f}]"

    def xyz(x, y, z):
        p = CENTRE + k * (np.array([x, y, z]) - CENTRE)
        return f"[{p[0]:.4f},{p[1]:.4f},{p[2]:.4f}]"

    crease = CENTRE[1] + k * (0.55 - CENTRE[1])
    # the platform starts 5 cm above s* as in the default (z = 0.25 m), not scaled
    start = CENTRE[:2] + k * (np.array([0.6, 0.37]) - CENTRE[:2])
    return [
        f"robot.preset=acrobot_k{k:g}",
        f"surface.crease_y={crease:.4f}", f"surface.radius={0.9 * k:.4f}",
        f"tags.start.xy={xy(0.6, 0.35)}", f"tags.target.xy={xy(0.6, 0.72)}",
        f"tags.start.size={0.08 * k:.4f}", f"tags.target.size={0.08 * k:.4f}",
        f"tags.mp_size={0.064 * k:.4f}",
        f"initial.position=[{start[0]:.4f},{start[1]:.4f},0.25]",
        f"camera.position={xyz(0.6, -0.75, 0.85)}", f"camera.look_at={xyz(0.6, 0.55, 0.25)}",
        f"simulation.duration={26.0 + 10.0 * (k - 1.0):.1f}",
    ]


def main(argv: list[str]) -> int:
    k = float(argv[1]) if len(argv) > 1 else 2.0
    seeds = list(range(int(argv[2]) if len(argv) > 2 else 3))
    out = Path(argv[3]) if len(argv) > 3 else Path(f"runs/studies/larger_k{k:g}")
    robots.register(scaled(k), replace=True)
    res = run_compare("acrobot", ["gpm", "ivw", "pbvs", "gpm-full"], seeds, out,
                      overrides=overrides(k), workers=None)
    print(res.markdown)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
