"""A Monte Carlo sweep from Python: a grid of scenario overrides times seeds.

``run_sweep`` runs every combination (on a process pool, or ``workers=1`` in this process),
appends one row per run to ``results.csv`` and resumes an interrupted sweep; ``load_results``
reads the rows back:

    python examples/sweep_from_python.py [OUT_DIR]
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

from cdprfollow import load_results, parse_grid, run_sweep

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="sweep-"))

# Two gain ratios r_λ = λ2/λ1 of the camera's task, two seeds, short runs (12 s).
grid = parse_grid(["task.gain_ratio=0.5,2"])
summary = run_sweep("acrobot", grid, seeds=[0, 1], out=out, workers=1,
                    overrides=["simulation.duration=12"])
print(f"{summary.ran} runs in {summary.wall_time_s:.1f} s; results: {summary.path}")

rows = load_results(summary.path, text_columns=["task.gain_ratio"])
for ratio in ("0.5", "2"):
    mine = [r for r in rows if str(r["task.gain_ratio"]) == ratio and r["status"] == "ok"]
    settle = np.median([r["settling_time_s"] for r in mine])
    final = np.median([abs(r["final_distance_error_mm"]) for r in mine])
    print(f"r_λ = {ratio:>3}: median settling {settle:.2f} s, median |final e_dist| "
          f"{final:.2f} mm over {len(mine)} seeds")
